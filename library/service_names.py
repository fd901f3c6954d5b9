"""The service's key expressions, default endpoint and time limits (light: the command line shows them)."""

from __future__ import annotations

__all__ = [
    "DEFAULT_LISTEN",
    "DEFAULT_TIME_LIMIT_S",
    "KEY_MOTIONS",
    "KEY_MOTION_PREFIX",
    "KEY_PLAN",
    "KEY_SERVICE_PREFIX",
    "LIMIT_CEILING_S",
    "MAX_TIME_LIMIT_S",
    "MIN_PLAN_S",
    "PLANNER_READY",
]

KEY_MOTIONS = "cairn/library/motions"
KEY_MOTION_PREFIX = "cairn/library/motion"
KEY_PLAN = "cairn/planner/plan"
KEY_SERVICE_PREFIX = "cairn/service"
"""A service's liveliness token is ``cairn/service/<zenoh id>`` (up: ``list`` and ``get`` are answered)."""
PLANNER_READY = "planner"
"""``cairn/service/<zenoh id>/planner`` is declared too once every planner worker is ready."""
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
"""Where the service listens, and clients and controllers connect, when given no endpoint."""
DEFAULT_TIME_LIMIT_S = 60.0
"""The wall-clock cap of a plan request that gives no ``time_limit`` [s]."""
MAX_TIME_LIMIT_S = 300.0
"""The largest ``time_limit`` a service accepts by default [s] (``ServiceConfig.max_time_limit``)."""
LIMIT_CEILING_S = 3600.0
"""The largest ``max_time_limit`` and client ``timeout`` there are [s]."""
MIN_PLAN_S = 0.5
"""The least time a plan may have [s]: a smaller ``time_limit`` is refused, and a request whose client leaves
less than this for planning is dropped unplanned."""
