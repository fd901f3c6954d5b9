"""Pictures of a plan: a top view, a side view and the gait diagram, as one PNG (matplotlib)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon, Rectangle

from library.motion import Motion
from scenarios.model import Scenario

FOOT_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def contact_intervals(contact: np.ndarray, t: np.ndarray) -> list[list[tuple[float, float]]]:
    """Per foot, the ``(start, end)`` times [s] of its contact intervals."""
    out = []
    for leg in range(contact.shape[1]):
        intervals, begin = [], None
        for i, down in enumerate(contact[:, leg]):
            if down and begin is None:
                begin = t[i]
            if not down and begin is not None:
                intervals.append((begin, t[i - 1]))
                begin = None
        if begin is not None:
            intervals.append((begin, t[-1]))
        out.append(intervals)
    return out


def footholds_in_order(motion: Motion) -> list[tuple[int, np.ndarray]]:
    """The footholds of every contact interval, ``(foot index, position)``, in order of touchdown."""
    found = []
    for leg, intervals in enumerate(contact_intervals(motion.contact, motion.t)):
        for begin, _ in intervals:
            i = int(np.searchsorted(motion.t, begin))
            found.append((float(begin), leg, motion.foot_positions[i, leg]))
    found.sort(key=lambda item: (item[0], item[1]))
    return [(leg, position) for _, leg, position in found]


def plot_plan(
    motion: Motion, scenario: Scenario, path: str | Path, pose_path: np.ndarray | None = None
) -> Path:
    """Draws a motion on its scenario and writes a PNG.

    Top view: boxes (steppable grey, obstacles hatched red), the sampled torso path, the torso's
    trajectory and the footholds numbered in order. Side view: torso and foot heights along x, the
    footholds marked. Gait diagram: each foot's contact phases over time.

    Args:
        motion: The motion.
        scenario: Its scenario.
        path: Where to write the PNG.
        pose_path: The sampled torso-pose path ``(x, y, z, yaw)``, shape (M, 4), if known.

    Returns:
        The written path.
    """
    path = Path(path)
    fig = plt.figure(figsize=(14, 10), constrained_layout=True)
    grid = fig.add_gridspec(3, 1, height_ratios=[2.2, 1.3, 0.8])
    top, side, gait = fig.add_subplot(grid[0]), fig.add_subplot(grid[1]), fig.add_subplot(grid[2])
    for box in scenario.terrain.boxes:
        corners = box.corners_xy()
        if box.steppable:
            shade = 0.55 + 0.4 * np.clip((box.top_z + 0.1) / 0.4, 0, 1)
            top.add_patch(
                Polygon(corners, closed=True, facecolor=str(1 - shade + 0.35), edgecolor="k", lw=0.6)
            )
        else:
            top.add_patch(
                Polygon(corners, closed=True, facecolor="none", edgecolor="tab:red", hatch="//", lw=1.0)
            )
    if pose_path is not None:
        top.plot(pose_path[:, 0], pose_path[:, 1], ":", color="k", lw=1, label="sampled torso path")
    top.plot(
        motion.base_position[:, 0], motion.base_position[:, 1], "-", color="purple", lw=1.5, label="torso"
    )
    for number, (leg, position) in enumerate(footholds_in_order(motion), start=1):
        top.plot(position[0], position[1], "o", color=FOOT_COLORS[leg], ms=4)
        top.annotate(str(number), position[:2], fontsize=6, xytext=(2, 2), textcoords="offset points")
    for leg, name in enumerate(motion.feet):
        top.plot([], [], "o", color=FOOT_COLORS[leg], label=name)
    start, goal = scenario.start, scenario.goal
    top.plot(start.x, start.y, "k^", ms=8, label="start")
    top.add_patch(
        plt.Circle((goal.base.x, goal.base.y), goal.position_tolerance, color="g", fill=False, lw=1.5)
    )
    top.plot(goal.base.x, goal.base.y, "g*", ms=10, label="goal")
    top.set_aspect("equal")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title(f"{motion.name}: top view, footholds numbered in order of touchdown")
    top.legend(loc="upper left", fontsize=7, ncol=4)
    top.autoscale_view()

    for box in scenario.terrain.boxes:
        low = min(box.corners_xy()[:, 0])
        high = max(box.corners_xy()[:, 0])
        style = (
            {"facecolor": "0.8", "edgecolor": "k"}
            if box.steppable
            else {"facecolor": "none", "edgecolor": "tab:red", "hatch": "//"}
        )
        side.add_patch(Rectangle((low, box.bottom_z), high - low, box.top_z - box.bottom_z, lw=0.5, **style))
    side.plot(motion.base_position[:, 0], motion.base_position[:, 2], color="purple", label="torso height")
    for leg, name in enumerate(motion.feet):
        side.plot(
            motion.foot_positions[:, leg, 0],
            motion.foot_positions[:, leg, 2],
            color=FOOT_COLORS[leg],
            lw=0.8,
            label=f"{name} height",
        )
        down = motion.contact[:, leg]
        side.plot(
            motion.foot_positions[down, leg, 0],
            motion.foot_positions[down, leg, 2],
            "o",
            color=FOOT_COLORS[leg],
            ms=2,
        )
    z_low = min(box.top_z for box in scenario.terrain.boxes) - 0.15 if scenario.terrain.boxes else -0.2
    side.set_ylim(z_low, float(motion.base_position[:, 2].max()) + 0.35)
    side.set_xlabel("x [m]")
    side.set_ylabel("z [m]")
    side.set_title("side view: torso and foot heights along x (dots: feet in stance)")
    side.legend(loc="upper right", fontsize=7, ncol=5)

    for leg, intervals in enumerate(contact_intervals(motion.contact, motion.t)):
        gait.broken_barh([(a, b - a) for a, b in intervals], (leg - 0.4, 0.8), color=FOOT_COLORS[leg])
    gait.set_yticks(range(len(motion.feet)), motion.feet)
    gait.set_xlabel("t [s]")
    gait.set_title("gait: stance phases (bars), swings (gaps)")
    gait.set_xlim(0, motion.duration)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
