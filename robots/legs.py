"""The legs of a quadruped, identified in its kinematic tree from the feet its description names.

A leg is the chain of joints from the floating base to a foot frame. For a robot with point feet, each leg
has three revolute joints (hip abduction, hip flexion, knee: ``HAA``, ``HFE``, ``KFE`` on ANYmal,
``hip``, ``thigh``, ``calf`` on Go2), in that order from the base; which canonical leg it is (left front,
...) the description says, and the hip's side in the standing posture must agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.description import LEG_NAMES
from robots.errors import RobotModelError

JOINTS_PER_LEG = 3
"""The revolute joints of a leg with a point foot: hip abduction, hip flexion, knee."""
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


@dataclass(frozen=True)
class Leg:
    """One leg in the model.

    Attributes:
        name: The canonical leg (one of :data:`robots.description.LEG_NAMES`).
        foot_frame: The foot frame's name.
        foot_frame_id: Its Pinocchio frame id.
        joint_ids: The Pinocchio joint ids from the base outwards (hip abduction first).
        joint_names: Their names.
    """

    name: str
    foot_frame: str
    foot_frame_id: int
    joint_ids: tuple[int, ...]
    joint_names: tuple[str, ...]


def find_legs(robot_id: str, model: pin.Model, feet: tuple[str, ...]) -> tuple[Leg, ...]:
    """The legs ending in the given foot frames, in canonical order.

    Args:
        robot_id: The robot, for errors.
        model: The Pinocchio model (free-flyer base: joint 1).
        feet: The foot frame of each canonical leg.

    Returns:
        The four legs.

    Raises:
        RobotModelError: A foot frame is missing, its chain is not three revolute joints on the base, a joint
            belongs to two legs, or the model has joints in no leg; the message names the frame or joint.
    """
    legs = []
    for name, frame in zip(LEG_NAMES, feet, strict=True):
        if not model.existFrame(frame):
            raise RobotModelError(f"{robot_id}: the {name} foot frame {frame!r} is not in the URDF")
        frame_id = model.getFrameId(frame)
        chain = []
        joint = int(model.frames[frame_id].parentJoint)
        while joint > 1:
            chain.append(joint)
            joint = int(model.parents[joint])
        chain.reverse()
        if joint != 1 or len(chain) != JOINTS_PER_LEG:
            raise RobotModelError(
                f"{robot_id}: the {name} foot frame {frame!r} hangs from {len(chain)} joints "
                f"({', '.join(model.names[j] for j in chain) or 'none'}) on the base: expected "
                f"{JOINTS_PER_LEG} revolute joints (hip abduction, hip flexion, knee)"
            )
        for j in chain:
            if model.joints[j].shortname() not in _REVOLUTE or model.nqs[j] != 1:
                raise RobotModelError(
                    f"{robot_id}: joint {model.names[j]!r} of the {name} leg is "
                    f"{model.joints[j].shortname()}: expected a revolute joint with one position (a URDF "
                    "'revolute' joint; a 'continuous' one has two)"
                )
        legs.append(Leg(name, frame, frame_id, tuple(chain), tuple(model.names[j] for j in chain)))
    used = [j for leg in legs for j in leg.joint_ids]
    if len(set(used)) != len(used):
        raise RobotModelError(f"{robot_id}: two feet share a joint: expected four separate legs")
    extra = sorted(set(range(2, model.njoints)) - set(used))
    if extra:
        raise RobotModelError(
            f"{robot_id}: joint {model.names[extra[0]]!r} is in no leg: expected only the legs' joints"
        )
    return tuple(legs)


def joint_axis(joint: pin.JointModel) -> np.ndarray:
    """The unit rotation axis of a revolute joint in its own frame."""
    fixed = {
        "JointModelRX": (1.0, 0.0, 0.0),
        "JointModelRY": (0.0, 1.0, 0.0),
        "JointModelRZ": (0.0, 0.0, 1.0),
    }
    name = joint.shortname()
    if name in fixed:
        return np.array(fixed[name])
    axis = np.array(joint.extract().axis, dtype=float)
    return axis / np.linalg.norm(axis)


def check_sides(robot_id: str, legs: tuple[Leg, ...], hip_positions_base: np.ndarray) -> None:
    """Checks that each leg's hip is on its canonical side of the base (front/hind, left/right).

    Raises:
        RobotModelError: A hip is on the wrong side; names the leg and the frame.
    """
    for leg, hip in zip(legs, hip_positions_base, strict=True):
        front = leg.name[1] == "F"
        left = leg.name[0] == "L"
        if (hip[0] > 0.0) != front or (hip[1] > 0.0) != left:
            raise RobotModelError(
                f"{robot_id}: the hip of the {leg.name} leg (foot {leg.foot_frame!r}) is at "
                f"x {hip[0]:.3f} m, y {hip[1]:.3f} m in the base frame: expected "
                f"x {'>' if front else '<'} 0 and y {'>' if left else '<'} 0"
            )
