"""One OSQP adapter for every controller QP: a fixed sparsity pattern, value updates, warm starts.

A QP is ``min 1/2 x'Px + q'x  s.t.  lower <= Ax <= upper`` (:class:`SparseQP`, ``P`` as its upper triangle).
:class:`OsqpSolver` sets OSQP up on the first QP and again only when the sparsity pattern changes; after
that it passes the new values (``Px``, ``Ax``, ``q``, bounds) to ``update``. Each solve returns a
:class:`QpSolution` with OSQP's status as a :class:`SolveStatus`, the iterate, its residuals, the iteration
count and the time OSQP spent. Whether a solution is usable is decided here, once: :attr:`QpSolution.solved`.

OSQP's errors (bad data, a failed setup) are raised again as :class:`~controller.errors.ControllerError`;
bad settings are :class:`~controller.errors.ControllerInputError`.

OSQP installs its own SIGINT handler while it solves and answers a SIGINT by ending the solve as
``interrupted``: the process's own handler never sees it. The adapter sends the signal again to the main
thread after such a solve, so Ctrl-C reaches the program (``cairn control``'s stop, Python's
``KeyboardInterrupt``). The main thread, not the solving one: a thread that blocks SIGINT (every thread
under :class:`~library.stop_signals.StopSignals`) would keep a signal raised in it pending for good, and
the kernel hands a process's SIGINT to any thread that does not block it (OpenBLAS's, started before the
block), where OSQP's handler takes it for a solve in another thread.
"""

from __future__ import annotations

import enum
import math
import signal
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import osqp
from scipy import sparse

from controller.errors import ControllerError, ControllerInputError


class SolveStatus(enum.Enum):
    """OSQP's outcome of one solve."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved inaccurate"
    MAX_ITER_REACHED = "maximum iterations reached"
    PRIMAL_INFEASIBLE = "primal infeasible"
    PRIMAL_INFEASIBLE_INACCURATE = "primal infeasible inaccurate"
    DUAL_INFEASIBLE = "dual infeasible"
    DUAL_INFEASIBLE_INACCURATE = "dual infeasible inaccurate"
    TIME_LIMIT_REACHED = "run time limit reached"
    NON_CONVEX = "problem non convex"
    INTERRUPTED = "interrupted"
    UNSOLVED = "unsolved"

    @classmethod
    def from_osqp(cls, status: str) -> SolveStatus:
        """The status of OSQP's ``info.status`` text (unknown texts are ``UNSOLVED``)."""
        member = _STATUS_BY_TEXT.get(status) if isinstance(status, str) else None
        if member is None:
            member = _STATUS_BY_TEXT.get(str(status).strip().lower(), cls.UNSOLVED)
        return member


