"""Cutting and joining motions: a held pose, a motion's first seconds, motions one after another.

Joined motions keep the format's rules: the time axis starts at 0 and strictly increases, no gap between
samples is over 0.05 s. A junction between two motions whose samples do not meet stays a jump between two
samples one sample interval apart: the composed trajectory is the MPC's cost, not a constraint, and the MPC
blends across it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controller.errors import ControllerInputError
from library.motion import Motion

__all__ = ["HOLD_SAMPLE_DT_S", "concatenate", "hold", "window"]

HOLD_SAMPLE_DT_S = 0.05
"""The sample interval of a held pose [s] (the format's largest gap)."""

_ARRAYS = ("base_position", "base_orientation", "joint_positions", "contact", "foot_positions")
_OPTIONAL = ("base_linear_velocity", "base_angular_velocity", "joint_velocities", "contact_forces")
_ZERO_WHEN_HELD = ("base_linear_velocity", "base_angular_velocity", "joint_velocities")


def hold(motion: Motion, index: int, duration_s: float, name: str) -> Motion:
    """A motion that holds one sample of ``motion`` for ``duration_s`` [s] (velocities zero).

    Raises:
        ControllerInputError: For a duration that is not positive.
    """
    if not duration_s > 0.0:
        raise ControllerInputError(f"a held pose needs a positive duration, got {duration_s!r} s")
    count = max(2, int(np.ceil(duration_s / HOLD_SAMPLE_DT_S - 1e-9)) + 1)
    t = np.linspace(0.0, duration_s, count)
    values = {key: np.repeat(getattr(motion, key)[index][None], count, axis=0) for key in _ARRAYS}
    for key in _OPTIONAL:
        value = getattr(motion, key)
        if value is None:
            values[key] = None
        elif key in _ZERO_WHEN_HELD:
            values[key] = np.zeros((count, *value.shape[1:]))
        else:
            values[key] = np.repeat(value[index][None], count, axis=0)
    return dataclasses.replace(motion, name=name, t=t, provenance={}, extra={}, **values)


def window(motion: Motion, until_s: float) -> Motion:
    """The motion's samples up to ``until_s`` [s] (and the first one after it, so that it covers it)."""
    last = int(np.searchsorted(motion.t, until_s, side="left"))
    stop = min(motion.n_samples, max(last + 1, 2))
    values = {key: getattr(motion, key)[:stop] for key in ("t", *_ARRAYS)}
    for key in _OPTIONAL:
        value = getattr(motion, key)
        values[key] = None if value is None else value[:stop]
    return dataclasses.replace(motion, **values)


def concatenate(motions: list[Motion], name: str, frame: str = "world") -> tuple[Motion, tuple[float, ...]]:
    """Motions one after another, each starting one of its own sample intervals after the previous ends.

    Optional arrays are kept only when every motion has them.

    Args:
        motions: At least one motion, all of the same robot, joints and feet.
        name: The joined motion's name.
        frame: Its frame.

    Returns:
        The joined motion and each part's start time in it [s].

    Raises:
        ControllerInputError: For no motions, or motions of different robots, joints or feet.
    """
    if not motions:
        raise ControllerInputError("nothing to join: no motions")
    first = motions[0]
    for motion in motions[1:]:
        if (motion.robot, motion.joint_names, motion.feet) != (first.robot, first.joint_names, first.feet):
            raise ControllerInputError(
                f"motion {motion.name!r} is for robot {motion.robot!r} with joints "
                f"{list(motion.joint_names)} and feet {list(motion.feet)}; motion {first.name!r} for "
                f"{first.robot!r} with "
                f"{list(first.joint_names)} and {list(first.feet)}: motions of one composition must match"
            )
    starts, times, end = [], [], None
    for motion in motions:
        offset = 0.0 if end is None else end + float(motion.t[1] - motion.t[0])
        starts.append(offset)
        times.append(motion.t + offset)
        end = float(times[-1][-1])
    values = {key: np.concatenate([getattr(m, key) for m in motions]) for key in _ARRAYS}
    for key in _OPTIONAL:
        parts = [getattr(m, key) for m in motions]
        values[key] = None if any(part is None for part in parts) else np.concatenate(parts)
    joined = Motion(
        name=name,
        robot=first.robot,
        scenario=first.scenario,
        joint_names=first.joint_names,
        feet=first.feet,
        t=np.concatenate(times),
        frame=frame,
        **values,
    )
    return joined, tuple(starts)
