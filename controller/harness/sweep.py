"""The push sweep's view of a batch: success over the moment of the gait, the direction and the strength.

A profile is a sweep point when it holds one push at a fixed ``{ step, phase }`` with a fixed force
(``scenarios/push_sweep.toml``'s profiles); its strength is the push's impulse [N s] as written (the suite's
reference robot's), its direction the force's heading in the world's horizontal plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.profiles import Profile, ProfileSuite


@dataclass(frozen=True)
class SweepPoint:
    """Where a sweep profile pushes: the step and phase, the push's heading [deg] and impulse [N s]."""

    step: int
    phase: float
    heading_deg: float
    impulse_n_s: float


def sweep_point(profile: Profile) -> SweepPoint | None:
    """The profile's sweep point, or ``None`` when it is not one push at a fixed step time and force."""
    if len(profile.disturbances) != 1:
        return None
    (push,) = profile.disturbances
    at, force = push.get("at"), push.get("force")
    if push["kind"] != "push" or not isinstance(at, dict) or sorted(at) != ["phase", "step"]:
        return None
    values = [at["step"], at["phase"], push.get("duration"), *(force or [])]
    if len(values) != 6 or not all(isinstance(v, int | float) for v in values):
        return None
    fx, fy, fz = (float(v) for v in force)
    impulse = math.sqrt(fx * fx + fy * fy + fz * fz) * float(push["duration"])
    heading = math.degrees(math.atan2(fy, fx))
    return SweepPoint(int(at["step"]), float(at["phase"]), heading, round(impulse, 1))


def sweep_points(suite: ProfileSuite | None) -> dict[str, SweepPoint]:
    """The suite's sweep points by profile name (empty without a suite or without any)."""
    if suite is None:
        return {}
    points = {p.name: sweep_point(p) for p in suite.profiles}
    return {name: point for name, point in points.items() if point is not None}


def sweep_markdown(rows: list[dict[str, Any]], points: dict[str, SweepPoint]) -> list[str]:
    """The summary's section: per controller and strength, successes overall, per direction and per phase."""
    mine = [r for r in rows if r["profile"] in points]
    if not mine:
        return []
    headings = sorted({points[r["profile"]].heading_deg for r in mine})
    phases = sorted({round(points[r["profile"]].phase, 3) for r in mine})
    lines = ["", "## Push sweep", ""]
    lines.append(
        "| controller | impulse [N s] | all | "
        + " | ".join(f"push {h:+.0f} deg" for h in headings)
        + " | "
        + " | ".join(f"phase {p:.2f}" for p in phases)
        + " |"
    )
    lines.append("|---|---|---|" + "---|" * (len(headings) + len(phases)))
    for controller in dict.fromkeys(r["controller"] for r in mine):
        for impulse in sorted({points[r["profile"]].impulse_n_s for r in mine}):
            group = _group(mine, points, controller, impulse)
            cells = [_rate(group)]
            cells += [_rate([r for r in group if points[r["profile"]].heading_deg == h]) for h in headings]
            cells += [_rate([r for r in group if round(points[r["profile"]].phase, 3) == p]) for p in phases]
            lines.append(f"| {controller} | {impulse:g} | " + " | ".join(cells) + " |")
    return lines


def _group(
    rows: list[dict[str, Any]], points: dict[str, SweepPoint], controller: str, impulse_n_s: float
) -> list[dict[str, Any]]:
    return [
        r for r in rows if r["controller"] == controller and points[r["profile"]].impulse_n_s == impulse_n_s
    ]


def _rate(rows: list[dict[str, Any]]) -> str:
    ok = sum(1 for r in rows if r["success"])
    return f"{ok}/{len(rows)} ({100 * ok / len(rows):.0f} %)" if rows else "-"


_GAP = 0.6
"""The polar plot's empty wedge after the last swept step [steps], where the ring labels go."""


def sweep_chart(rows: list[dict[str, Any]], points: dict[str, SweepPoint], path: Path) -> bool:
    """Writes the polar plot (one disc per strength and controller); ``False`` when no row is a sweep point.

    Angle: the moment over the swept steps (counter-clockwise from the first swept step's lift-off, a
    step per sector, a gap after the last); ring: the push's heading; green a run that reached the
    goal, red one that failed.
    """
    mine = [r for r in rows if r["profile"] in points]
    if not mine:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    controllers = list(dict.fromkeys(r["controller"] for r in mine))
    impulses = sorted({points[r["profile"]].impulse_n_s for r in mine})
    headings = sorted({points[r["profile"]].heading_deg for r in mine})
    steps = sorted({points[r["profile"]].step for r in mine})
    first, count = steps[0], steps[-1] - steps[0] + 1
    fig, axes = plt.subplots(
        len(impulses),
        len(controllers),
        subplot_kw={"projection": "polar"},
        figsize=(4.2 * len(controllers), 4.2 * len(impulses)),
        squeeze=False,
        constrained_layout=True,
    )
    for i, impulse in enumerate(impulses):
        for j, controller in enumerate(controllers):
            axis = axes[i][j]
            group = _group(mine, points, controller, impulse)
            for row in group:
                point = points[row["profile"]]
                angle = 2 * np.pi * (point.step - first + point.phase) / (count + _GAP)
                ring = 1 + headings.index(point.heading_deg)
                axis.scatter(angle, ring, s=60, c="tab:green" if row["success"] else "tab:red", zorder=3)
            ok = sum(1 for r in group if r["success"])
            axis.set_title(f"{controller}, {impulse:g} N s: {ok}/{len(group)}", fontsize=10)
            ticks = 2 * np.pi * np.arange(count) / (count + _GAP)
            axis.set_xticks(ticks, [f"step {first + k}" for k in range(count)])
            axis.set_yticks(range(1, len(headings) + 1), [f"{h:+.0f}°" for h in headings], fontsize=7)
            axis.set_ylim(0, len(headings) + 0.5)
            axis.set_rlabel_position(360.0 * (count + _GAP / 2) / (count + _GAP))  # in the gap
            axis.tick_params(axis="x", labelsize=7)
    fig.suptitle("push sweep: goal reached (green) or not (red); ring: push heading; angle: gait moment")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True
