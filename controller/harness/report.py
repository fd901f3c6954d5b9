"""The run report (``cairn.run/1``) as frozen dataclasses, read and written as exactly the documented JSON.

:class:`RunReport` is what :func:`controller.harness.run.run_motion` returns; ``to_dict()`` gives the JSON
object ``cairn run --report`` and ``cairn batch`` write (``docs/formats.md``, ``../shared/docs/formats.md``),
``from_dict()`` reads one back (raising :class:`~controller.errors.ControllerInputError` naming the key and
what was expected). Numbers are rounded when the report is built, as the JSON has always had them.

Fields added to the documented format (optional when read, written only when set):

* ``failure_time_s``: the simulated time [s] at which the failure was detected;
* ``timing.share_of_wall_time.harness``: the rest of the loop (sensing, touchdown handling, failure checks,
  recording, callbacks), wall time not in the other shares nor spent pacing;
* ``timing.realtime`` (``--realtime`` runs): ``kept_up``, ``late_ticks``, ``max_lag_s``, ``sleep_share``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np

from cairn.errors import CairnError
from controller.control.external_wrench import ExternalWrench
from controller.errors import ControllerInputError
from controller.harness.failures import Failure, FailureKind
from scenarios.disturbances import DISTURBANCE_KINDS, Disturbance

RUN_FORMAT = "cairn.run/1"
"""The report's ``format``."""


# --- reading helpers ----------------------------------------------------------------------------------------


def _mapping(data: object, key: str) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise ControllerInputError(f"run report: {key}: expected an object, got {_shown(data)}")
    return data


