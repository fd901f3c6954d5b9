"""The OSQP adapter shared by the controller QPs: setup once, value updates, statuses, errors."""

import numpy as np
import osqp
import pytest
from scipy import sparse

from controller.control.qp_solver import (
    OsqpSettings,
    OsqpSolver,
    QpSolution,
    SolveStatus,
    SparseQP,
    _all_finite,
)
from controller.errors import ControllerError, ControllerInputError

from .qp_helpers import slow_qp, unreachable_settings


def _qp(shift: float = 0.0, lower: float = -1.0, upper: float = 1.0, dense: bool = False) -> SparseQP:
    """min 1/2 |x|^2 - (2 + shift) x_0  s.t.  lower <= x_0 + x_1 <= upper, -10 <= x <= 10.

    ``dense`` stores P's upper triangle with an explicit zero: the same values in another pattern.
    """
    P = sparse.csc_matrix(np.eye(2))
    if dense:
        P = sparse.csc_matrix((np.array([1.0, 0.0, 1.0]), np.array([0, 0, 1]), np.array([0, 1, 3])), (2, 2))
    A = sparse.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]))
    return SparseQP(
        P, np.array([-(2.0 + shift), 0.0]), A, np.array([lower, -10.0, -10.0]), np.array([upper, 10.0, 10.0])
    )


def test_a_qp_is_solved_and_its_solution_is_right():
    solution = OsqpSolver(OsqpSettings(eps_abs=1e-8, eps_rel=1e-8, polishing=True)).solve(_qp())
    assert isinstance(solution, QpSolution) and solution.solved
    assert solution.status is SolveStatus.SOLVED
    # The constraint x_0 + x_1 <= 1 is active: x = (1.5, -0.5).
    np.testing.assert_allclose(solution.x, [1.5, -0.5], atol=1e-6)
    assert solution.y.shape == (3,) and solution.iterations >= 1 and solution.solve_s > 0.0
    assert solution.setup


def test_osqp_is_set_up_once_and_then_updated():
    solver = OsqpSolver(OsqpSettings(eps_abs=1e-8, eps_rel=1e-8))
    first = solver.solve(_qp())
    second = solver.solve(_qp(shift=1.0, upper=2.0))
    assert first.setup and not second.setup and solver.setups == 1
    np.testing.assert_allclose(second.x, [2.5, -0.5], atol=1e-5)  # the new values are used


def test_a_new_sparsity_pattern_sets_osqp_up_again():
    solver = OsqpSolver()
    solver.solve(_qp())
    again = solver.solve(_qp(dense=True))  # an explicit zero in P: another pattern
    assert again.setup and solver.setups == 2 and again.solved


def test_crossed_bounds_raise_controller_error_naming_the_row():
    solver = OsqpSolver(name="test QP")
    with pytest.raises(ControllerError, match=r"test QP's bounds cross at row 0 .*expected lower <= upper"):
        solver.solve(_qp(lower=1.0, upper=0.0))
    solver.solve(_qp())
    with pytest.raises(ControllerError, match="bounds cross at row 2"):
        solver.resolve_with_bounds(np.array([-1.0, -10.0, 1.0]), np.array([1.0, 10.0, 0.0]))
    with pytest.raises(ControllerError, match="bounds cross"):
        solver.solve(_qp(lower=float("nan")))  # NaN is no bound either


def test_an_infeasible_qp_is_not_solved():
    # x_0 + x_1 >= 30 with |x| <= 10 each: no x.
    solution = OsqpSolver().solve(_qp(lower=30.0, upper=40.0))
    assert not solution.solved
    assert solution.status in (SolveStatus.PRIMAL_INFEASIBLE, SolveStatus.PRIMAL_INFEASIBLE_INACCURATE)


def test_an_iteration_limit_is_not_solved():
    solution = OsqpSolver(OsqpSettings(max_iter=1, check_termination=1, eps_abs=1e-12, eps_rel=0.0)).solve(
        _qp()
    )
    assert solution.status is SolveStatus.MAX_ITER_REACHED and not solution.solved
    assert solution.x is not None  # OSQP's last iterate is still there


def test_resolve_with_bounds_solves_the_last_qp_with_other_bounds():
    solver = OsqpSolver(OsqpSettings(eps_abs=1e-8, eps_rel=1e-8))
    with pytest.raises(ControllerError, match="no QP to solve again"):
        solver.resolve_with_bounds(np.zeros(3), np.ones(3))
    solver.solve(_qp())
    relaxed = solver.resolve_with_bounds(np.array([-np.inf, -10.0, -10.0]), np.array([np.inf, 10.0, 10.0]))
    assert relaxed.solved and not relaxed.setup and solver.setups == 1
    np.testing.assert_allclose(relaxed.x, [2.0, 0.0], atol=1e-5)  # the unconstrained minimum


def test_a_warm_start_is_used():
    solver = OsqpSolver()
    cold = solver.solve(_qp())
    solver2 = OsqpSolver()
    warm = solver2.solve(_qp(), warm_start=cold.x)
    assert warm.solved and warm.iterations <= cold.iterations


