"""The scenario package's errors, rooted in :class:`cairn.errors.InputError`."""

from __future__ import annotations

from cairn.errors import InputError


class ScenarioError(InputError):
    """A scenario file or value is malformed.

    Attributes:
        source: The file (or ``"<string>"``) the scenario came from.
        key: The dotted key that is wrong, e.g. ``"terrain.boxes[3].size"``, or ``None``.
        expected: What was expected there, or ``None``.
    """

    def __init__(
        self, message: str, *, source: str = "<string>", key: str | None = None, expected: str | None = None
    ) -> None:
        self.source = source
        self.key = key
        self.expected = expected
        where = f"{source}: " + (f"{key}: " if key else "")
        tail = f" (expected {expected})" if expected else ""
        super().__init__(f"{where}{message}{tail}")


class FieldError(ScenarioError):
    """A scenario value object was built with a bad field.

    Raised by the ``__post_init__`` checks of the value classes in :mod:`scenarios.model`, with ``key``
    relative to the object (``"size"``). It keeps the unformatted ``detail`` so that the reader can re-raise
    it with the file and the full dotted key (``"terrain.boxes[3].size"``), see :meth:`rekeyed`.

    Attributes:
        detail: The message without the source, key and expectation.
    """

    def __init__(
        self, message: str, *, source: str = "<string>", key: str | None = None, expected: str | None = None
    ) -> None:
        self.detail = message
        super().__init__(message, source=source, key=key, expected=expected)

    def rekeyed(self, source: str, prefix: str) -> ScenarioError:
        """Returns this error as a :class:`ScenarioError` for a file and a key prefix.

        Args:
            source: The file the value came from.
            prefix: The dotted key of the object the field belongs to, e.g. ``"terrain.boxes[3]"``; empty
                for a top-level object.

        Returns:
            The error with ``source`` set and ``key`` prefixed.
        """
        if prefix and self.key:
            key: str | None = f"{prefix}{'' if self.key.startswith('[') else '.'}{self.key}"
        else:
            key = prefix or self.key
        return ScenarioError(self.detail, source=source, key=key, expected=self.expected)
