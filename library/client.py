"""The Python client of the zenoh plan service: list, get and plan, with timeouts.

A client opens its own zenoh session (peer mode, multicast scouting off, connecting to the given
endpoints) and closes it explicitly (:meth:`ServiceClient.close`, or use it as a context manager).
Each call first waits, within its timeout, until a service's liveliness token is visible, then sends
its query once, so a plan request is never sent twice. Replies are taken only from the zenoh sessions
whose ``cairn/service/<zenoh id>`` tokens were found (another peer answering the same key expressions is
ignored), and a plan request tells the service how long the client waits (``timeout=S``), so the
service drops it unplanned when the client has given up. Errors the service answers are raised as
exceptions: bad input (``RemoteInputError``, exit code 2: an unknown or ambiguous motion, a bad selector,
...), no plan (``RemotePlanningError``, exit 3), others as ``ServiceError``; no service within the timeout is
``ServiceUnavailableError`` (exit 2).

The library's entries are identified by robot, name and version: :meth:`ServiceClient.list` takes a robot to
filter by, and :meth:`ServiceClient.get` the robot whose motion it is (needed when several robots have the
name: the service answers ``ambiguous_motion`` otherwise).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

from cairn.errors import InputError
from library.errors import (
    ReferenceFormatError,
    RemoteInputError,
    RemotePlanningError,
    ServiceError,
    ServiceUnavailableError,
)
from library.motion import Motion, motion_from_json
from library.service import (
    DEFAULT_LISTEN,
    KEY_MOTION_PREFIX,
    KEY_MOTIONS,
    KEY_PLAN,
    KEY_SERVICE_PREFIX,
    check_endpoint,
    zenoh_config,
)
from library.store import check_robot, format_reference, parse_reference

CONFIG_ENVIRONMENT = "CAIRN_ZENOH_CONFIG"
"""The environment variable naming a zenoh configuration file for clients (TLS, credentials)."""
_INPUT_CODES = frozenset(
    {"unknown_motion", "ambiguous_motion", "bad_selector", "bad_scenario", "bad_request", "forbidden"}
)
_POLL_S = 0.05


class ServiceClient:
    """A connection to a cairn service over zenoh."""

    def __init__(
        self,
        connect: Sequence[str] | None = (DEFAULT_LISTEN,),
        timeout: float = 10.0,
        config_path: str | Path | None = None,
    ) -> None:
        """Opens a zenoh session connecting to ``connect``.

        Args:
            connect: zenoh endpoints of the service or of a router; ``None`` or empty: the
                configuration file's (else ``DEFAULT_LISTEN``).
            timeout: Default timeout of each call [s].
            config_path: A zenoh configuration file (JSON5) to start from, for TLS or credentials;
                ``None``: the ``CAIRN_ZENOH_CONFIG`` environment variable's, if set.

        Raises:
            InputError: For a malformed endpoint, a bad configuration file or a timeout that is not
                positive.
            ServiceUnavailableError: When zenoh cannot open a session.
        """
        if config_path is None and os.environ.get(CONFIG_ENVIRONMENT):
            config_path = os.environ[CONFIG_ENVIRONMENT]
        if config_path is not None and not Path(config_path).is_file():
            raise InputError(f"no such zenoh configuration file: {config_path}")
        if not connect and config_path is None:
            connect = (DEFAULT_LISTEN,)
        self.endpoints = tuple(check_endpoint(endpoint) for endpoint in connect or ())
        if not timeout > 0:
            raise InputError(f"timeout must be positive, got {timeout!r}")
        self.timeout = float(timeout)
        self._services: set[str] = set()  # zenoh ids of the services whose tokens were found
        self.ignored_replies = 0
        """Replies from sessions that hold no service token (ignored)."""
        config = zenoh_config((), self.endpoints, scouting=False, base_path=config_path)
        try:
            self._session = zenoh.open(config)
        except zenoh.ZError as error:
            raise ServiceUnavailableError(f"cannot open a zenoh session: {error}") from error

    def __enter__(self) -> ServiceClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Closes the zenoh session."""
        if self._session is not None:
            self._session.close()
            self._session = None

    # -- calls -------------------------------------------------------------------------------------------

    def services(self, timeout: float | None = None) -> list[str]:
        """The ids (zenoh ids) of the services whose liveliness tokens are visible now."""
        replies = self._live().liveliness().get(f"{KEY_SERVICE_PREFIX}/*", timeout=timeout or self.timeout)
        return sorted(_token_id(r) for r in replies if r.ok is not None)

    def list(self, robot: str | None = None, timeout: float | None = None) -> list[dict[str, Any]]:
        """The service's library entries (name, robot, version, scenario, duration, created, ...).

        Args:
            robot: Only this robot's entries; ``None``: every robot's.
            timeout: How long to wait [s]; the client's default when ``None``.

        Raises:
            ReferenceFormatError: When ``robot`` is malformed (before anything is sent).
            RemoteInputError: When the service does not know the robot (``bad_selector``).
        """
        selector = KEY_MOTIONS if robot is None else f"{KEY_MOTIONS}?robot={check_robot(robot)}"
        return json.loads(self._query(selector, None, timeout))

    def get_json(
        self,
        name: str,
        version: int | None = None,
        robot: str | None = None,
        timeout: float | None = None,
    ) -> str:
        """A stored motion's ``cairn.motion/1`` JSON text.

        Args:
            name: The entry's name, or a reference ``NAME@V``.
            version: The version; the latest (or the reference's) when ``None``.
            robot: The robot whose motion it is; ``None``: the one robot that has the name.
            timeout: How long to wait [s]; the client's default when ``None``.

        Raises:
            ReferenceFormatError: When the name, version or robot is malformed, or a version is given twice
                (before anything is sent).
            RemoteInputError: When the motion is unknown (``unknown_motion``), or no robot is given and
                several have the name (``ambiguous_motion``, its ``details["robots"]`` naming them).
        """
        return self._query(_motion_selector(name, version, robot), None, timeout)

    def get(
        self,
        name: str,
        version: int | None = None,
        robot: str | None = None,
        timeout: float | None = None,
    ) -> Motion:
        """A stored motion (see :meth:`get_json` for the arguments and errors)."""
        text = self.get_json(name, version, robot, timeout)
        what = name if version is None else format_reference(name, version)
        return motion_from_json(text, source=f"service motion {what}" + (f" ({robot})" if robot else ""))

    def plan(
        self,
        scenario: str | Path | None = None,
        *,
        packaged: str | None = None,
        seed: int | None = None,
        planner: str | None = None,
        time_limit: float | None = None,
        name: str | None = None,
        timeout: float | None = None,
    ) -> Motion:
        """Asks the service for a plan (answered from its library when it has planned the same before).

        Args:
            scenario: A scenario file, or its TOML text when a ``str`` that contains a newline.
            packaged: Instead of ``scenario``, the name of a packaged scenario.
            seed: The seed; the scenario's or 0 when ``None``.
            planner: The OMPL planner.
            time_limit: The wall-clock cap on the whole plan [s] (the searches are bounded by work).
            name: The name to store the motion under.
            timeout: How long to wait for the answer [s]; planning takes a few seconds.

        Returns:
            The stored motion.
        """
        if (scenario is None) == (packaged is None):
            raise InputError("give a scenario (file or TOML text) or a packaged scenario name, not both")
        parameters: dict[str, Any] = {
            "seed": seed,
            "planner": planner,
            "time_limit": time_limit,
            "name": name,
        }
        payload = None
        if packaged is not None:
            parameters["scenario"] = packaged
        elif isinstance(scenario, str) and "\n" in scenario:
            payload = scenario.encode("utf-8")
        else:
            path = Path(scenario)
            if not path.is_file():
                raise InputError(f"no such scenario file: {path}")
            payload = path.read_bytes()
        wait = self.timeout if timeout is None else float(timeout)
        if not 0 < wait <= 3600:
            raise InputError(f"timeout must be in (0, 3600] s, got {timeout!r}")
        parameters["timeout"] = f"{wait:.3f}"
        query = ";".join(f"{key}={value}" for key, value in parameters.items() if value is not None)
        selector = KEY_PLAN + (f"?{query}" if query else "")
        text = self._query(selector, payload, timeout)
        return motion_from_json(text, source="service plan")

    # -- plumbing ---------------------------------------------------------------------------------------

    def _live(self) -> zenoh.Session:
        if self._session is None:
            raise ServiceError("closed", "the client is closed")
        return self._session

    def _query(self, selector: str, payload: bytes | None, timeout: float | None) -> str:
        timeout = self.timeout if timeout is None else float(timeout)
        deadline = time.monotonic() + timeout
        session = self._live()
        resend = not selector.startswith(KEY_PLAN)  # a plan request is sent once only
        while True:
            while not self._services and not self._find_services(session, deadline):
                if time.monotonic() >= deadline:
                    where = ", ".join(self.endpoints) or "the configured endpoints"
                    raise ServiceUnavailableError(
                        f"no cairn service answered at {where} within {timeout:g} s"
                    )
                time.sleep(_POLL_S)
            remaining = max(0.001, deadline - time.monotonic())
            try:
                # Every queryable gets the query and every reply comes back: only the service's count.
                replies = list(
                    session.get(
                        selector,
                        payload=payload,
                        timeout=remaining,
                        target=zenoh.QueryTarget.ALL,
                        consolidation=zenoh.ConsolidationMode.NONE,
                    )
                )
            except zenoh.ZError as error:
                raise ServiceError("internal", f"zenoh query {selector[:200]!r} failed: {error}") from error
            for reply in replies:
                replier = reply.replier_id
                if replier is None or str(replier.zid) not in self._services:
                    self.ignored_replies += 1
                    continue
                if reply.ok is not None:
                    return reply.ok.payload.to_string()
                raise _remote_error(reply.err.payload.to_string())
            self._services = set()  # the service went away, or never got the query
            if not resend or time.monotonic() >= deadline:
                raise ServiceError("timeout", f"{selector.split('?')[0]} got no answer within {timeout:g} s")

    def _find_services(self, session: zenoh.Session, deadline: float) -> bool:
        """Looks for service tokens; remembers their zenoh ids. Whether one was found."""
        remaining = min(1.0, max(0.01, deadline - time.monotonic()))
        replies = session.liveliness().get(f"{KEY_SERVICE_PREFIX}/*", timeout=remaining)
        self._services = {_token_id(reply) for reply in replies if reply.ok is not None}
        return bool(self._services)


