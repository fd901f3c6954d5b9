"""Pictures of a run: the motion's torso and foot trajectories against the executed ones."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon

from controller.control.mpc import MpcController, MpcSolution
from controller.harness.run import RunRecord
from library.motion import Motion
from scenarios.disturbances import Push
from scenarios.model import Scenario

FOOT_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def plot_run(
    motion: Motion,
    record: RunRecord,
    scenario: Scenario,
    path: str | Path,
    mpc: MpcController | None = None,
) -> Path:
    """Draws the planned (dotted) against the executed (solid) torso and foot trajectories.

    Panels: a top view over the terrain, torso and foot heights over time, and the torso's tracking
    error over time. With an MPC run, a last row shows at four moments (one just after each of the first
    pushes, if any) the offline torso and foot trajectories over the horizon dotted and the MPC's solution
    solid, as in the paper's figures.

    Args:
        motion: The motion.
        record: What the run recorded.
        scenario: The scenario.
        path: Where to write the PNG.
        mpc: The run's MPC (with its kept solutions), or ``None``.

    Returns:
        The written path.
    """
    path = Path(path)
    t, base, ref_base = record.t, record.base_position, record.reference_base_position
    feet, ref_feet = record.foot_positions, record.reference_foot_positions
    moments = _moments(mpc, scenario) if mpc is not None else []
    rows = 5 if moments else 3
    fig = plt.figure(figsize=(14, 10 + 2.6 * (rows - 3)), constrained_layout=True)
    grid = fig.add_gridspec(rows, 4, height_ratios=[2.0, 1.4, 0.9, 1.2, 1.2][:rows])
    top, side, error = (fig.add_subplot(grid[i, :]) for i in range(3))
    for box in scenario.terrain.boxes:
        style = (
            {"facecolor": "0.85", "edgecolor": "k"}
            if box.steppable
            else {"facecolor": "none", "edgecolor": "tab:red", "hatch": "//"}
        )
        top.add_patch(Polygon(box.corners_xy(), closed=True, lw=0.6, **style))
    top.plot(ref_base[:, 0], ref_base[:, 1], ":", color="purple", lw=1.5, label="torso, planned")
    top.plot(base[:, 0], base[:, 1], "-", color="purple", lw=1.0, label="torso, executed")
    names = [name.removesuffix("_sole").removesuffix("_FOOT").removesuffix("_foot") for name in motion.feet]
    for leg in range(4):
        top.plot(ref_feet[:, leg, 0], ref_feet[:, leg, 1], ":", color=FOOT_COLORS[leg], lw=1.2)
        top.plot(feet[:, leg, 0], feet[:, leg, 1], "-", color=FOOT_COLORS[leg], lw=0.8, label=names[leg])
    top.set_aspect("equal")
    top.autoscale_view()
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title(f"{motion.name} on {scenario.name}: planned (dotted) and executed (solid)")
    top.legend(loc="upper left", fontsize=7, ncol=3)
    side.plot(t, ref_base[:, 2], ":", color="purple", lw=1.5)
    side.plot(t, base[:, 2], "-", color="purple", lw=1.0, label="torso height")
    for leg in range(4):
        side.plot(t, ref_feet[:, leg, 2], ":", color=FOOT_COLORS[leg], lw=1.2)
        side.plot(t, feet[:, leg, 2], "-", color=FOOT_COLORS[leg], lw=0.8, label=f"{names[leg]} height")
    side.set_xlabel("t [s]")
    side.set_ylabel("z [m]")
    side.legend(loc="upper right", fontsize=7, ncol=5)
    side.set_title("heights over time")
    error.plot(t, np.linalg.norm(base - ref_base, axis=1) * 100, color="purple", label="torso")
    error.plot(
        t, np.linalg.norm(feet - ref_feet, axis=2).max(axis=1) * 100, color="0.4", lw=0.8, label="worst foot"
    )
    error.set_xlabel("t [s]")
    error.set_ylabel("error [cm]")
    error.set_title("tracking error")
    error.legend(loc="upper right", fontsize=7)
    for column, solution in enumerate(moments):
        _plot_horizon(fig.add_subplot(grid[3, column]), mpc, solution, vertical=2)
        _plot_horizon(fig.add_subplot(grid[4, column]), mpc, solution, vertical=1)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _moments(mpc: MpcController, scenario: Scenario) -> list[MpcSolution]:
    """Four kept solutions: evenly spread, the first ones replaced by those just after pushes."""
    kept = mpc.kept
    if not kept:
        return []
    starts = np.array([s.t0 for s in kept])
    chosen = [int(i) for i in np.linspace(0, len(kept) - 1, 6)[1:5].round()]
    pushes = [d for d in scenario.disturbances if isinstance(d, Push)]
    for slot, push in enumerate(pushes[:2]):
        after = np.flatnonzero(starts >= push.at)
        if len(after):
            chosen[slot] = int(after[0])
    return [kept[i] for i in sorted(set(chosen))]


def _plot_horizon(axis, mpc: MpcController, solution: MpcSolution, vertical: int) -> None:
    """One horizon, side view (``vertical=2``: x, z) or top view (``1``: x, y): offline dotted, MPC solid."""
    times = solution.t0 + solution.dt * np.arange(solution.intervals + 1)
    grid = mpc.reference.indices(times)
    reference = mpc.reference
    offset = np.einsum("kab,b->ka", reference.states.rotation[grid], mpc.body.com_base)
    ref_torso = reference.states.com[grid] - offset
    v = vertical
    axis.plot(ref_torso[:, 0], ref_torso[:, v], ":", color="purple", lw=1.5)
    axis.plot(solution.torso_position[:, 0], solution.torso_position[:, v], "-", color="purple", lw=1.2)
    axis.plot(solution.torso_position[0, 0], solution.torso_position[0, v], "o", color="purple", ms=3)
    for leg in range(4):
        feet = reference.feet_world[grid, leg]
        axis.plot(feet[:, 0], feet[:, v], ":", color=FOOT_COLORS[leg], lw=1.2)
        axis.plot(solution.feet_world[:, leg, 0], solution.feet_world[:, leg, v], "-", color=FOOT_COLORS[leg])
    view = "side" if v == 2 else "top"
    axis.set_title(f"MPC horizon at t = {solution.t0:.2f} s ({view})", fontsize=9)
    axis.set_xlabel("x [m]", fontsize=8)
    axis.set_ylabel("z [m]" if v == 2 else "y [m]", fontsize=8)
    axis.tick_params(labelsize=7)