def _field(data: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in data:
        raise ControllerInputError(f"run report: {_join(where, key)}: missing")
    return data[key]


def _number(data: Mapping[str, Any], key: str, where: str, *, optional: bool = False) -> float | None:
    value = data.get(key) if optional else _field(data, key, where)
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        what = "a finite number or null" if optional else "a finite number"
        raise ControllerInputError(f"run report: {_join(where, key)}: expected {what}, got {_shown(value)}")
    return value


def _integer(data: Mapping[str, Any], key: str, where: str) -> int:
    value = _field(data, key, where)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ControllerInputError(
            f"run report: {_join(where, key)}: expected an integer >= 0, got {_shown(value)}"
        )
    return value


def _string(data: Mapping[str, Any], key: str, where: str, *, optional: bool = False) -> str | None:
    value = data.get(key) if optional else _field(data, key, where)
    if value is None and optional:
        return None
    if not isinstance(value, str):
        what = "a string or null" if optional else "a string"
        raise ControllerInputError(f"run report: {_join(where, key)}: expected {what}, got {_shown(value)}")
    return value


def _boolean(data: Mapping[str, Any], key: str, where: str) -> bool:
    value = _field(data, key, where)
    if not isinstance(value, bool):
        raise ControllerInputError(
            f"run report: {_join(where, key)}: expected true or false, got {_shown(value)}"
        )
    return value


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_number(value: object, name: str, *, optional: bool = False) -> None:
    """For constructors: raises unless ``value`` is a finite number (or ``None`` when optional)."""
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ControllerInputError(f"{name}: expected a finite number, got {_shown(value)}")


def _check_count(value: object, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ControllerInputError(f"{name}: expected an integer >= 0, got {_shown(value)}")


# --- the parts ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TimingStats:
    """Percentiles of a duration [ms] (JSON ``{"p50", "p95", "max"}``, rounded to 4 decimals).

    Attributes:
        p50: The median [ms].
        p95: The 95th percentile [ms].
        max: The largest [ms].
    """

    p50: float
    p95: float
    max: float

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_number(getattr(self, f.name), f"TimingStats.{f.name}")

    @classmethod
    def of_ms(cls, values_ms: Sequence[float] | np.ndarray) -> TimingStats:
        """The percentiles of durations [ms]; all zero when there are none."""
        if len(values_ms) == 0:
            return cls(0.0, 0.0, 0.0)
        array = np.asarray(values_ms, dtype=float)
        return cls(
            p50=round(float(np.percentile(array, 50)), 4),
            p95=round(float(np.percentile(array, 95)), 4),
            max=round(float(array.max()), 4),
        )

    def to_dict(self) -> dict[str, float]:
        """JSON ``{"p50": ..., "p95": ..., "max": ...}``."""
        return {"p50": self.p50, "p95": self.p95, "max": self.max}

    @classmethod
    def from_dict(cls, data: object, where: str = "") -> TimingStats:
        """Reads :meth:`to_dict`'s object (``where``: its key path, for errors)."""
        data = _mapping(data, where)
        return cls(*(_number(data, k, where) for k in ("p50", "p95", "max")))


@dataclass(frozen=True)
class GoalError:
    """Where the torso ended from the goal.

    Attributes:
        position_m: Horizontal distance [m].
        yaw_rad: Heading error [rad], in [0, pi].
    """

    position_m: float
    yaw_rad: float

    def __post_init__(self) -> None:
        _check_number(self.position_m, "goal_error.position_m")
        _check_number(self.yaw_rad, "goal_error.yaw_rad")

    def to_dict(self) -> dict[str, float]:
        """JSON ``goal_error``."""
        return {"position_m": self.position_m, "yaw_rad": self.yaw_rad}

    @classmethod
    def from_dict(cls, data: object, where: str = "goal_error") -> GoalError:
        """Reads ``goal_error``."""
        data = _mapping(data, where)
        return cls(_number(data, "position_m", where), _number(data, "yaw_rad", where))


@dataclass(frozen=True)
class TrackingErrors:
    """How closely the execution followed the motion (RMSE over the control ticks, world frame).

    Attributes:
        base_position_rmse_m: Torso position [m].
        foot_position_rmse_m: Sole positions, over the four feet [m].
    """

    base_position_rmse_m: float
    foot_position_rmse_m: float

    def __post_init__(self) -> None:
        _check_number(self.base_position_rmse_m, "tracking.base_position_rmse_m")
        _check_number(self.foot_position_rmse_m, "tracking.foot_position_rmse_m")

    def to_dict(self) -> dict[str, float]:
        """JSON ``tracking``."""
        return {
            "base_position_rmse_m": self.base_position_rmse_m,
            "foot_position_rmse_m": self.foot_position_rmse_m,
        }

    @classmethod
    def from_dict(cls, data: object, where: str = "tracking") -> TrackingErrors:
        """Reads ``tracking``."""
        data = _mapping(data, where)
        return cls(_number(data, "base_position_rmse_m", where), _number(data, "foot_position_rmse_m", where))


@dataclass(frozen=True)
class LateTouchdowns:
    """Stance phases that began before the contact estimate had the foot down.

    Attributes:
        count: How many.
        longest_s: The longest a late foot then took to touch down [s].
        missed: Stance phases that ended with the foot never down.
    """

    count: int
    longest_s: float
    missed: int

    def __post_init__(self) -> None:
        _check_count(self.count, "late_touchdowns.count")
        _check_number(self.longest_s, "late_touchdowns.longest_s")
        _check_count(self.missed, "late_touchdowns.missed")

    def to_dict(self) -> dict[str, Any]:
        """JSON ``late_touchdowns``."""
        return {"count": self.count, "longest_s": self.longest_s, "missed": self.missed}

    @classmethod
    def from_dict(cls, data: object, where: str = "late_touchdowns") -> LateTouchdowns:
        """Reads ``late_touchdowns``."""
        data = _mapping(data, where)
        return cls(
            _integer(data, "count", where), _number(data, "longest_s", where), _integer(data, "missed", where)
        )


@dataclass(frozen=True)
class InverseDynamicsTiming:
    """The whole-body inverse dynamics' rate and solve times.

    Attributes:
        rate_hz: Its rate [Hz].
        solve_ms: Its solve times [ms].
        torque_limits_relaxed_ticks: The ticks it relaxed the torque limits to find a solution.
    """

    rate_hz: int
    solve_ms: TimingStats
    torque_limits_relaxed_ticks: int

    def __post_init__(self) -> None:
        _check_number(self.rate_hz, "timing.inverse_dynamics.rate_hz")
        _check_count(self.torque_limits_relaxed_ticks, "timing.inverse_dynamics.torque_limits_relaxed_ticks")

    def to_dict(self) -> dict[str, Any]:
        """JSON ``timing.inverse_dynamics``."""
        return {
            "rate_hz": self.rate_hz,
            "solve_ms": self.solve_ms.to_dict(),
            "torque_limits_relaxed_ticks": self.torque_limits_relaxed_ticks,
        }

    @classmethod
    def from_dict(cls, data: object, where: str = "timing.inverse_dynamics") -> InverseDynamicsTiming:
        """Reads ``timing.inverse_dynamics``."""
        data = _mapping(data, where)
        return cls(
            rate_hz=_number(data, "rate_hz", where),  # type: ignore[arg-type]
            solve_ms=TimingStats.from_dict(_field(data, "solve_ms", where), f"{where}.solve_ms"),
            torque_limits_relaxed_ticks=_integer(data, "torque_limits_relaxed_ticks", where),
        )


@dataclass(frozen=True)
class MpcTiming:
    """The online MPC's settings and iteration times (MPC runs).

    Attributes:
        rate_hz: How often it re-solves, in simulated time [Hz].
        horizon_s: Its horizon [s].
        intervals: Its intervals over the horizon.
        iterations: How many iterations ran.
        solve_ms: The whole iteration (linearize, build, solve) [ms].
        linearize_build_ms: Linearizing and building the QP [ms].
        osqp_ms: OSQP's solve [ms].
        osqp_share: OSQP's share of the iterations' time, ``None`` when none ran.
        osqp_iterations_p50: OSQP's median iteration count.
        failed_solves: Iterations whose QP failed.
        rejected_solves: The failed iterations by reason, ``(reason, count)`` sorted by reason (OSQP's
            status, e.g. ``"primal infeasible"``; ``"error"`` for the asynchronous MPC's child failing);
            when any are given, the counts add up to ``failed_solves``. JSON: an object (an added field;
            absent in older reports, read as none given).
        asynchronous: How the MPC solved beside the loop (``--realtime``); ``None`` (and no key in the
            JSON) when it solved in the loop.
    """

    rate_hz: float
    horizon_s: float
    intervals: int
    iterations: int
    solve_ms: TimingStats
    linearize_build_ms: TimingStats
    osqp_ms: TimingStats
    osqp_share: float | None
    osqp_iterations_p50: float
    failed_solves: int
    asynchronous: AsyncMpcTiming | None = None
    rejected_solves: tuple[tuple[str, int], ...] = ()

    def __post_init__(self) -> None:
        _check_number(self.rate_hz, "timing.mpc.rate_hz")
        _check_number(self.horizon_s, "timing.mpc.horizon_s")
        _check_count(self.intervals, "timing.mpc.intervals")
        _check_count(self.iterations, "timing.mpc.iterations")
        _check_number(self.osqp_share, "timing.mpc.osqp_share", optional=True)
        _check_number(self.osqp_iterations_p50, "timing.mpc.osqp_iterations_p50")
        _check_count(self.failed_solves, "timing.mpc.failed_solves")
        rejected = tuple(sorted((str(reason), count) for reason, count in self.rejected_solves))
        for reason, count in rejected:
            _check_count(count, f"timing.mpc.rejected_solves.{reason}")
        if rejected and sum(count for _, count in rejected) != self.failed_solves:
            raise ControllerInputError(
                f"run report: timing.mpc.rejected_solves: the counts add up to "
                f"{sum(count for _, count in rejected)}, expected failed_solves ({self.failed_solves})"
            )
        object.__setattr__(self, "rejected_solves", rejected)

    def to_dict(self) -> dict[str, Any]:
        """JSON ``timing.mpc``."""
        return {
            "rate_hz": self.rate_hz,
            "horizon_s": self.horizon_s,
            "intervals": self.intervals,
            "iterations": self.iterations,
            "solve_ms": self.solve_ms.to_dict(),
            "linearize_build_ms": self.linearize_build_ms.to_dict(),
            "osqp_ms": self.osqp_ms.to_dict(),
            "osqp_share": self.osqp_share,
            "osqp_iterations_p50": self.osqp_iterations_p50,
            "failed_solves": self.failed_solves,
            "rejected_solves": dict(self.rejected_solves),
            **({} if self.asynchronous is None else {"asynchronous": self.asynchronous.to_dict()}),
        }

    @classmethod
    def from_dict(cls, data: object, where: str = "timing.mpc") -> MpcTiming:
        """Reads ``timing.mpc``."""
        data = _mapping(data, where)
        stats = {k: TimingStats.from_dict(_field(data, k, where), f"{where}.{k}") for k in _MPC_STATS}
        return cls(
            rate_hz=_number(data, "rate_hz", where),  # type: ignore[arg-type]
            horizon_s=_number(data, "horizon_s", where),  # type: ignore[arg-type]
            intervals=_integer(data, "intervals", where),
            iterations=_integer(data, "iterations", where),
            osqp_share=_number(data, "osqp_share", where, optional=True),
            osqp_iterations_p50=_number(data, "osqp_iterations_p50", where),  # type: ignore[arg-type]
            failed_solves=_integer(data, "failed_solves", where),
            rejected_solves=_counts(data.get("rejected_solves", {}), f"{where}.rejected_solves"),
            asynchronous=(
                AsyncMpcTiming.from_dict(data["asynchronous"], f"{where}.asynchronous")
                if "asynchronous" in data
                else None
            ),
            **stats,
        )


_MPC_STATS = ("solve_ms", "linearize_build_ms", "osqp_ms")


def _counts(data: object, where: str) -> tuple[tuple[str, int], ...]:
    """An object of counts by name (``{"primal infeasible": 2}``)."""
    data = _mapping(data, where)
    return tuple((reason, _integer(data, reason, where)) for reason in data)


@dataclass(frozen=True)
class AsyncMpcTiming:
    """The MPC solving beside the loop, in a child process (an added field, ``timing.mpc.asynchronous``).

    Attributes:
        skipped_iterations: Iterations not started because the child was still solving the previous one.
        handover_ms: From the loop taking an iteration's horizon to its solution taking over [ms] (the
            solution is then this old; the prediction bridges it).
    """

    skipped_iterations: int
    handover_ms: TimingStats

    def __post_init__(self) -> None:
        _check_count(self.skipped_iterations, "timing.mpc.asynchronous.skipped_iterations")

    def to_dict(self) -> dict[str, Any]:
        """JSON ``timing.mpc.asynchronous``."""
        return {"skipped_iterations": self.skipped_iterations, "handover_ms": self.handover_ms.to_dict()}

    @classmethod
    def from_dict(cls, data: object, where: str = "timing.mpc.asynchronous") -> AsyncMpcTiming:
        """Reads ``timing.mpc.asynchronous``."""
        data = _mapping(data, where)
        return cls(
            skipped_iterations=_integer(data, "skipped_iterations", where),
            handover_ms=TimingStats.from_dict(_field(data, "handover_ms", where), f"{where}.handover_ms"),
        )


@dataclass(frozen=True)
class WallTimeShares:
    """Where the loop's wall time went, as fractions of it (``None`` when the wall time was zero).

    Attributes:
        mujoco: Stepping the physics (and the state and contact conversions of the simulator).
        pinocchio: The inverse dynamics' kinematics and dynamics.
        osqp: The inverse dynamics' QP solves.
        qp_build: The rest of the inverse dynamics (building its QP).
        controller: The controller's targets (the MPC's iterations, the tracker's samples).
        harness: Everything else (added field; ``None`` in reports from before it).
    """

    KEYS: ClassVar[tuple[str, ...]] = ("mujoco", "pinocchio", "osqp", "qp_build", "controller")

    mujoco: float | None
    pinocchio: float | None
    osqp: float | None
    qp_build: float | None
    controller: float | None
    harness: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_number(getattr(self, f.name), f"timing.share_of_wall_time.{f.name}", optional=True)

    def items(self) -> list[tuple[str, float | None]]:
        """``(name, share)`` in the JSON's order (``harness`` only when set)."""
        return list(self.to_dict().items())

    def to_dict(self) -> dict[str, float | None]:
        """JSON ``timing.share_of_wall_time``."""
        out = {key: getattr(self, key) for key in self.KEYS}
        if self.harness is not None:
            out["harness"] = self.harness
        return out

    @classmethod
    def from_dict(cls, data: object, where: str = "timing.share_of_wall_time") -> WallTimeShares:
        """Reads ``timing.share_of_wall_time``."""
        data = _mapping(data, where)
        values = {key: _number(data, key, where, optional=True) for key in cls.KEYS}
        for key in cls.KEYS:
            _field(data, key, where)
        return cls(**values, harness=_number(data, "harness", where, optional=True))


@dataclass(frozen=True)
class RealtimePacing:
    """How a ``--realtime`` run kept pace with the wall clock (an added field, ``timing.realtime``).

    Attributes:
        kept_up: Whether the loop was never more than :data:`REALTIME_LAG_TOLERANCE_S` behind.
        late_ticks: The control ticks that ended behind the wall clock (no sleep left).
        max_lag_s: The most the simulation was behind the wall clock [s] (0 when never).
        sleep_share: The share of the wall time spent waiting for the wall clock.
        startup_wait_s: The wall time [s] the run waited, before its first tick, for the controller to be
            ready (the asynchronous MPC's child building its solver; the robot stands meanwhile), not part
            of the paced loop; ``None`` in reports written before it existed.
    """

    kept_up: bool
    late_ticks: int
    max_lag_s: float
    sleep_share: float | None
    startup_wait_s: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.kept_up, bool):
            raise ControllerInputError(
                f"timing.realtime.kept_up: expected a bool, got {_shown(self.kept_up)}"
            )
        _check_count(self.late_ticks, "timing.realtime.late_ticks")
        _check_number(self.max_lag_s, "timing.realtime.max_lag_s")
        _check_number(self.sleep_share, "timing.realtime.sleep_share", optional=True)
        _check_number(self.startup_wait_s, "timing.realtime.startup_wait_s", optional=True)

    def to_dict(self) -> dict[str, Any]:
        """JSON ``timing.realtime``."""
        return {
            "kept_up": self.kept_up,
            "late_ticks": self.late_ticks,
            "max_lag_s": self.max_lag_s,
            "sleep_share": self.sleep_share,
            **({} if self.startup_wait_s is None else {"startup_wait_s": self.startup_wait_s}),
        }

    @classmethod
    def from_dict(cls, data: object, where: str = "timing.realtime") -> RealtimePacing:
        """Reads ``timing.realtime``."""
        data = _mapping(data, where)
        return cls(
            kept_up=_boolean(data, "kept_up", where),
            late_ticks=_integer(data, "late_ticks", where),
            max_lag_s=_number(data, "max_lag_s", where),  # type: ignore[arg-type]
            sleep_share=_number(data, "sleep_share", where, optional=True),
            startup_wait_s=_number(data, "startup_wait_s", where, optional=True),
        )


REALTIME_LAG_TOLERANCE_S = 0.05
"""How far [s] a ``--realtime`` run may fall behind the wall clock and still have kept up."""


@dataclass(frozen=True)
class Timing:
    """The report's ``timing``.

    Attributes:
        inverse_dynamics: The inverse dynamics.
        share_of_wall_time: Where the wall time went.
        mpc: The MPC (MPC runs), else ``None``.
        realtime: The pacing (``--realtime`` runs), else ``None``.
    """

    inverse_dynamics: InverseDynamicsTiming
    share_of_wall_time: WallTimeShares
    mpc: MpcTiming | None = None
    realtime: RealtimePacing | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON ``timing``."""
        out: dict[str, Any] = {
            "inverse_dynamics": self.inverse_dynamics.to_dict(),
            "share_of_wall_time": self.share_of_wall_time.to_dict(),
        }
        if self.mpc is not None:
            out["mpc"] = self.mpc.to_dict()
        if self.realtime is not None:
            out["realtime"] = self.realtime.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: object, where: str = "timing") -> Timing:
        """Reads ``timing``."""
        data = _mapping(data, where)
        mpc = data.get("mpc")
        realtime = data.get("realtime")
        return cls(
            inverse_dynamics=InverseDynamicsTiming.from_dict(
                _field(data, "inverse_dynamics", where), f"{where}.inverse_dynamics"
            ),
            share_of_wall_time=WallTimeShares.from_dict(
                _field(data, "share_of_wall_time", where), f"{where}.share_of_wall_time"
            ),
            mpc=None if mpc is None else MpcTiming.from_dict(mpc, f"{where}.mpc"),
            realtime=None if realtime is None else RealtimePacing.from_dict(realtime, f"{where}.realtime"),
        )


@dataclass(frozen=True)
class PhysicsSettings:
    """The report's ``physics``.

    Attributes:
        timestep_s: The physics step [s].
        fall_height_m: The torso height over the terrain below which the robot fell [m].
        settle_time_s: The time after the motion before the goal is judged [s].
    """

    timestep_s: float
    fall_height_m: float
    settle_time_s: float

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_number(getattr(self, f.name), f"physics.{f.name}")

    def to_dict(self) -> dict[str, float]:
        """JSON ``physics``."""
        return {
            "timestep_s": self.timestep_s,
            "fall_height_m": self.fall_height_m,
            "settle_time_s": self.settle_time_s,
        }

    @classmethod
    def from_dict(cls, data: object, where: str = "physics") -> PhysicsSettings:
        """Reads ``physics``."""
        data = _mapping(data, where)
        return cls(*(_number(data, k, where) for k in ("timestep_s", "fall_height_m", "settle_time_s")))


@dataclass(frozen=True)
class BatchCell:
    """Where a ``cairn batch`` run sits in its grid (the report's ``batch``).

    Attributes:
        profile: The disturbance profile.
        seed: The run's seed.
    """

    profile: str
    seed: int

    def __post_init__(self) -> None:
        if not isinstance(self.profile, str):
            raise ControllerInputError(f"batch.profile: expected a string, got {_shown(self.profile)}")
        _check_count(self.seed, "batch.seed")

    def to_dict(self) -> dict[str, Any]:
        """JSON ``batch``."""
        return {"profile": self.profile, "seed": self.seed}

    @classmethod
    def from_dict(cls, data: object, where: str = "batch") -> BatchCell:
        """Reads ``batch``."""
        data = _mapping(data, where)
        return cls(_string(data, "profile", where), _integer(data, "seed", where))  # type: ignore[arg-type]


def _disturbance_from_dict(data: object, where: str) -> Disturbance:
    data = _mapping(data, where)
    kind = _string(data, "kind", where)
    cls = DISTURBANCE_KINDS.get(kind)  # type: ignore[arg-type]
    if cls is None:
        kinds = ", ".join(DISTURBANCE_KINDS)
        raise ControllerInputError(f"run report: {where}.kind: expected one of {kinds}, got {kind!r}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k != "kind"}
    try:
        return cls(**values)  # type: ignore[return-value]
    except (TypeError, CairnError, ValueError) as error:
        raise ControllerInputError(f"run report: {where}: expected a {kind} disturbance: {error}") from error


# --- the report ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ReferenceClockSummary:
    """What the reference clock did (:mod:`controller.control.reference_clock`).

    Attributes:
        final_lag_s: How far the reference lagged the simulation when the motion's time ran out [s].
        max_lag_s: The largest lag [s].
        slowed_s: Simulated time at a rate below 0.99 [s].
        stopped_s: Simulated time at a rate below 0.01 [s].
        waits: Late touchdowns it waited for.
        lag_capped: Whether the lag reached its cap (the clock then marched on).
        max_torso_error_m: The largest torso error [m].
    """

    final_lag_s: float
    max_lag_s: float
    slowed_s: float
    stopped_s: float
    waits: int
    lag_capped: bool
    max_torso_error_m: float

    def __post_init__(self) -> None:
        for name in ("final_lag_s", "max_lag_s", "slowed_s", "stopped_s", "max_torso_error_m"):
            _check_number(getattr(self, name), f"reference_clock.{name}")
        _check_count(self.waits, "reference_clock.waits")
        if not isinstance(self.lag_capped, bool):
            raise ControllerInputError(
                f"reference_clock.lag_capped: expected true or false, got {_shown(self.lag_capped)}"
            )

    def to_dict(self) -> dict[str, Any]:
        """JSON ``reference_clock``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: object, where: str = "reference_clock") -> ReferenceClockSummary:
        """Reads ``reference_clock``."""
        data = _mapping(data, where)
        return cls(
            final_lag_s=_number(data, "final_lag_s", where),  # type: ignore[arg-type]
            max_lag_s=_number(data, "max_lag_s", where),  # type: ignore[arg-type]
            slowed_s=_number(data, "slowed_s", where),  # type: ignore[arg-type]
            stopped_s=_number(data, "stopped_s", where),  # type: ignore[arg-type]
            waits=_integer(data, "waits", where),
            lag_capped=_boolean(data, "lag_capped", where),
            max_torso_error_m=_number(data, "max_torso_error_m", where),  # type: ignore[arg-type]
        )


@dataclass(frozen=True)
class RunReport:
    """A ``cairn.run/1`` report (``docs/formats.md``).

    Attributes:
        scenario: The scenario's name.
        motions: The motions run (names, or ``name@version`` library references in batch reports).
        controller: ``mpc`` or ``tracking``.
        disturbances: The scenario's disturbances.
        failure: Why it failed, or ``None`` on success.
        sim_time_s: Simulated time [s].
        wall_time_s: Wall time of the loop [s].
        real_time_factor: Simulated seconds per wall-clock second, ``None`` when the wall time was zero.
        goal_error: Where the torso ended from the goal.
        tracking: The tracking errors.
        leg_contacts: The control ticks with a contact of a leg link other than a foot.
        late_touchdowns: Touchdowns the contact estimate saw late.
        timing: Where the time went.
        physics: The physics settings.
        run_id: ``cairn run``'s id of the run, else ``None``.
        batch: The run's place in a ``cairn batch`` grid, else ``None``.
        composition: A composed run's junctions, else ``None``.
        external_wrench: The observer's estimate of the unmodelled wrench on the torso at the run's end
            (:mod:`controller.control.external_wrench`), ``None`` without an observer.
        reference_clock: What the reference clock did, ``None`` when it marched on with the simulation.
    """

    scenario: str
    motions: tuple[str, ...]
    controller: str
    disturbances: tuple[Disturbance, ...]
    failure: Failure | None
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float | None
    goal_error: GoalError
    tracking: TrackingErrors
    leg_contacts: int
    late_touchdowns: LateTouchdowns
    timing: Timing
    physics: PhysicsSettings
    run_id: str | None = None
    batch: BatchCell | None = None
    composition: dict[str, Any] | None = None
    external_wrench: ExternalWrench | None = None
    reference_clock: ReferenceClockSummary | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "motions", tuple(self.motions))
        if self.external_wrench is not None and not isinstance(self.external_wrench, ExternalWrench):
            raise ControllerInputError(
                f"external_wrench: expected an ExternalWrench or None, got {_shown(self.external_wrench)}"
            )
        if self.composition is not None and not isinstance(self.composition, dict):
            raise ControllerInputError(
                f"composition: expected an object or None, got {_shown(self.composition)}"
            )
        object.__setattr__(self, "disturbances", tuple(self.disturbances))
        for name in ("scenario", "controller"):
            if not isinstance(getattr(self, name), str):
                raise ControllerInputError(f"{name}: expected a string, got {_shown(getattr(self, name))}")
        for i, motion in enumerate(self.motions):
            if not isinstance(motion, str):
                raise ControllerInputError(f"motions[{i}]: expected a string, got {_shown(motion)}")
        if self.failure is not None and not isinstance(self.failure, Failure):
            raise ControllerInputError(f"failure: expected a Failure or None, got {_shown(self.failure)}")
        _check_number(self.sim_time_s, "sim_time_s")
        _check_number(self.wall_time_s, "wall_time_s")
        _check_number(self.real_time_factor, "real_time_factor", optional=True)
        _check_count(self.leg_contacts, "leg_contacts")
        if self.run_id is not None and not isinstance(self.run_id, str):
            raise ControllerInputError(f"run_id: expected a string, got {_shown(self.run_id)}")

    @property
    def success(self) -> bool:
        """Whether the run succeeded (no failure)."""
        return self.failure is None

    @property
    def failure_kind(self) -> FailureKind | None:
        """The failure's kind, or ``None`` on success."""
        return None if self.failure is None else self.failure.kind

    @property
    def failure_detail(self) -> str | None:
        """The failure's detail, or ``None`` on success."""
        return None if self.failure is None else self.failure.detail

    def with_run_id(self, run_id: str) -> RunReport:
        """This report with ``cairn run``'s id."""
        return replace(self, run_id=run_id)

    def with_composition(self, composition: dict[str, Any], motions: list[str]) -> RunReport:
        """This report of a composed run, with the composition's summary and its motions.

        The summary is ``controller.compose.composer.ComposedMotion.to_dict``: its parts and junctions, each
        with the strategy taken and its cost.
        """
        return replace(self, composition=composition, motions=tuple(motions))

    def in_batch(self, motion_reference: str, profile: str, seed: int) -> RunReport:
        """This report as ``cairn batch`` writes it: the motion as a library reference and the grid cell."""
        return replace(self, motions=(motion_reference,), batch=BatchCell(profile, seed))

    def to_dict(self) -> dict[str, Any]:
        """The JSON object in the documented key order; the optional keys last, when set."""
        out: dict[str, Any] = {
            "format": RUN_FORMAT,
            "scenario": self.scenario,
            "motions": list(self.motions),
            "controller": self.controller,
            "disturbances": [d.to_dict() for d in self.disturbances],
            "success": self.success,
            "failure": None if self.failure is None else self.failure.kind.value,
            "failure_detail": self.failure_detail,
        }
        if self.failure is not None and self.failure.time_s is not None:
            out["failure_time_s"] = self.failure.time_s
        out.update(
            {
                "sim_time_s": self.sim_time_s,
                "wall_time_s": self.wall_time_s,
                "real_time_factor": self.real_time_factor,
                "goal_error": self.goal_error.to_dict(),
                "tracking": self.tracking.to_dict(),
                "leg_contacts": self.leg_contacts,
                "late_touchdowns": self.late_touchdowns.to_dict(),
                "timing": self.timing.to_dict(),
                "physics": self.physics.to_dict(),
            }
        )
        if self.external_wrench is not None:
            out["external_wrench"] = self.external_wrench.to_dict()
        if self.reference_clock is not None:
            out["reference_clock"] = self.reference_clock.to_dict()
        if self.batch is not None:
            out["batch"] = self.batch.to_dict()
        if self.run_id is not None:
            out["run_id"] = self.run_id
        if self.composition is not None:
            out["composition"] = self.composition
        return out

    @classmethod
    def from_dict(cls, data: object) -> RunReport:
        """Reads a report's JSON object.

        Raises:
            ControllerInputError: Naming the key and what was expected, for anything that is not a
                ``cairn.run/1`` report.
        """
        data = _mapping(data, "the report")
        if data.get("format") != RUN_FORMAT:
            raise ControllerInputError(
                f"run report: format: expected {RUN_FORMAT!r}, got {_shown(data.get('format'))}"
            )
        motions = _field(data, "motions", "")
        if not isinstance(motions, list) or not all(isinstance(m, str) for m in motions):
            raise ControllerInputError(
                f"run report: motions: expected a list of strings, got {_shown(motions)}"
            )
        disturbances = _field(data, "disturbances", "")
        if not isinstance(disturbances, list):
            raise ControllerInputError(
                f"run report: disturbances: expected a list, got {_shown(disturbances)}"
            )
        success = _boolean(data, "success", "")
        failure_value = _field(data, "failure", "")
        detail = _string(data, "failure_detail", "", optional=True)
        if success:
            if failure_value is not None or detail is not None:
                raise ControllerInputError(
                    f"run report: failure: expected null when success is true, got {_shown(failure_value)}"
                )
            failure = None
        else:
            if failure_value is None:
                raise ControllerInputError(
                    "run report: failure: expected a failure kind when success is false"
                )
            failure = Failure(
                FailureKind.parse(failure_value, "run report: failure"),
                detail if detail is not None else "",
                _number(data, "failure_time_s", "", optional=True),
            )
        batch = data.get("batch")
        return cls(
            scenario=_string(data, "scenario", ""),  # type: ignore[arg-type]
            motions=tuple(motions),
            controller=_string(data, "controller", ""),  # type: ignore[arg-type]
            disturbances=tuple(
                _disturbance_from_dict(d, f"disturbances[{i}]") for i, d in enumerate(disturbances)
            ),
            failure=failure,
            sim_time_s=_number(data, "sim_time_s", ""),  # type: ignore[arg-type]
            wall_time_s=_number(data, "wall_time_s", ""),  # type: ignore[arg-type]
            real_time_factor=_number(data, "real_time_factor", "", optional=True),
            goal_error=GoalError.from_dict(_field(data, "goal_error", "")),
            tracking=TrackingErrors.from_dict(_field(data, "tracking", "")),
            leg_contacts=_integer(data, "leg_contacts", ""),
            late_touchdowns=LateTouchdowns.from_dict(_field(data, "late_touchdowns", "")),
            timing=Timing.from_dict(_field(data, "timing", "")),
            physics=PhysicsSettings.from_dict(_field(data, "physics", "")),
            run_id=_string(data, "run_id", "", optional=True),
            batch=None if batch is None else BatchCell.from_dict(batch),
            composition=data.get("composition"),
            external_wrench=_wrench_from_dict(data.get("external_wrench"), "external_wrench"),
            reference_clock=None
            if data.get("reference_clock") is None
            else ReferenceClockSummary.from_dict(data["reference_clock"]),
        )


def _wrench_from_dict(data: object, where: str) -> ExternalWrench | None:
    """Reads ``external_wrench``: ``null`` (or absent, in reports of before it) or two 3-vectors."""
    if data is None:
        return None
    data = _mapping(data, where)
    vectors = []
    for key in ("force_world", "torque_world"):
        value = _field(data, key, where)
        if (
            not isinstance(value, list)
            or len(value) != 3
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
        ):
            raise ControllerInputError(f"run report: {where}.{key}: expected 3 numbers, got {_shown(value)}")
        vectors.append(np.array(value, dtype=float))
    try:
        return ExternalWrench(*vectors)
    except ValueError as error:
        raise ControllerInputError(f"run report: {where}: {error}") from error
