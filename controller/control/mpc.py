"""The online MPC: one real-time iteration every ``1 / rate_hz`` s of simulated time, OSQP warm started.

Each iteration (:meth:`MpcController.iterate`) takes the measured state and its time ``t0`` (under
latency, older than now), blends it with the previous solution's prediction for ``t0`` (a first-order
observer against sensor noise), shifts the previous solution to the knots ``t0 + k dt`` (the offline motion
where the previous solution does not reach, and on the first iteration), linearizes the kinodynamic
model about it, builds the QP (:func:`controller.control.mpc_problem.build_mpc_qp`) and solves it. The inverse
dynamics then tracks the solution at the current time: the state and input the MPC predicts for now
(torso pose and twist, joints, feet, forces), interpolated between knots, so the time between the
measurement and now is bridged by the prediction.

OSQP has a real-time budget of ``osqp_max_iter`` iterations; when it runs out on an iterate whose
primal residual is at most ``ITERATE_MAX_RESIDUAL`` that iterate is used. When OSQP does not solve a QP
(infeasible, or out of iterations far from feasible) the previous solution is kept and the failure is
counted (``MpcStats.failed``); a run fails as ``controller_error`` only when there has never been a
solution.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pinocchio as pin

from controller.control.external_wrench import ExternalWrench
from controller.control.keyframes import DENSIFY_ABOVE_S, densify
from controller.control.kinodynamics import (
    NU,
    NX,
    BodyModel,
    KnotStates,
    LegKinematics,
    body_model,
    exp_so3,
    exp_so3_vector,
    log_so3,
    retract,
    states_from_pinocchio,
    torso_from_states,
)
from controller.control.mpc_problem import Horizon, MpcQP, MpcSettings, build_mpc_qp, mpc_terms
from controller.control.mpc_reference import GRID_DT, MpcReference
from controller.control.mpc_worker import MpcWorker, WorkerIteration
from controller.control.qp_solver import OsqpSettings, OsqpSolver, QpSolution, SolveStatus
from controller.control.reference import MotionReference
from controller.control.reference_clock import ReferenceClock
from controller.control.targets import Targets
from controller.errors import ControllerError
from controller.state import RobotState
from library.motion import Motion
from robots.model import RobotModel, load_robot
from scenarios.terrain import Terrain

ITERATE_MAX_RESIDUAL = 1e-2
"""The largest primal residual of an iterate used when OSQP ran out of iterations (rows are in m, rad,
m/s, rad/s and body weights)."""


@dataclass(frozen=True)
class MpcSolution:
    """One MPC solution at its knots ``t0 + k dt``.

    Attributes:
        t0: Knot 0's time [s].
        dt: The interval [s].
        states: N + 1 states.
        forces: (N, 4, 3) [N], world frame.
        joint_velocities: (N, 12) [rad/s].
        feet_world: Predicted foot positions (N + 1, 4, 3) [m].
        torso_position: (N + 1, 3) [m].
        torso_velocity: (N + 1, 3) [m/s].
        stance: The contact schedule per stage (N, 4).
        status: OSQP's status.
        reference_feet_world: The motion's feet at the knots (N + 1, 4, 3) [m], or ``None``.
    """

    t0: float
    dt: float
    states: KnotStates
    forces: np.ndarray
    joint_velocities: np.ndarray
    feet_world: np.ndarray
    torso_position: np.ndarray
    torso_velocity: np.ndarray
    stance: np.ndarray
    status: str
    reference_feet_world: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.states) - 1
        if self.forces.shape != (n, 4, 3) or self.joint_velocities.shape != (n, 12):
            raise ValueError("MpcSolution: inputs must be (N, 4, 3) and (N, 12)")
        if self.feet_world.shape != (n + 1, 4, 3) or self.torso_position.shape != (n + 1, 3):
            raise ValueError("MpcSolution: feet (N + 1, 4, 3) and torso (N + 1, 3) expected")

    @property
    def intervals(self) -> int:
        """N."""
        return len(self.states) - 1

    @cached_property
    def table(self) -> KnotTable:
        """The knot-wise quantities the inverse dynamics' targets interpolate (made on first use)."""
        return KnotTable.of(self)


