"""The unmodelled external wrench on the torso: its value type and the observer that estimates it.

A payload, a centre of mass off its model's, a robot heavier than its model or motors weaker than
commanded all show as a steady wrench the model does not have. :class:`WrenchObserver` estimates it from
the equations of motion, with no force sensor, every inverse-dynamics tick:

1. The residual of the model's dynamics over the last tick, ``r = M a + h - S' tau`` (18), with ``a`` the
   finite difference of the measured velocities and ``tau`` the torques commanded over that interval
   (the measured state is as late as the sensor makes it; the torques are looked up at its time).
2. The contact forces from each stance leg's three joint rows: ``J_leg' f_i = r_leg``, so
   ``f_i = J_leg'^-1 r_leg`` (the way a legged robot without foot sensors estimates them). Stance is the
   contact estimate's (``RobotState.foot_contact``), else the schedule's.
3. What the contact forces do not explain on the six rows of the floating base is the external wrench:
   ``J_base' w = r_base - J_c,base' f`` with ``J_base`` the torso frame's world-aligned Jacobian, so ``w`` is
   a force [N] and a torque about the torso's origin [N m], both world frame.
4. Each sample is clipped (``sample_limit_*``: an impact is not a payload) and low-pass filtered with the
   time constant ``time_constant_s``; the estimate is clipped to ``estimate_limit_*``.

The estimate is the inverse dynamics' (``WholeBodyController``): its floating-base rows count on it, and the
closed loop passes it to the MPC, whose kinodynamic model carries it over the horizon
(``controller.control.kinodynamics.step``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from controller.control.contact_model import STANDARD_GRAVITY
from controller.errors import ControllerInputError
from controller.scaling import RobotScale
from controller.trusted import trusted
from robots.model import RobotModel

try:  # numpy's LAPACK gesv kernels, which np.linalg.solve calls after its argument checks
    from numpy.linalg import _umath_linalg
except ImportError:  # pragma: no cover - another numpy layout: np.linalg.solve only
    _umath_linalg = None

_TIME_EPS = 1e-9


@dataclass(frozen=True)
class ExternalWrench:
    """A wrench on the torso, world frame.

    Attributes:
        force_world: The force [N], (3,).
        torque_world: The torque about the torso frame's origin [N m], (3,).
    """

    force_world: np.ndarray
    torque_world: np.ndarray

    def __post_init__(self) -> None:
        for name in ("force_world", "torque_world"):
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"ExternalWrench.{name}: expected 3 finite numbers, got {value!r}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def zero(cls) -> ExternalWrench:
        """No wrench."""
        return cls(np.zeros(3), np.zeros(3))

    @classmethod
    def _adopt(cls, force_world: np.ndarray, torque_world: np.ndarray) -> ExternalWrench:
        """The wrench of two new float arrays (3,) that nobody else writes to, without copying them.

        For the observer, which builds fresh arrays every update: they are made read-only and kept, after
        the same finiteness check as the constructor's (which raises its error on a non-finite value).
        """
        finite = np.logical_and.reduce
        if not (finite(np.isfinite(force_world)) and finite(np.isfinite(torque_world))):
            return cls(force_world, torque_world)  # which raises its error
        force_world.setflags(write=False)
        torque_world.setflags(write=False)
        return trusted(cls, force_world=force_world, torque_world=torque_world)

    def torque_about(self, point_world: np.ndarray, torso_origin_world: np.ndarray) -> np.ndarray:
        """The torque about another point [N m]: ``tau_p = tau_o + (o - p) x F``."""
        lever = np.asarray(torso_origin_world, dtype=float) - np.asarray(point_world, dtype=float)
        return self.torque_world + np.cross(lever, self.force_world)

    def generalized(self, base_jacobian: np.ndarray) -> np.ndarray:
        """Its generalized force (18,): ``J_base' [F; tau_o]``, the torso's world-aligned Jacobian (6, 18)."""
        return base_jacobian.T @ np.concatenate([self.force_world, self.torque_world])

    def to_dict(self) -> dict[str, list[float]]:
        """``{"force_world": [..], "torque_world": [..]}``, each component rounded to 4 decimals [N, N m]."""
        return {
            "force_world": [round(float(x), 4) for x in self.force_world],
            "torque_world": [round(float(x), 4) for x in self.torque_world],
        }


@dataclass(frozen=True)
class ObserverSettings:
    """The observer's filter and limits.

    Attributes:
        time_constant_s: The low-pass filter's time constant [s], > 0.
        sample_limit_force: The largest force a single sample contributes, in body weights, > 0.
        sample_limit_torque: The largest torque a single sample contributes [N m], > 0.
        estimate_limit_force: The largest force estimated, in body weights, > 0.
        estimate_limit_torque: The largest torque estimated [N m], > 0.
        history_s: How long the commanded torques are kept [s] (longer than any latency), > 0.
    """

    time_constant_s: float = 0.25
    sample_limit_force: float = 0.5
    sample_limit_torque: float = 60.0
    estimate_limit_force: float = 0.35
    estimate_limit_torque: float = 40.0
    history_s: float = 0.5

    @classmethod
    def for_robot(cls, robot: RobotModel) -> ObserverSettings:
        """The observer of a robot: the torque caps tuned on ANYmal C, scaled by its mass and size.

        The force caps are in body weights already.
        """
        scale, tuned = RobotScale.of(robot), cls()
        return cls(
            sample_limit_torque=scale.torque_nm(tuned.sample_limit_torque),
            estimate_limit_torque=scale.torque_nm(tuned.estimate_limit_torque),
        )

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ControllerInputError(
                    f"ObserverSettings.{name}: expected a finite number > 0, got {value!r}"
                )


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = math.sqrt(float(vector @ vector))
    return vector if norm <= limit else vector * (limit / norm)


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` (the same LAPACK call, so the same numbers) without its checks' overhead.

    ``a`` is (..., n, n), ``b`` (n,) or (..., n, k). A singular matrix makes the kernel write NaN (and flag
    an invalid operation: call this under ``np.errstate(invalid="ignore")`` or it warns); then, on any
    other NaN, or for arrays other than float64 ones, ``np.linalg.solve`` runs instead and raises (or
    returns) what it does.

    Raises:
        np.linalg.LinAlgError: When ``a`` is singular.
    """
    if _umath_linalg is None or a.dtype != np.float64 or b.dtype != np.float64:
        return np.linalg.solve(a, b)
    kernel = _umath_linalg.solve1 if b.ndim == 1 else _umath_linalg.solve
    x = kernel(a, b, signature="dd->d")
    if math.isnan(np.add.reduce(x, axis=None)):  # NaN in any entry (or +inf and -inf: solved again too)
        return np.linalg.solve(a, b)
    return x