_STATUS_BY_TEXT: dict[str, SolveStatus] = {member.value: member for member in SolveStatus}


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP's settings that cairn's QPs use (OSQP's own defaults otherwise).

    Attributes:
        eps_abs: Absolute tolerance of the residuals, > 0.
        eps_rel: Relative tolerance of the residuals, >= 0.
        max_iter: Iteration limit per solve, >= 1 (a work bound: the same on any machine).
        polishing: Whether OSQP polishes a solution (an extra, more accurate step).
        check_termination: How often OSQP checks termination [iterations], >= 1.
        check_dualgap: Whether termination also needs a small duality gap (OSQP 1.x's default);
            off, OSQP terminates on the residuals as OSQP 0.6 did.
        rho: The initial ADMM step size, > 0.
        adaptive_rho: Whether OSQP adapts ``rho``.
        scaling: Ruiz equilibration iterations, >= 0 (OSQP's default 10). OSQP scales the data again on
            every matrix update, so fewer iterations make an update cheaper.
        adaptive_rho_interval: How often OSQP may adapt ``rho`` [iterations], >= 1. OSQP's default (0)
            picks the interval from the measured setup time, which makes the iterates depend on the
            machine's speed and load; a fixed interval keeps every solve deterministic.
        unbounded_as: ``None``, or a bound ``B > 0`` that stands for "no bound" when the QP goes to OSQP:
            infinite bounds become ``-B`` and ``B``. OSQP gives loose rows (both bounds infinite), equality
            rows and inequality rows each their own step size; when a schedule turns rows from one kind into
            another between solves, OSQP refactorises its KKT system once more and restarts its step-size
            adaptation. With a ``B`` far beyond any value the rows reach, those rows stay inequalities and
            the solution is the same. Only for QPs whose rows are scaled to order one.
    """

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 4000
    polishing: bool = False
    check_termination: int = 25
    check_dualgap: bool = True
    rho: float = 0.1
    adaptive_rho: bool = True
    scaling: int = 10
    adaptive_rho_interval: int = 50
    unbounded_as: float | None = None

    def __post_init__(self) -> None:
        if self.unbounded_as is not None and not (
            math.isfinite(self.unbounded_as) and self.unbounded_as > 0.0
        ):
            raise ControllerInputError(
                f"OSQP unbounded_as: expected None or a finite number > 0, got {self.unbounded_as}"
            )
        for name in ("eps_abs", "rho"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ControllerInputError(f"OSQP {name}: expected a finite number > 0, got {value}")
        if not (math.isfinite(self.eps_rel) and self.eps_rel >= 0.0):
            raise ControllerInputError(f"OSQP eps_rel: expected a finite number >= 0, got {self.eps_rel}")
        for name in ("max_iter", "check_termination", "adaptive_rho_interval"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ControllerInputError(f"OSQP {name}: expected an integer >= 1, got {value!r}")
        if isinstance(self.scaling, bool) or not isinstance(self.scaling, int) or self.scaling < 0:
            raise ControllerInputError(f"OSQP scaling: expected an integer >= 0, got {self.scaling!r}")

    def as_osqp(self) -> dict[str, object]:
        """The keyword arguments of ``osqp.OSQP.setup``."""
        return {
            "verbose": False,
            "warm_starting": True,
            "eps_abs": self.eps_abs,
            "eps_rel": self.eps_rel,
            "max_iter": self.max_iter,
            "polishing": self.polishing,
            "check_termination": self.check_termination,
            "check_dualgap": self.check_dualgap,
            "rho": self.rho,
            "adaptive_rho": self.adaptive_rho,
            "scaling": self.scaling,
            "adaptive_rho_interval": self.adaptive_rho_interval,
        }


@dataclass(frozen=True)
class SparseQP:
    """``min 1/2 x'Px + q'x  s.t.  lower <= Ax <= upper``.

    Attributes:
        P: The cost's Hessian, upper triangle, CSC, shape (n, n).
        q: The cost's linear term, shape (n,).
        A: The constraint matrix, CSC, shape (m, n).
        lower: Lower bounds, shape (m,), ``-inf`` allowed.
        upper: Upper bounds, shape (m,), ``+inf`` allowed, ``>= lower``.
    """

    P: sparse.csc_matrix
    q: np.ndarray
    A: sparse.csc_matrix
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        n = self.q.shape[0]
        if self.q.ndim != 1:
            raise ValueError(f"q: expected a vector, got shape {self.q.shape}")
        shape = self.A.shape  # once: scipy's shape is a Python property
        if self.P.shape != (n, n) or shape[1] != n:
            raise ValueError(f"P {self.P.shape} and A {shape}: expected ({n}, {n}) and (m, {n})")
        m = shape[0]
        if self.lower.shape != (m,) or self.upper.shape != (m,):
            raise ValueError(f"bounds {self.lower.shape}, {self.upper.shape}: expected ({m},) each")

    @property
    def n(self) -> int:
        """The number of variables."""
        return int(self.q.shape[0])

    def pattern(self) -> tuple[np.ndarray, ...]:
        """The sparsity pattern (indices and pointers of ``P`` and ``A``)."""
        return (self.P.indices, self.P.indptr, self.A.indices, self.A.indptr)


@dataclass(frozen=True, eq=False)
class QpSolution:
    """The outcome of one solve.

    Attributes:
        status: OSQP's status.
        x: The primal iterate, shape (n,) (also when not solved: OSQP's last iterate), or ``None`` when
            OSQP returned none or a non-finite one.
        y: The dual iterate, shape (m,), or ``None``.
        iterations: OSQP's ADMM iterations.
        primal_residual: The iterate's primal residual (units of the constraint rows).
        dual_residual: The iterate's dual residual.
        solve_s: Wall time of OSQP's update and solve [s] (setup included when it ran).
        setup: Whether OSQP was set up for this solve (a new pattern), not only updated.
    """

    status: SolveStatus
    x: np.ndarray | None
    y: np.ndarray | None
    iterations: int
    primal_residual: float
    dual_residual: float
    solve_s: float
    setup: bool = False

    @property
    def solved(self) -> bool:
        """Whether the solution is usable: OSQP solved the QP (accurately or not) with a finite iterate."""
        return self.x is not None and self.status in (SolveStatus.SOLVED, SolveStatus.SOLVED_INACCURATE)


@dataclass
class OsqpSolver:
    """An OSQP instance for a sequence of QPs of one sparsity pattern (set up again when it changes).

    Setup goes through OSQP's Python wrapper (``osqp.OSQP``: its checks and conversions, once per pattern);
    the updates and solves of every tick call its extension object (``osqp.OSQP._solver``) directly, with the
    same arguments the wrapper would pass, but without its per-call work: the wrapper's ``update`` also keeps
    the new values for OSQP's derivatives (unused here) and its ``solve`` copies every field of OSQP's info
    into a new namespace. The bounds are clipped to ``+-OSQP_INFTY`` as the wrapper does.
    """

    settings: OsqpSettings = field(default_factory=OsqpSettings)
    name: str = "QP"
    _solver: osqp.OSQP | None = field(default=None, init=False, repr=False)
    _pattern: tuple[np.ndarray, ...] | None = field(default=None, init=False, repr=False)
    _pattern_bytes: tuple[bytes, ...] = field(default=(), init=False, repr=False)
    setups: int = field(default=0, init=False)

    def solve(self, qp: SparseQP, warm_start: np.ndarray | None = None) -> QpSolution:
        """Solves ``qp``, updating OSQP's values when its pattern is the last one's.

        Args:
            qp: The QP.
            warm_start: A primal guess (shape (n,)); ``None`` keeps OSQP's own warm start (the last solution).

        Returns:
            The solution; check :attr:`QpSolution.solved`.

        Raises:
            ControllerError: OSQP refused the data or failed.
        """
        began = time.perf_counter()
        _check_bounds(qp.lower, qp.upper, self.name)
        lower, upper = self._bounds(qp.lower, qp.upper)
        pattern = qp.pattern()
        setup = self._solver is None or not self._same_pattern(pattern)
        try:
            if setup:
                self._solver = osqp.OSQP()
                # OSQP's Python wrapper keeps the matrices given to setup and, on every update, replaces
                # their ``data`` with the new values: give it copies, never the caller's.
                self._solver.setup(qp.P.copy(), qp.q, qp.A.copy(), lower, upper, **self.settings.as_osqp())
                self._pattern = tuple(np.array(a, copy=True) for a in pattern)
                self._pattern_bytes = tuple(a.tobytes() for a in self._pattern)
                self.setups += 1
            else:
                # What osqp.OSQP.update does, in its order: the vectors, then the matrices' values.
                ext = self._solver._solver
                lower, upper = _within_infinity(lower, upper)
                ext.update_data_vec(q=qp.q, l=lower, u=upper)
                ext.update_data_mat(P_x=qp.P.data, P_i=None, A_x=qp.A.data, A_i=None)
            if warm_start is not None:
                if setup:
                    # OSQP 1.x's warm start of x alone on a fresh instance leaves the dual iterate as it
                    # finds it in memory: the first solve then differs from run to run. Start y at 0.
                    self._solver._solver.warm_start(warm_start, np.zeros(qp.A.shape[0]))
                else:
                    self._solver._solver.warm_start(warm_start, None)
            self._solver._solver.solve()
        except (ValueError, RuntimeError, TypeError, osqp.OSQPException) as error:
            self._solver = None
            raise ControllerError(f"OSQP failed on the {self.name}: {error!r}") from error
        return _passed_on(_solution(self._solver._solver, time.perf_counter() - began, setup))

    def _same_pattern(self, pattern: tuple[np.ndarray, ...]) -> bool:
        """Whether ``pattern`` (index arrays) is the one OSQP was set up with.

        Equal bytes of equal shapes and types are equal entries (the quick test, every solve); other arrays
        are compared entry by entry (e.g. the same indices in another integer type).
        """
        old = self._pattern
        if old is None:
            return False
        for a, b, data in zip(pattern, old, self._pattern_bytes, strict=True):
            if a.shape != b.shape or a.dtype != b.dtype or a.tobytes() != data:
                return _same_pattern(pattern, old)
        return True

    def _bounds(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        bound = self.settings.unbounded_as
        if bound is None:
            return lower, upper
        return np.maximum(lower, -bound), np.minimum(upper, bound)

    def resolve_with_bounds(self, lower: np.ndarray, upper: np.ndarray) -> QpSolution:
        """Solves the last QP again with other bounds (warm started from the last solve).

        Raises:
            ControllerError: No QP was solved before, or OSQP failed.
        """
        if self._solver is None:
            raise ControllerError(f"the {self.name} has no QP to solve again")
        began = time.perf_counter()
        _check_bounds(lower, upper, self.name)
        lower, upper = self._bounds(lower, upper)
        try:
            ext = self._solver._solver
            lower, upper = _within_infinity(lower, upper)
            ext.update_data_vec(q=None, l=lower, u=upper)
            ext.solve()
        except (ValueError, RuntimeError, TypeError, osqp.OSQPException) as error:
            self._solver = None
            raise ControllerError(f"OSQP failed on the {self.name}: {error!r}") from error
        return _passed_on(_solution(self._solver._solver, time.perf_counter() - began, False))


_OSQP_INFINITY = float(osqp.constant("OSQP_INFTY"))
"""OSQP's infinity: the Python wrapper clips every bound to ``+-OSQP_INFTY`` before it reaches OSQP."""


def _within_infinity(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bounds clipped to ``+-OSQP_INFTY``, as osqp.OSQP.update passes them on."""
    return np.maximum(lower, -_OSQP_INFINITY), np.minimum(upper, _OSQP_INFINITY)


def _same_pattern(new: tuple[np.ndarray, ...], old: tuple[np.ndarray, ...]) -> bool:
    # np.array_equal, without its conversions.
    return all(a.shape == b.shape and bool((a == b).all()) for a, b in zip(new, old, strict=True))


def _check_bounds(lower: np.ndarray, upper: np.ndarray, name: str) -> None:
    # OSQP's update prints an error on crossed bounds and keeps the old ones, so check here.
    if lower.shape == upper.shape and bool(np.logical_and.reduce(lower <= upper)):
        return
    crossed = np.flatnonzero(~(lower <= upper))
    if crossed.size:
        row = int(crossed[0])
        raise ControllerError(
            f"the {name}'s bounds cross at row {row} (lower {lower[row]}, upper {upper[row]}): "
            f"expected lower <= upper in every row ({crossed.size} rows cross)"
        )


def _solution(solver: object, seconds: float, setup: bool) -> QpSolution:
    """The outcome of the last solve of OSQP's extension object ``solver`` (``osqp.OSQP._solver``)."""
    info = solver.info
    result = solver.solution
    x = result.x
    if x is None or not _all_finite(x):
        x = None
    y = result.y
    if y is not None and not _all_finite(y):
        y = None
    return QpSolution(
        SolveStatus.from_osqp(info.status),
        x,
        y,
        int(info.iter),
        float(info.prim_res),
        float(info.dual_res),
        seconds,
        setup,
    )


def _passed_on(solution: QpSolution) -> QpSolution:
    """``solution``, after sending SIGINT to the main thread when OSQP took it (status ``interrupted``)."""
    if solution.status is SolveStatus.INTERRUPTED:
        signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
    return solution


def _all_finite(vector: np.ndarray) -> bool:
    """``np.isfinite(vector).all()`` without ``ndarray.all``'s Python wrapper (two C calls)."""
    return bool(np.logical_and.reduce(np.isfinite(vector)))