# Columns of KnotTable.knots.
_TORSO_POSITION, _TORSO_VELOCITY, _ANGULAR_VELOCITY = slice(0, 3), slice(3, 6), slice(6, 9)
_JOINT_POSITIONS, _FEET, _REFERENCE_FEET = slice(9, 21), slice(21, 33), slice(33, 45)


@dataclass(frozen=True)
class KnotTable:
    """A solution's quantities at its knots and per interval, laid out for one interpolation per tick.

    Attributes:
        knots: Per knot, ``[torso position (3) [m], torso velocity (3) [m/s], angular velocity (3)
            [rad/s], joint positions (12) [rad], feet (12) [m], the motion's feet (12) [m] (when the
            solution has them)]``, world frame, (N + 1, 33 or 45): interpolated linearly.
        rotation_logs: ``Log(R_i+1 R_i^T)`` per interval (N, 3) [rad], world frame: the geodesic.
        com_accelerations: The COM's acceleration per interval (N, 3) [m/s^2].
        angular_accelerations: (N, 3) [rad/s^2].
        foot_velocities: The feet's velocities per interval (N, 4, 3) [m/s].
        reference_foot_velocities: The motion's feet's velocities between the knots (N, 4, 3) [m/s]
            (zero when the solution has none).
    """

    knots: np.ndarray
    rotation_logs: np.ndarray
    com_accelerations: np.ndarray
    angular_accelerations: np.ndarray
    foot_velocities: np.ndarray
    reference_foot_velocities: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.rotation_logs)
        if self.knots.shape not in ((n + 1, _FEET.stop), (n + 1, _REFERENCE_FEET.stop)):
            raise ValueError(f"KnotTable.knots: expected shape ({n + 1}, 33 or 45), got {self.knots.shape}")
        for name, shape in (
            ("rotation_logs", (n, 3)),
            ("com_accelerations", (n, 3)),
            ("angular_accelerations", (n, 3)),
            ("foot_velocities", (n, 4, 3)),
            ("reference_foot_velocities", (n, 4, 3)),
        ):
            if getattr(self, name).shape != shape:
                raise ValueError(f"KnotTable.{name}: expected shape {shape}, got {getattr(self, name).shape}")

    @classmethod
    def of(cls, solution: MpcSolution) -> KnotTable:
        """The table of a solution."""
        n, dt, states = solution.intervals, solution.dt, solution.states
        parts = [
            solution.torso_position,
            solution.torso_velocity,
            states.angular_velocity,
            states.joint_positions,
            solution.feet_world.reshape(n + 1, 12),
        ]
        reference = solution.reference_feet_world
        if reference is not None:
            parts.append(reference.reshape(n + 1, 12))
        rotation = states.rotation
        return cls(
            knots=np.concatenate(parts, axis=1),
            rotation_logs=log_so3(rotation[1:] @ np.swapaxes(rotation[:-1], -1, -2)),
            com_accelerations=np.diff(states.com_velocity, axis=0) / dt,
            angular_accelerations=np.diff(states.angular_velocity, axis=0) / dt,
            foot_velocities=np.diff(solution.feet_world, axis=0) / dt,
            reference_foot_velocities=np.zeros((n, 4, 3))
            if reference is None
            else np.diff(reference, axis=0) / dt,
        )