class WrenchObserver:
    """Estimates the external wrench on the torso from the measured states and the commanded torques.

    Feed it every tick: :meth:`record_torques` with the torques commanded from a tick's time on, and
    :meth:`update` with each measured state's kinematics (see the module docstring).

    Args:
        mass_kg: The model's mass [kg] (the limits are in body weights), > 0.
        leg_columns: Per leg, its three joints' columns of ``v`` (after the six of the base), (4, 3).
        settings: Filter and limits; the defaults when ``None``.
    """

    def __init__(
        self, mass_kg: float, leg_columns: np.ndarray, settings: ObserverSettings | None = None
    ) -> None:
        if not (math.isfinite(mass_kg) and mass_kg > 0.0):
            raise ControllerInputError(f"WrenchObserver: expected a mass > 0 kg, got {mass_kg}")
        columns = np.asarray(leg_columns, dtype=int)
        if columns.shape != (4, 3):
            raise ControllerInputError(f"WrenchObserver: expected leg columns (4, 3), got {columns.shape}")
        self.settings = settings or ObserverSettings()
        self.weight = mass_kg * STANDARD_GRAVITY
        self._legs = columns
        self._commands: deque[tuple[float, np.ndarray]] = deque()
        self._previous: tuple[float, np.ndarray] | None = None  # (time, v) of the last measurement
        self._force = np.zeros(3)
        self._torque = np.zeros(3)
        self._estimate = ExternalWrench.zero()
        self.samples = 0
        # The flat indices (4, 3, 3) in the stacked foot Jacobians (12, 18) of each leg's (3, 3) block,
        # transposed: entry [i, j, k] is foot i's row k, its leg's joint column j.
        rows = (3 * np.arange(4))[:, None, None] + np.arange(3)[None, None, :]
        self._blocks_transposed = rows * 18 + columns[:, :, None]
        # Each leg's three joint columns as (4, 3, 1), the right-hand sides of the legs' systems.
        self._leg_rows = columns[:, :, None]

    @property
    def estimate(self) -> ExternalWrench:
        """The filtered estimate (zero until the first sample)."""
        return self._estimate

    def reset(self) -> None:
        """Forgets everything (a new run, or a robot set down elsewhere)."""
        self._commands.clear()
        self._previous = None
        self._force = np.zeros(3)
        self._torque = np.zeros(3)
        self._estimate = ExternalWrench.zero()
        self.samples = 0

    def record_torques(self, time_s: float, torques: np.ndarray) -> None:
        """The joint torques [N m] (12,) commanded from ``time_s`` [s] on (until the next record)."""
        torques = np.asarray(torques, dtype=float)
        if torques.shape != (12,):
            raise ControllerInputError(f"WrenchObserver.record_torques: expected (12,), got {torques.shape}")
        commands = self._commands
        commands.append((float(time_s), torques.copy()))
        # Keep the record in force at the last measurement and the newer ones (within history_s).
        oldest = time_s - self.settings.history_s
        if self._previous is not None:
            oldest = max(oldest, self._previous[0])
        while len(commands) > 1 and commands[1][0] <= oldest + _TIME_EPS:
            commands.popleft()

    def _torques_at(self, time_s: float) -> np.ndarray | None:
        """The torques commanded at ``time_s``: the newest record at or before it."""
        found = None
        for t, torques in self._commands:
            if t <= time_s + _TIME_EPS:
                found = torques
            else:
                break
        return found

    def sample(
        self,
        dt_s: float,
        velocity: np.ndarray,
        previous_velocity: np.ndarray,
        torques: np.ndarray,
        mass_matrix: np.ndarray,
        nonlinear: np.ndarray,
        contact_jacobian: np.ndarray,
        base_jacobian: np.ndarray,
        stance: np.ndarray,
    ) -> np.ndarray:
        """One unfiltered sample ``[F (3), tau_o (3)]`` (world) of the wrench, before clipping.

        Args:
            dt_s: The time between the two velocities [s], > 0.
            velocity: ``v`` now, Pinocchio convention (18,).
            previous_velocity: ``v`` ``dt_s`` earlier.
            torques: The joint torques commanded in between [N m] (12,).
            mass_matrix: ``M`` (18, 18) at the state.
            nonlinear: ``h`` (18,).
            contact_jacobian: The feet's world-aligned linear Jacobians, stacked (12, 18).
            base_jacobian: The torso frame's world-aligned Jacobian (6, 18).
            stance: Which feet bear weight (4,).
        """
        acceleration = (np.asarray(velocity) - np.asarray(previous_velocity)) / dt_s
        residual = mass_matrix @ acceleration + nonlinear
        residual[6:] -= torques
        base_residual = residual[:6]
        # The solves' kernels flag a singular matrix as an invalid operation: not a warning here (_solve).
        with np.errstate(all="ignore"):
            if np.logical_or.reduce(stance, axis=None):  # stance.any(), without its Python wrapper
                # (4, 3, 3): each foot's velocity per its leg's joint velocities, transposed.
                blocks = np.asarray(contact_jacobian, dtype=float).take(self._blocks_transposed)
                try:
                    forces = _solve(blocks, residual.take(self._leg_rows))[..., 0]
                except np.linalg.LinAlgError:
                    return np.zeros(6)  # a singular (straight) leg tells nothing of its force: no sample
                forces[~stance] = 0.0
                base_residual = base_residual - contact_jacobian[:, :6].T @ forces.ravel()
            return _solve(np.asarray(base_jacobian, dtype=float)[:, :6].T, base_residual)

    def update(
        self,
        time_s: float,
        velocity: np.ndarray,
        mass_matrix: np.ndarray,
        nonlinear: np.ndarray,
        contact_jacobian: np.ndarray,
        base_jacobian: np.ndarray,
        stance: np.ndarray,
    ) -> ExternalWrench:
        """Takes a measured state (its time [s], ``v`` and the model's terms there); returns the estimate.

        A measurement no newer than the last one, or one with no torques recorded before the last one,
        changes nothing.
        """
        velocity = np.asarray(velocity, dtype=float)
        previous, self._previous = self._previous, (float(time_s), velocity.copy())
        if previous is None or time_s <= previous[0] + _TIME_EPS:
            if previous is not None and time_s <= previous[0] + _TIME_EPS:
                self._previous = previous
            return self.estimate
        torques = self._torques_at(previous[0])
        if torques is None:
            return self.estimate
        dt = float(time_s) - previous[0]
        raw = self.sample(
            dt,
            velocity,
            previous[1],
            torques,
            mass_matrix,
            nonlinear,
            contact_jacobian,
            base_jacobian,
            stance,
        )
        s = self.settings
        force = _clip_norm(raw[:3], s.sample_limit_force * self.weight)
        torque = _clip_norm(raw[3:], s.sample_limit_torque)
        gain = min(dt / s.time_constant_s, 1.0)
        self._force = _clip_norm(
            self._force + gain * (force - self._force), s.estimate_limit_force * self.weight
        )
        self._torque = _clip_norm(self._torque + gain * (torque - self._torque), s.estimate_limit_torque)
        # _clip_norm returns new arrays (the filter never writes into its state): the estimate keeps them.
        self._estimate = ExternalWrench._adopt(self._force, self._torque)
        self.samples += 1
        return self._estimate