def _motion_selector(name: str, version: int | None, robot: str | None) -> str:
    """The selector of a motion: ``cairn/library/motion/NAME[?robot=ID;version=N]``, checked."""
    name, in_reference = parse_reference(name)
    if version is not None:
        if in_reference is not None:
            raise ReferenceFormatError(
                f"the version is given twice ({format_reference(name, in_reference)} and version={version}); "
                "expected NAME with version=N, or NAME@N alone",
                reference=format_reference(name, in_reference),
            )
        if isinstance(version, bool) or not isinstance(version, int):
            raise ReferenceFormatError(
                f"bad version {version!r}: expected a positive integer", reference=f"{name}@{version}"
            )
        name, in_reference = parse_reference(f"{name}@{version}")
    parameters = []
    if robot is not None:
        parameters.append(f"robot={check_robot(robot)}")
    if in_reference is not None:
        parameters.append(f"version={in_reference}")
    return f"{KEY_MOTION_PREFIX}/{name}" + ("?" + ";".join(parameters) if parameters else "")


def _token_id(reply: zenoh.Reply) -> str:
    """The service id (its session's zenoh id) a liveliness token's key names."""
    return str(reply.ok.key_expr).rsplit("/", 1)[-1]


def _remote_error(text: str) -> ServiceError:
    if text == "Timeout":  # zenoh's own error reply when the query's timeout passed
        return ServiceError("timeout", "the query got no answer within its timeout")
    try:
        document = json.loads(text)
        code, message = str(document["error"]), str(document["message"])
    except (ValueError, KeyError, TypeError):
        return ServiceError("internal", f"the service answered an unreadable error: {text[:200]!r}")
    details = {key: value for key, value in document.items() if key not in ("error", "message")}
    if code in _INPUT_CODES:
        return RemoteInputError(code, message, details)
    if code == "planning_failed":
        return RemotePlanningError(code, message, details)
    return ServiceError(code, message, details)