def test_osqp_errors_are_controller_errors():
    qp = _qp()
    bad = SparseQP(qp.P, np.array([np.nan, 0.0]), qp.A, qp.lower, qp.upper)
    solver = OsqpSolver(name="test QP")
    try:
        solution = solver.solve(bad)
    except ControllerError as error:
        assert "test QP" in str(error)
    else:  # OSQP may also take the data and report no usable solution
        assert not solution.solved


@pytest.mark.parametrize(
    ("text", "status"),
    [
        ("solved", SolveStatus.SOLVED),
        ("solved inaccurate", SolveStatus.SOLVED_INACCURATE),
        ("Maximum iterations reached", SolveStatus.MAX_ITER_REACHED),
        (" primal infeasible ", SolveStatus.PRIMAL_INFEASIBLE),
        ("dual infeasible inaccurate", SolveStatus.DUAL_INFEASIBLE_INACCURATE),
        ("run time limit reached", SolveStatus.TIME_LIMIT_REACHED),
        ("problem non convex", SolveStatus.NON_CONVEX),
        ("something new", SolveStatus.UNSOLVED),
        (7, SolveStatus.UNSOLVED),
    ],
)
def test_osqp_status_texts_map_to_statuses(text, status):
    assert SolveStatus.from_osqp(text) is status


def test_only_solved_statuses_with_a_finite_iterate_are_usable():
    def solution(status, x):
        return QpSolution(status, x, None, 1, 0.0, 0.0, 0.0)

    assert solution(SolveStatus.SOLVED, np.zeros(2)).solved
    assert solution(SolveStatus.SOLVED_INACCURATE, np.zeros(2)).solved
    assert not solution(SolveStatus.MAX_ITER_REACHED, np.zeros(2)).solved
    assert not solution(SolveStatus.SOLVED, None).solved


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"eps_abs": 0.0}, "eps_abs"),
        ({"eps_rel": -1e-3}, "eps_rel"),
        ({"rho": float("nan")}, "rho"),
        ({"max_iter": 0}, "max_iter"),
        ({"max_iter": 10.5}, "max_iter"),
        ({"check_termination": True}, "check_termination"),
        ({"scaling": -1}, "scaling"),
    ],
)
def test_bad_settings_raise_controller_input_error(kwargs, match):
    with pytest.raises(ControllerInputError, match=match):
        OsqpSettings(**kwargs)


def test_settings_reach_osqp():
    options = OsqpSettings(polishing=True, scaling=2).as_osqp()
    assert options["polishing"] is True and options["scaling"] == 2 and options["warm_starting"] is True
    assert OsqpSettings().as_osqp()["scaling"] == 10  # OSQP's default unless asked


def test_inconsistent_qp_shapes_are_refused():
    qp = _qp()
    with pytest.raises(ValueError, match="bounds"):
        SparseQP(qp.P, qp.q, qp.A, qp.lower[:2], qp.upper)
    with pytest.raises(ValueError, match="P"):
        SparseQP(qp.P, np.zeros(3), qp.A, qp.lower, qp.upper)


def _random_sequence(count: int, n: int = 200, m: int = 400, seed: int = 4) -> list[SparseQP]:
    """QPs of one pattern whose values change, like a controller's from tick to tick."""
    rng = np.random.default_rng(seed)
    base = sparse.random(m, n, density=0.02, random_state=5, format="csc") + sparse.eye(m, n, format="csc")
    hessian = sparse.random(n, n, density=0.01, random_state=6, format="csc")
    hessian = (hessian @ hessian.T + sparse.eye(n)).tocsc()
    P = sparse.triu(hessian, format="csc")
    qps = []
    for _ in range(count):
        A = base.copy()
        A.data = A.data * (1.0 + 0.1 * rng.standard_normal(A.nnz))
        at = A @ rng.standard_normal(n)  # a feasible point's row values
        lower = np.where(rng.random(m) < 0.3, -np.inf, at - rng.random(m))
        upper = np.where(rng.random(m) < 0.3, np.inf, at + rng.random(m))
        equal = rng.random(m) < 0.1
        lower[equal] = upper[equal] = at[equal]
        qps.append(SparseQP(P, rng.standard_normal(n), A, lower, upper))
    return qps


def test_solves_are_the_same_from_run_to_run_with_a_warm_start() -> None:
    # The same QP objects solved again by a fresh solver give the same iterates: OSQP's Python wrapper
    # replaces the data of the matrices it was set up with on every update (so the adapter gives it copies),
    # and its default rho interval depends on timing (so the adapter fixes it).
    qps = _random_sequence(8)
    runs = []
    for attempt in range(3):
        solver = OsqpSolver(OsqpSettings(eps_abs=1e-3, eps_rel=1e-3, max_iter=200, check_termination=5))
        clutter = [np.full(1000 * (attempt + 1), float(attempt)) for _ in range(20)]
        runs.append([solver.solve(qp, warm_start=np.zeros(qp.n)).x.copy() for qp in qps])
        del clutter
    for other in runs[1:]:
        for a, b in zip(runs[0], other, strict=True):
            assert np.array_equal(a, b)