@dataclass
class MpcStats:
    """Per-iteration timings [s] and counts of one run.

    ``iteration_s`` and its parts are wall times (``time.perf_counter``). No CPU time is taken: on this
    kind of virtual machine ``time.thread_time`` sometimes takes milliseconds, which showed in the loop.
    """

    iteration_s: list[float] = field(default_factory=list)
    linearize_build_s: list[float] = field(default_factory=list)
    osqp_s: list[float] = field(default_factory=list)
    osqp_iterations: list[int] = field(default_factory=list)
    rejected_at_s: list[tuple[float, str]] = field(default_factory=list)
    """Each failed iteration's measured time [s] (simulated) and reason (OSQP's status, or ``error`` for
    the asynchronous MPC's child), in order."""
    last_failure: str | None = None
    skipped: int = 0
    """Iterations not started because the previous one was still being solved (asynchronous only)."""
    handover_s: list[float] = field(default_factory=list)
    """Asynchronous only: per iteration, from taking its horizon to the solution taking over [s]."""

    @property
    def failed(self) -> int:
        """How many iterations failed (their solution was not used)."""
        return len(self.rejected_at_s)

    @property
    def rejected(self) -> dict[str, int]:
        """The failed iterations by reason."""
        return dict(Counter(reason for _, reason in self.rejected_at_s))

    def reject(self, time_s: float, reason: str, detail: str | None = None) -> None:
        """Counts a failed iteration of the state measured at ``time_s`` [s]."""
        self.rejected_at_s.append((float(time_s), reason))
        self.last_failure = detail or reason


def osqp_settings(settings: MpcSettings) -> OsqpSettings:
    """OSQP's settings of the MPC: no polishing, termination checked every 5 iterations on the residuals.

    The duality-gap test of OSQP 1.x stalls these problems long after the residuals meet the tolerances;
    terminate on the residuals as OSQP 0.6 did. The contact schedule turns rows on and off every few
    iterations; infinite bounds go to OSQP as 1e4 so that no row changes its kind (see
    :attr:`~controller.control.qp_solver.OsqpSettings.unbounded_as`). Two Ruiz equilibration iterations,
    not OSQP's ten: OSQP equilibrates again on every matrix update, and the QP's variables and rows are
    already of order one (forces in body weights). On 124 QPs recorded on the reference run, against
    solutions to 1e-7: the same accuracy (force error at most 0.5 N, 1.0 N with ten), 15 % less time;
    with none or one, the states were off by up to 2.8 cm.
    """
    return OsqpSettings(
        eps_abs=settings.osqp_eps,
        eps_rel=settings.osqp_eps,
        max_iter=int(settings.osqp_max_iter),
        polishing=False,
        check_termination=5,
        check_dualgap=False,
        rho=0.1,
        scaling=2,
        # Rows are scaled to order one (m, rad, m/s, body weights): 1e4 is never reached.
        unbounded_as=1e4,
    )


def usable(result: QpSolution) -> bool:
    """Whether the MPC uses a solve's iterate.

    It does when OSQP solved the QP, or when its real-time budget ran out on a nearly feasible iterate
    (primal residual <= ``ITERATE_MAX_RESIDUAL``; the next iteration continues from it).
    """
    return result.solved or (
        result.x is not None
        and result.status is SolveStatus.MAX_ITER_REACHED
        and result.primal_residual <= ITERATE_MAX_RESIDUAL
    )


def _states_at(solution: MpcSolution, s: np.ndarray) -> KnotStates:
    """A solution's states at fractional knot indices ``s`` (linear; rotations along the geodesic)."""
    index = np.clip(np.floor(s).astype(int), 0, solution.intervals - 1)
    alpha = np.clip(s - index, 0.0, 1.0)
    states = solution.states

    def lerp(values: np.ndarray) -> np.ndarray:
        return (1 - alpha[:, None]) * values[index] + alpha[:, None] * values[index + 1]

    # Rotations along the geodesic: Exp(a Log(R_i+1 R_i^T)) R_i (R_i where a = 0).
    rotation = states.rotation[index]
    moving = alpha > 0.0
    if np.any(moving):
        logs = solution.table.rotation_logs[index[moving]]
        rotation[moving] = exp_so3(alpha[moving][:, None] * logs) @ rotation[moving]
    return KnotStates(
        lerp(states.com),
        rotation,
        lerp(states.com_velocity),
        lerp(states.angular_velocity),
        lerp(states.joint_positions),
    )


def _child_solver(
    motion: Motion,
    sample_interval_s: float | None,
    robot_id: str,
    terrain: Terrain,
    settings: MpcSettings,
) -> Callable[[Horizon], WorkerIteration]:
    """The asynchronous MPC's child's solver: the same controller, built there from picklable inputs."""
    robot = load_robot(robot_id)
    reference = (
        MotionReference(motion, robot)
        if sample_interval_s is None
        else MotionReference.resampled(motion, robot, sample_interval_s)
    )
    return MpcController(reference, robot, terrain, settings, keep_solutions_every_s=None)._solve_horizon


