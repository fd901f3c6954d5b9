"""MPC accuracy benchmark: OSQP at the MPC's settings (and variants) against a tight reference solver.

Usage: python benchmarks/mpc_accuracy.py [--noisy 300] [--seed 0] [--settings 1e-3/1e-3/200,3e-4/0/400]
(needs Clarabel, the reference solver: ``pip install -e ".[dev]"``).

Two sets of the MPC's QPs on ANYmal C, both built by the real MPC (``MpcController.build``):

* ``noisy``: a planned flat crawl's states with seeded noise as the measured state (torso position 1, 10
  and 50 mm, velocities 0.01, 0.1 and 0.5 m/s or rad/s, in turn), the nominal the reference: the QPs a
  shove or a bad estimate gives;
* ``loop``: every QP of the closed loop on the same crawl with a 0.5 m/s sideways shove (lockstep), the
  nominal the shifted previous solution, as the MPC meets them.

Each QP is solved by Clarabel to 1e-9 (the reference) and by OSQP with each ``eps_abs/eps_rel/max_iter``
variant (the first is the MPC's own). A solution counts as accepted by a rule: ``usable`` (the MPC's
rule today: OSQP solved it, accurately or not, or ran out of iterations on an iterate with primal residual
<= 1e-2) or ``solved`` (OSQP's status is "solved"). The table gives, per set, variant and rule, the share
accepted and the largest and 99th-percentile error of the accepted ones against the reference: states (m,
rad, m/s, rad/s) and forces [N] over the horizon, and OSQP's iterations. QPs Clarabel finds infeasible are
counted apart (an accepted one is an error of the rule).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

# This file's folder holds controller.py: keep it off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.progress import track  # noqa: E402
from rich.table import Table  # noqa: E402
from scipy import sparse  # noqa: E402

from controller.control.kinodynamics import NU, NX  # noqa: E402
from controller.control.mpc import MpcController, osqp_settings, usable  # noqa: E402
from controller.control.mpc_problem import MpcQP  # noqa: E402
from controller.control.qp_solver import OsqpSolver, SolveStatus  # noqa: E402
from controller.control.reference import MotionReference  # noqa: E402
from controller.harness.run import run_motion  # noqa: E402
from controller.state import RobotState  # noqa: E402
from planner.pipeline import effective_settings, plan  # noqa: E402
from robots.model import load_robot  # noqa: E402
from scenarios.disturbances import Push  # noqa: E402
from scenarios.reader import resolve_scenario  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Reference:
    """Clarabel's answer to one QP: whether it is feasible, and its solution (the QP's variables)."""

    feasible: bool
    x: np.ndarray | None


def reference_solve(qp: MpcQP) -> Reference:
    """Clarabel at 1e-9 on ``lower <= A x <= upper`` (equal bounds as a zero cone, the rest one-sided)."""
    import clarabel

    a = sparse.csc_matrix(qp.A)
    lower, upper = qp.lower, qp.upper
    equal = np.isfinite(lower) & np.isfinite(upper) & (upper - lower <= 1e-12)
    above, below = np.isfinite(upper) & ~equal, np.isfinite(lower) & ~equal
    rows = sparse.vstack([a[equal], a[above], -a[below]]).tocsc()
    bounds = np.concatenate([upper[equal], upper[above], -lower[below]])
    cones = [clarabel.ZeroConeT(int(equal.sum())), clarabel.NonnegativeConeT(int(above.sum() + below.sum()))]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-9
    solution = clarabel.DefaultSolver(sparse.triu(qp.P).tocsc(), qp.q, rows, bounds, cones, settings).solve()
    feasible = str(solution.status) in ("Solved", "AlmostSolved")
    return Reference(feasible, np.array(solution.x) if feasible else None)


def errors(qp: MpcQP, x: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """The largest state and force error [N] of ``x`` against ``reference`` over the horizon."""
    n = len(qp.horizon.nominal) - 1
    dz = qp.scale * (x - reference)
    return float(np.abs(dz[: n * NX]).max()), float(np.abs(dz[n * NX :].reshape(n, NU)[:, :12]).max())


def noisy_qps(mpc: MpcController, robot, count: int, seed: int) -> list[MpcQP]:
    """QPs at random moments of the motion with noisy measured states (three strengths in turn)."""
    rng = np.random.default_rng(seed)
    qps = []
    for k in range(count):
        time_s = float(rng.uniform(0.1, mpc.motion_reference.duration - 0.1))
        sample = mpc.motion_reference.at(time_s)
        q = robot.configuration(sample.base_position, sample.base_quaternion_xyzw, sample.joint_positions)
        strength = (0.01, 0.1, 0.5)[k % 3]
        q[:3] += rng.normal(0.0, 0.1 * strength, 3)
        v = rng.normal(0.0, strength, robot.model.nv)
        qps.append(mpc.build(RobotState(time=time_s, q=q, v=v)))
    return qps


def loop_qps(scenario, motion) -> list[MpcQP]:
    """Every QP of a lockstep closed-loop run with a 0.5 m/s sideways shove at a third of the motion."""
    recorded: list[MpcQP] = []
    solve = MpcController._solve

    def recording(self, qp):  # a benchmark's tap on the real MPC, nothing else changed
        recorded.append(qp)
        return solve(self, qp)

    mass = load_robot(scenario.robot).mass
    push = Push(motion.duration / 3, 0.25, (0.0, 0.5 * mass / 0.25, 0.0))
    MpcController._solve = recording
    try:
        run_motion(dataclasses.replace(scenario, disturbances=(push,)), motion, "mpc")
    finally:
        MpcController._solve = solve
    return recorded


def _spread(values: np.ndarray) -> str:
    return f"{values.max():.3g} / {np.percentile(values, 99):.3g}" if len(values) else "-"


def main() -> None:
    """Runs the benchmark and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noisy", type=int, default=300, help="noisy QPs (default 300)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--loop-every", type=int, default=2, help="keep every n-th loop QP (default 2)")
    parser.add_argument("--settings", default="1e-3/1e-3/200,1e-3/0/200,3e-4/0/400")
    args = parser.parse_args()
    console = Console(width=170)
    scenario = resolve_scenario("flat")
    motion = plan(scenario, effective_settings(scenario)).motion
    robot = load_robot(scenario.robot)
    mpc = MpcController(MotionReference(motion, robot), robot, scenario.terrain)
    base = osqp_settings(mpc.settings)
    variants = []
    for text in args.settings.split(","):
        eps_abs, eps_rel, max_iter = text.split("/")
        variants.append(
            (
                text,
                dataclasses.replace(
                    base, eps_abs=float(eps_abs), eps_rel=float(eps_rel), max_iter=int(max_iter)
                ),
            )
        )
    sets = {
        "noisy": noisy_qps(mpc, robot, args.noisy, args.seed),
        "loop": loop_qps(scenario, motion)[:: args.loop_every],
    }
    table = Table(title="MPC QPs: OSQP against Clarabel at 1e-9 (errors of the accepted solutions)")
    columns = ("set", "eps_abs/eps_rel/max_iter", "rule", "accepted", "infeasible accepted")
    columns += ("OSQP iterations p50 / p95", "state error max / p99", "force error max / p99 [N]")
    for column in columns:
        table.add_column(column, justify="right")
    for name, qps in sets.items():
        references = [reference_solve(qp) for qp in track(qps, description=f"reference solves ({name})")]
        for label, settings in variants:
            results = [OsqpSolver(settings).solve(qp, warm_start=np.zeros(qp.n)) for qp in qps]
            iterations = [r.iterations for r in results]
            for rule, accept in (("usable", usable), ("solved", lambda r: r.status is SolveStatus.SOLVED)):
                accepted = [
                    (qp, r, ref) for qp, r, ref in zip(qps, results, references, strict=True) if accept(r)
                ]
                bad = sum(1 for _, _, ref in accepted if not ref.feasible)
                errs = np.array([errors(qp, r.x, ref.x) for qp, r, ref in accepted if ref.feasible]).reshape(
                    -1, 2
                )
                infeasible = sum(not r.feasible for r in references)
                table.add_row(
                    name, label, rule, f"{len(accepted)}/{len(qps)}", f"{bad}/{infeasible}",
                    f"{np.median(iterations):.0f} / {np.percentile(iterations, 95):.0f}",
                    _spread(errs[:, 0]), _spread(errs[:, 1]),
                )  # fmt: skip
    console.print(table)


if __name__ == "__main__":
    main()