def test_the_rho_interval_is_fixed() -> None:
    assert OsqpSettings().as_osqp()["adaptive_rho_interval"] >= 1
    with pytest.raises(ControllerInputError, match="adaptive_rho_interval"):
        OsqpSettings(adaptive_rho_interval=0)


def test_osqp_runs_with_the_fixed_rho_interval() -> None:
    qp = _random_sequence(1)[0]
    solver = OsqpSolver(OsqpSettings(adaptive_rho_interval=35, check_termination=5))
    solver.solve(qp, warm_start=np.zeros(qp.n))
    assert solver._solver.settings.adaptive_rho_interval == 35


def test_unbounded_rows_go_to_osqp_as_a_finite_bound_with_the_same_solution() -> None:
    qps = _random_sequence(4, seed=8)
    plain = OsqpSolver(OsqpSettings(eps_abs=1e-7, eps_rel=1e-7))
    finite = OsqpSolver(OsqpSettings(eps_abs=1e-7, eps_rel=1e-7, unbounded_as=1e4))
    for qp in qps:
        a, b = plain.solve(qp), finite.solve(qp)
        assert a.solved and b.solved
        np.testing.assert_allclose(a.x, b.x, atol=1e-4)
    assert finite._solver is not None


@pytest.mark.parametrize("bound", [0.0, -1.0, float("inf"), float("nan")])
def test_a_bad_unbounded_as_is_refused(bound: float) -> None:
    with pytest.raises(ControllerInputError, match="unbounded_as"):
        OsqpSettings(unbounded_as=bound)


def test_updates_and_solves_are_those_of_osqps_own_wrapper() -> None:
    # After setup the adapter calls OSQP's extension object directly (no wrapper copies): the iterates must
    # be those of osqp.OSQP's update and solve, bit for bit, infinite bounds and a re-solve included.
    qps = _random_sequence(5, seed=11)
    settings = OsqpSettings(eps_abs=1e-4, eps_rel=1e-4, max_iter=300, check_termination=5)
    solver = OsqpSolver(settings)
    reference = osqp.OSQP()
    for i, qp in enumerate(qps):
        warm = np.zeros(qp.n) if i % 2 else None  # with and without a warm start
        ours = solver.solve(qp, warm_start=warm)
        if i == 0:
            reference.setup(qp.P.copy(), qp.q, qp.A.copy(), qp.lower, qp.upper, **settings.as_osqp())
        else:
            reference.update(Px=qp.P.data, q=qp.q, Ax=qp.A.data, l=qp.lower, u=qp.upper)
        if warm is not None:
            reference.warm_start(x=warm)
        theirs = reference.solve(raise_error=False)
        assert np.array_equal(ours.x, theirs.x) and np.array_equal(ours.y, theirs.y)
        assert ours.iterations == theirs.info.iter
        assert ours.status is SolveStatus.from_osqp(theirs.info.status)
        assert ours.primal_residual == theirs.info.prim_res and ours.dual_residual == theirs.info.dual_res
    lower, upper = qps[-1].lower.copy(), qps[-1].upper.copy()
    lower[:50], upper[:50] = -np.inf, np.inf
    ours = solver.resolve_with_bounds(lower, upper)
    reference.update(l=lower, u=upper)
    theirs = reference.solve(raise_error=False)
    assert np.array_equal(ours.x, theirs.x) and ours.iterations == theirs.info.iter
    assert solver.setups == 1


def test_the_same_pattern_in_another_integer_type_is_only_updated() -> None:
    qp = _random_sequence(1)[0]
    solver = OsqpSolver()
    solver.solve(qp)
    P, A = qp.P.copy(), qp.A.copy()
    P.indices, A.indices = P.indices.astype(np.int64), A.indices.astype(np.int64)
    again = solver.solve(SparseQP(P, qp.q, A, qp.lower, qp.upper))
    assert not again.setup and solver.setups == 1


@pytest.mark.parametrize(
    "vector", [[1.0, -2.0, 3.0], [1e308, -1e308, 0.0], [1.0, np.inf], [-np.inf, 0.0], [np.nan, 1.0], []]
)
def test_the_finiteness_check_is_numpys(vector) -> None:
    array = np.array(vector, dtype=float)
    assert _all_finite(array) == bool(np.isfinite(array).all())


@pytest.mark.timeout(120)
def test_a_sigint_that_osqp_takes_during_a_solve_is_raised_again() -> None:
    import os
    import signal
    import threading

    qp = slow_qp(400, 1)
    solver = OsqpSolver(unreachable_settings(10**7))
    taken: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _frame: taken.append(signum))
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    try:
        timer.start()
        solution = solver.solve(qp)  # runs until OSQP's handler ends it
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert solution.status is SolveStatus.INTERRUPTED and not solution.solved
    assert taken == [signal.SIGINT]
