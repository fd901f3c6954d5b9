"""The Python client of the zenoh plan service: list, get and plan, with timeouts.

A client opens its own zenoh session (peer mode, multicast scouting off, connecting to the given
endpoints) and closes it explicitly (:meth:`ServiceClient.close`, or use it as a context manager).
Each call first waits, within its timeout, until a service's liveliness token is visible, then sends
its query once, so a plan request is never sent twice. Replies are taken only from the zenoh sessions
whose ``cairn/service/<zenoh id>`` tokens were found (another peer answering the same key expressions is
ignored), and a plan request tells the service how long the client waits (``timeout=S``), so the
service drops it unplanned when the client has given up. Errors the service answers are raised as
exceptions: bad input (``RemoteInputError``, exit code 2), no plan (``RemotePlanningError``, exit 3),
others as ``ServiceError``; no service within the timeout is ``ServiceUnavailableError`` (exit 2).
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
from library.errors import RemoteInputError, RemotePlanningError, ServiceError, ServiceUnavailableError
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
from library.store import parse_reference

CONFIG_ENVIRONMENT = "CAIRN_ZENOH_CONFIG"
"""The environment variable naming a zenoh configuration file for clients (TLS, credentials)."""
_INPUT_CODES = frozenset({"unknown_motion", "bad_selector", "bad_scenario", "bad_request", "forbidden"})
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

    def list(self, timeout: float | None = None) -> list[dict[str, Any]]:
        """The service's library entries (name, version, scenario, duration, created, ...)."""
        return json.loads(self._query(KEY_MOTIONS, None, timeout))

    def get_json(self, reference: str, timeout: float | None = None) -> str:
        """A stored motion's ``cairn.motion/1`` JSON text, by ``NAME`` or ``NAME@V``."""
        name, version = parse_reference(reference)
        selector = f"{KEY_MOTION_PREFIX}/{name}" + (f"?version={version}" if version is not None else "")
        return self._query(selector, None, timeout)

    def get(self, reference: str, timeout: float | None = None) -> Motion:
        """A stored motion, by ``NAME`` or ``NAME@V``."""
        return motion_from_json(self.get_json(reference, timeout), source=f"service motion {reference}")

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