def _replace_knots(states: KnotStates, mask: np.ndarray, new: KnotStates) -> KnotStates:
    """``states`` with the knots where ``mask`` holds replaced by ``new`` (in order)."""
    out = []
    for name in ("com", "rotation", "com_velocity", "angular_velocity", "joint_positions"):
        values = np.array(getattr(states, name))
        values[mask] = getattr(new, name)
        out.append(values)
    return KnotStates(*out)


class MpcController:
    """The MPC as a controller of the closed loop (``controller.control.tracking.Controller``)."""

    name = "mpc"

    def __init__(
        self,
        reference: MotionReference,
        robot: RobotModel,
        terrain: Terrain,
        settings: MpcSettings | None = None,
        *,
        keep_solutions_every_s: float | None = 0.5,
        clock: ReferenceClock | None = None,
        asynchronous: bool = False,
    ) -> None:
        """Prepares the MPC for one motion.

        Args:
            reference: The offline motion.
            robot: The robot model.
            terrain: The planned terrain (the MPC never sees the simulated one).
            settings: Horizon, rate, weights and limits; the defaults when ``None``.
            keep_solutions_every_s: Keep a solution this often [s] of simulated time (for plots);
                ``None`` keeps none.
            clock: The reference clock: each horizon samples the motion from the clock's time of the
                measurement on at its rate (velocities scaled by it); the identity when ``None``.
            asynchronous: Solve beside the loop, in a child process (``controller.control.mpc_worker``;
                for a loop paced to wall time): the first iteration, and every one until the child is
                ready, runs in the loop; later ones are solved while the loop goes on with the last
                solution, which the new one replaces at the first tick after it is ready; an iteration
                due while one is being solved is skipped (``stats.skipped``). :meth:`close` stops the
                child. ``False`` (the default) solves in the loop, deterministically.
        """
        self.settings = settings or MpcSettings.for_robot(robot)
        self.robot = robot
        self.terrain = terrain
        interval = reference.sample_interval_s
        if interval is not None and interval > DENSIFY_ABOVE_S:
            # Coarse keyframes: the swings the MPC tracks and its contact schedule, reconstructed.
            reference = densify(reference, robot, terrain)
        self.motion_reference = reference
        self.body: BodyModel = body_model(robot)
        self.legs = LegKinematics(robot)
        self.reference = MpcReference(reference, self.body, terrain)
        self.solution: MpcSolution | None = None
        self.clock = clock or ReferenceClock.identity()
        self.stats = MpcStats()
        self.kept: list[MpcSolution] = []
        self._keep_every = keep_solutions_every_s
        self._next_keep = 0.0
        self._next_solve = -np.inf
        self._solver = OsqpSolver(osqp_settings(self.settings), name="MPC's QP")
        self._terms = mpc_terms(self.settings, terrain)
        self._asynchronous = asynchronous
        self._worker: MpcWorker | None = None
        if asynchronous:  # the child starts now and is ready a few seconds later
            spec = (reference.motion, reference.sample_interval_s, robot.robot_id, terrain, self.settings)
            self._worker = MpcWorker(_child_solver, spec)
        self._submitted_at = 0.0
        self._submitted_time_s = 0.0  # the measured time [s] of the iteration the worker solves
        self.external_wrench: ExternalWrench | None = None
        """The estimated external wrench the model carries (:meth:`targets` sets it), ``None``: none."""

    @property
    def asynchronous(self) -> bool:
        """Whether iterations after the first are solved beside the loop, in a child process."""
        return self._asynchronous

    def wait_until_ready(self, timeout_s: float) -> bool:
        """Waits at most ``timeout_s`` [s] for the asynchronous MPC's child to be ready; whether it is.

        Solving in the loop (not asynchronous), the MPC is always ready. A loop paced to wall time calls
        this before its first tick, so that it does not solve in the loop while the child starts.

        Raises:
            ControllerError: The child failed to build its solver, or is gone.
        """
        return self._worker is None or self._worker.poll_ready(timeout_s)

    # ---- the controller interface ----

    def targets(
        self, time_s: float, measured: RobotState, external_wrench: ExternalWrench | None = None
    ) -> Targets:
        """Re-solves when due (every ``1 / rate_hz`` s), then the solution's prediction at ``time_s``.

        ``external_wrench`` (the inverse dynamics' estimate) is what the next iterations' model carries.

        Raises:
            ControllerError: When no MPC solution exists yet.
        """
        if external_wrench is not None:
            self.external_wrench = external_wrench
        if self._worker is not None:
            self._take(self._worker.receive())
        if time_s >= self._next_solve - 1e-9:
            self._next_solve = time_s + 1.0 / self.settings.rate_hz
            if self._asynchronous and self.solution is not None:
                self._submit(measured)
            else:
                self.iterate(measured)
        if self.solution is None:
            raise ControllerError(f"the MPC has no solution (OSQP: {self.stats.last_failure})")
        return self.prediction(time_s)

    # ---- one real-time iteration ----

    def horizon(self, measured: RobotState) -> Horizon:
        """The knots from the measured state's time and the trajectory to linearize about."""
        settings = self.settings
        n, dt = settings.intervals, settings.dt
        t0 = float(measured.time)
        times = t0 + dt * np.arange(n + 1)
        # The reference at the clock's times: from its time of the measurement on, at its rate now.
        clock = self.clock
        rate = clock.rate
        grid = self.reference.indices(clock.reference_time(t0) + rate * dt * np.arange(n + 1))
        ref = self.reference
        nominal = ref.states.take(grid)
        forces = ref.forces[grid[:-1]].copy()
        joint_velocities = ref.joint_velocities[grid[:-1]].copy()
        previous = self.solution
        predicted = None  # the previous solution's prediction for t0, when it reaches that far
        if previous is not None:
            s = (times - previous.t0) / previous.dt
            inside = s <= previous.intervals - 1e-9
            if np.any(inside):
                nominal = _replace_knots(nominal, inside, _states_at(previous, s[inside]))
                if inside[0]:
                    predicted = nominal.take(slice(0, 1))
            stage_s = s[:-1]
            usable = stage_s <= previous.intervals - 1
            if np.any(usable):
                index = np.clip(np.floor(stage_s[usable]).astype(int), 0, previous.intervals - 1)
                # A foot the schedule now has in swing gets no force.
                stance = ref.contact[grid[:-1]][usable]
                forces[usable] = np.where(stance[..., None], previous.forces[index], 0.0)
                joint_velocities[usable] = previous.joint_velocities[index]
        measured_state = states_from_pinocchio(self.body, measured.q, measured.v)
        if predicted is not None:
            measured_state = self._observe(measured_state, predicted)
        return Horizon(
            t0, dt, measured_state, nominal, forces, joint_velocities, grid, self.external_wrench, rate
        )

    def _observe(self, measured: KnotStates, predicted: KnotStates) -> KnotStates:
        """The initial state: the measurement blended with the previous solution's prediction for its time.

        A first-order observer (``MpcSettings.measurement_gain_*``; gains of 1 trust the measurement
        alone): without it, every iteration starts from the measurement's noise and the inverse
        dynamics, tracking that start, turns velocity noise into a random walk of the robot.
        """
        g_pose, g_velocity = self.settings.measurement_gain_pose, self.settings.measurement_gain_velocity

        def blend(gain: float, guess: np.ndarray, seen: np.ndarray) -> np.ndarray:
            return guess + gain * (seen - guess)

        correction = pin.log3(measured.rotation[0] @ predicted.rotation[0].T)
        return KnotStates(
            blend(g_pose, predicted.com, measured.com),
            (pin.exp3(g_pose * correction) @ predicted.rotation[0])[None],
            blend(g_velocity, predicted.com_velocity, measured.com_velocity),
            blend(g_velocity, predicted.angular_velocity, measured.angular_velocity),
            blend(g_pose, predicted.joint_positions, measured.joint_positions),
        )

    def build(self, measured: RobotState) -> MpcQP:
        """Linearizes and builds this iteration's QP (no solver)."""
        return self._qp(self.horizon(measured))

    def _qp(self, horizon: Horizon) -> MpcQP:
        """Linearizes and builds the QP of a horizon."""
        return build_mpc_qp(
            self.body, self.legs, self.reference, self.terrain, horizon, self.settings, terms=self._terms
        )

    def iterate(self, measured: RobotState) -> MpcSolution | None:
        """One real-time iteration: linearize, build, solve; keeps the solution.

        Returns:
            The new solution, or ``None`` when OSQP did not solve the QP (the previous one is kept).
        """
        began = time.perf_counter()
        iteration = self._solve_horizon(self.horizon(measured), began)
        self._record(iteration, measured.time)
        return iteration.solution

    def _solve_horizon(self, horizon: Horizon, began: float | None = None) -> WorkerIteration:
        """Builds, solves and reads one horizon's QP; changes nothing (the worker's iteration too).

        ``began`` is when the iteration began (``perf_counter``), before its horizon was taken.
        """
        began = time.perf_counter() if began is None else began
        qp = self._qp(horizon)
        built = time.perf_counter()
        result = self._solve(qp)
        solved = time.perf_counter()
        status = result.status.value
        solution = self._read(qp, qp.scale * result.x, status) if usable(result) else None
        return WorkerIteration(
            solution, status, built - began, solved - built, result.iterations, time.perf_counter() - began
        )

    def _record(self, iteration: WorkerIteration, time_s: float) -> None:
        """Counts an iteration (of the state measured at ``time_s`` [s]) and keeps its solution.

        An iteration that did not solve keeps the previous solution.
        """
        stats = self.stats
        stats.linearize_build_s.append(iteration.linearize_build_s)
        stats.osqp_s.append(iteration.osqp_s)
        stats.osqp_iterations.append(iteration.osqp_iterations)
        stats.iteration_s.append(iteration.iteration_s)
        solution = iteration.solution
        if solution is None:
            stats.reject(time_s, iteration.status)
            return
        self.solution = solution
        if self._keep_every is not None and solution.t0 >= self._next_keep - 1e-9:
            self.kept.append(solution)
            self._next_keep = solution.t0 + self._keep_every

    def _submit(self, measured: RobotState) -> None:
        """Hands the iteration due now to the worker, unless it is busy; solves here until it is ready."""
        if self._worker is None or not self._worker.poll_ready():
            self.iterate(measured)
            return
        if self._worker.busy:
            self.stats.skipped += 1
            return
        self._submitted_at = time.perf_counter()
        self._submitted_time_s = measured.time
        self._worker.submit(self.horizon(measured))

    def _take(self, iteration: WorkerIteration | None) -> None:
        """Takes over a worker's finished iteration (nothing when ``None``)."""
        if iteration is None:
            return
        self.stats.handover_s.append(time.perf_counter() - self._submitted_at)
        self._record(iteration, self._submitted_time_s)

    def close(self) -> None:
        """Stops the asynchronous MPC's worker, counting the iteration it was solving; idempotent."""
        worker, self._worker = self._worker, None
        if worker is None:
            return
        try:
            if worker.ready:
                self._take(worker.wait())
        except ControllerError as error:  # the run is over: counted, not raised
            self.stats.reject(self._submitted_time_s, "error", str(error))
        finally:
            worker.close()

    def evaluate(self, measured: RobotState) -> tuple[MpcQP, QpSolution, MpcSolution | None]:
        """One iteration that changes nothing: the QP, OSQP's answer and the solution (``None`` unsolved).

        The trajectory composer's transition cost (``controller.compose.junction_cost``); the controller's
        own solution, statistics and warm start stay as they were.
        """
        qp = self.build(measured)
        result = OsqpSolver(osqp_settings(self.settings), name="MPC's QP").solve(
            qp, warm_start=np.zeros(qp.n)
        )
        solution = self._read(qp, qp.scale * result.x, result.status.value) if usable(result) else None
        return qp, result, solution

    def _solve(self, qp: MpcQP) -> QpSolution:
        """OSQP on the QP, warm started at zero deviation (the nominal is the shifted previous solution).

        Raises:
            ControllerError: OSQP refused the QP or failed.
        """
        return self._solver.solve(qp, warm_start=np.zeros(qp.n))

    def _read(self, qp: MpcQP, z: np.ndarray, status: str) -> MpcSolution:
        horizon, lin = qp.horizon, qp.linearization
        n = len(horizon.nominal) - 1
        dx = np.zeros((n + 1, NX))
        dx[1:] = z[: n * NX].reshape(n, NX)
        du = z[n * NX :].reshape(n, NU)
        states = retract(qp.nominal, dx)
        forces = horizon.nominal_forces + du[:, :12].reshape(n, 4, 3)
        joint_velocities = horizon.nominal_joint_velocities + du[:, 12:]
        feet = lin.feet_world + lin.foot_displacements(dx, self.legs.leg_joints)
        torso_position, torso_velocity = torso_from_states(self.body, states)
        return MpcSolution(
            horizon.t0,
            horizon.dt,
            states,
            forces,
            joint_velocities,
            feet,
            torso_position,
            torso_velocity,
            qp.stance,
            status,
            self.reference.feet_world[horizon.grid],
        )

    # ---- what the inverse dynamics tracks ----

    def prediction(self, time_s: float) -> Targets:
        """The solution's state and input at ``time_s`` [s], as targets for the inverse dynamics.

        The solution is a trajectory in simulated time (its reference was sampled at the clock's times);
        the contact schedule is the motion's at the clock's time of ``time_s``. The knot-wise quantities
        come from the solution's :class:`KnotTable` (made once per solution), so a tick interpolates one
        row pair and one rotation.
        """
        sol = self.solution
        if sol is None:
            raise ControllerError("the MPC has no solution yet")
        table = sol.table
        tau = self.clock.reference_time(time_s)
        s = min(max((time_s - sol.t0) / sol.dt, 0.0), sol.intervals - 1e-9)
        i = int(s)
        a = s - i
        row = (1 - a) * table.knots[i] + a * table.knots[i + 1]
        rotation = sol.states.rotation[i]
        if a > 0.0:
            rotation = exp_so3_vector(a * table.rotation_logs[i]) @ rotation
        quaternion = pin.Quaternion(rotation).coeffs()
        contact = self.motion_reference.contact_at(tau)
        feet = row[_FEET].reshape(4, 3)
        foot_velocities = table.foot_velocities[i]
        if sol.reference_feet_world is not None and not contact.all():
            # Between knots a swing foot follows the motion's own curve (its apex over an edge), not the
            # straight line between the knots' feet: add the motion's departure from that line, and its rate.
            ref = self.reference
            j = int(ref.indices(np.array([tau]))[0])
            lo, hi = max(j - 1, 0), min(j + 1, len(ref.feet_world) - 1)
            ref_velocity = (ref.feet_world[hi] - ref.feet_world[lo]) / (max(hi - lo, 1) * GRID_DT)
            swing = ~contact[:, None]
            feet = feet + np.where(swing, ref.feet_world[j] - row[_REFERENCE_FEET].reshape(4, 3), 0.0)
            foot_velocities = foot_velocities + np.where(
                swing, self.clock.rate * ref_velocity - table.reference_foot_velocities[i], 0.0
            )
        j = min(i + 1, sol.intervals - 1)
        joint_velocities = (1 - a) * sol.joint_velocities[i] + a * sol.joint_velocities[j]
        return Targets(
            base_position=row[_TORSO_POSITION],
            base_quaternion_xyzw=np.array(quaternion),
            base_linear_velocity=row[_TORSO_VELOCITY],
            base_angular_velocity=row[_ANGULAR_VELOCITY],
            base_linear_acceleration=table.com_accelerations[i],
            base_angular_acceleration=table.angular_accelerations[i],
            joint_positions=row[_JOINT_POSITIONS],
            joint_velocities=joint_velocities,
            foot_positions=feet,
            foot_velocities=foot_velocities,
            foot_accelerations=np.zeros((4, 3)),
            contact=contact,
            contact_forces=sol.forces[i],
        )
