"""The composition's picture (the paper's Fig. 9).

The composed offline trajectory dotted, its junctions marked, against the executed one, and the MPC's
horizon across one junction.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon

from controller.compose.composer import ComposedMotion, Junction
from controller.control.mpc import MpcController, MpcSolution
from controller.harness.run import RunRecord
from robots.rotations import yaws_of
from scenarios.model import Scenario

__all__ = ["plot_composition"]

_STRATEGY_COLORS = {"none": "tab:green", "hold": "tab:orange", "time": "tab:orange", "reposition": "tab:red"}


def plot_composition(
    composed: ComposedMotion,
    scenario: Scenario,
    path: str | Path,
    record: RunRecord | None = None,
    mpc: MpcController | None = None,
) -> Path:
    """Draws a composition, and its execution when given.

    Args:
        composed: The composed motion.
        scenario: The run's scenario (its terrain is drawn).
        path: Where to write the PNG.
        record: What a run of it recorded, or ``None`` (the composition alone).
        mpc: The run's MPC (its kept solutions), or ``None``: the horizon panel then shows the junction
            evaluation's own MPC iteration.

    Returns:
        The written path.
    """
    path = Path(path)
    motion = composed.motion
    fig = plt.figure(figsize=(14, 11), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, height_ratios=[1.6, 1.2, 1.2])
    top = fig.add_subplot(grid[0, :])
    for box in scenario.terrain.boxes:
        style = (
            {"facecolor": "0.85", "edgecolor": "k"}
            if box.steppable
            else {"facecolor": "none", "edgecolor": "r"}
        )
        top.add_patch(Polygon(box.corners_xy(), closed=True, lw=0.6, **style))
    top.plot(
        motion.base_position[:, 0], motion.base_position[:, 1], ":", color="purple", lw=1.6, label="composed"
    )
    if record is not None:
        top.plot(
            record.base_position[:, 0],
            record.base_position[:, 1],
            "-",
            color="purple",
            lw=1.0,
            label="executed",
        )
    places: dict[tuple[float, float], list[Junction]] = {}
    for junction in composed.junctions:  # junctions at one place share a label
        at = min(int(np.searchsorted(motion.t, junction.motion_start_s)), motion.n_samples - 1)
        key = tuple(np.round(motion.base_position[at, :2], 2))
        places.setdefault(key, []).append(junction)
    for (x, y), here in places.items():
        for junction in here:
            top.plot(x, y, "o", ms=7, mfc="none", color=_STRATEGY_COLORS.get(junction.strategy, "k"))
        label = ", ".join(str(j.index) for j in here)
        top.annotate(label, (x, y), fontsize=7, xytext=(4, 4), textcoords="offset points")
    top.set_aspect("equal")
    top.autoscale_view()
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title(
        f"{composed.name}: composed (dotted) and executed (solid); circles: junctions by index "
        "(green none, orange time, red reposition)"
    )
    top.legend(loc="upper left", fontsize=8)
    series = (
        ("torso x [m]", motion.base_position[:, 0], None if record is None else record.base_position[:, 0]),
        ("torso y [m]", motion.base_position[:, 1], None if record is None else record.base_position[:, 1]),
        ("torso z [m]", motion.base_position[:, 2], None if record is None else record.base_position[:, 2]),
    )
    axes = [fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])]
    for label, planned, executed in series[:2]:
        line = axes[0].plot(motion.t, planned, ":", lw=1.6, label=f"{label}, composed")[0]
        if executed is not None:
            axes[0].plot(record.t, executed, "-", lw=1.0, color=line.get_color(), label=f"{label}, executed")
    axes[1].plot(motion.t, series[2][1], ":", lw=1.6, color="purple", label="torso z, composed")
    if record is not None:
        axes[1].plot(
            record.t, record.base_position[:, 2], "-", lw=1.0, color="purple", label="torso z, executed"
        )
    yaw = axes[1].twinx()
    yaw.plot(motion.t, np.unwrap(yaws_of(motion.base_orientation)), ":", color="tab:gray", lw=1.4)
    yaw.set_ylabel("yaw [rad] (gray)")
    for axis in axes:
        for junction in composed.junctions:
            color = _STRATEGY_COLORS.get(junction.strategy, "k")
            axis.axvline(junction.motion_start_s, color=color, lw=0.8, ls="--")
            if junction.time_s < junction.motion_start_s - 1e-9:
                axis.axvspan(junction.time_s, junction.motion_start_s, color=color, alpha=0.12)
        axis.set_xlabel("t [s]")
        axis.legend(loc="upper left", fontsize=7)
    axes[0].set_title("torso position over time; dashed: junctions, shaded: transitions")
    axes[1].set_title("torso height and heading over time")
    junction = _widest(composed.junctions)
    if junction is not None:
        solution, t_shift = _horizon(junction, mpc)
        if solution is not None:
            for column, vertical in enumerate((1, 2)):
                _plot_horizon(
                    fig.add_subplot(grid[2, column]), composed, junction, solution, t_shift, vertical
                )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _widest(junctions: tuple[Junction, ...]) -> Junction | None:
    """The junction most worth a look: a bridged one, then the widest gap, then the costliest; or ``None``."""
    if not junctions:
        return None
    return max(
        junctions,
        key=lambda j: (j.strategy != "none", j.torso_gap_m + abs(j.height_gap_m) + j.foot_gap_m, j.cost.cost),
    )


def _horizon(junction: Junction, mpc: MpcController | None) -> tuple[MpcSolution | None, float]:
    """The run's kept MPC solution nearest before the junction, else the evaluation's (time shifted)."""
    if mpc is not None and mpc.kept:
        starts = np.array([s.t0 for s in mpc.kept])
        before = np.flatnonzero(starts <= junction.motion_start_s)
        if len(before):
            return mpc.kept[int(before[-1])], 0.0
    return junction.solution, junction.time_s


def _plot_horizon(axis, composed, junction, solution, t_shift: float, vertical: int) -> None:
    """One horizon over time: the composed torso (dotted) and the MPC's (solid); x and y, or z."""
    motion = composed.motion
    times = t_shift + solution.t0 + solution.dt * np.arange(solution.intervals + 1)
    reference = np.array([motion.sample(t).base_position for t in times])
    axes = (0, 1) if vertical == 1 else (2,)
    for k in axes:
        color = ("tab:blue", "tab:orange", "purple")[k]
        name = "xyz"[k]
        axis.plot(times, reference[:, k], ":", color=color, lw=1.6, label=f"torso {name}, composed")
        axis.plot(times, solution.torso_position[:, k], "-", color=color, lw=1.2, label=f"torso {name}, MPC")
    color = _STRATEGY_COLORS.get(junction.strategy, "k")
    for at, style in ((junction.time_s, ":"), (junction.motion_start_s, "--")):
        if times[0] <= at <= times[-1]:
            axis.axvline(at, color=color, lw=0.8, ls=style)
    axis.set_xlim(times[0], times[-1])
    axis.set_xlabel("t [s]")
    axis.set_ylabel("[m]")
    axis.set_title(
        f"one MPC horizon from t = {times[0]:.2f} s across junction {junction.index} into {junction.into} "
        f"({junction.strategy}; dotted: the transition's start, dashed: the motion's)",
        fontsize=9,
    )
    axis.legend(loc="best", fontsize=7)
