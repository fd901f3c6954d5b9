"""Tests of controller.sim.render: an offscreen MP4 of a short simulation (OSMesa)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")  # before mujoco is first imported (by any module)

import imageio.v2 as imageio
import numpy as np
import pytest

from controller.errors import ControllerInputError, RenderError
from controller.sim.render import VideoRecorder
from controller.sim.simulator import Simulator
from controller.sim.world import build_world


@pytest.fixture(scope="module")
def world(robot, reference_scenario):
    return build_world(robot, reference_scenario)


def open_recorder(world, path, **kwargs) -> VideoRecorder:
    try:
        return VideoRecorder(world, path, **kwargs)
    except RenderError as error:
        if "OpenGL" in str(error):
            pytest.skip(f"no offscreen OpenGL on this machine (install libosmesa6): {error}")
        raise


def test_renders_frames_to_an_mp4(robot, world, tmp_path) -> None:
    simulator = Simulator(world)
    state = simulator.reset(
        np.array([0.0, 0.0, 0.6]), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions
    )
    path = tmp_path / "run.mp4"
    frames = []
    with open_recorder(world, path) as recorder:
        for _ in range(10):
            torques = (
                300.0 * (robot.standing_joint_positions - state.joint_positions)
                - 8.0 * state.joint_velocities
            )
            state = simulator.step(torques, n_substeps=33)
            frames.append(recorder.capture(simulator.data))
    assert recorder.frame_count == 10
    assert path.is_file() and path.stat().st_size > 0
    decoded = imageio.mimread(path, memtest=False)
    assert len(decoded) == 10
    assert decoded[0].shape == (480, 640, 3)
    assert frames[0].dtype == np.uint8 and frames[0].std() > 10.0  # a scene, not a blank image
    # The robot (dark torso, orange legs) is near the image centre: the camera follows the torso.
    centre = frames[-1][160:320, 213:426].reshape(-1, 3).astype(int)
    orange = (centre[:, 0] > 150) & (centre[:, 1] < 140) & (centre[:, 2] < 80)
    assert orange.mean() > 0.01


def test_capture_due_samples_simulated_time(robot, world, tmp_path) -> None:
    simulator = Simulator(world)
    simulator.reset(np.array([0.0, 0.0, 0.6]), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions)
    with open_recorder(world, tmp_path / "sampled.mp4", fps=20, width=320, height=240) as recorder:
        captured = [recorder.capture_due(simulator.data)]
        for _ in range(500):  # 0.5 s of physics
            simulator.step(np.zeros(12))
            captured.append(recorder.capture_due(simulator.data))
    assert recorder.frame_count == sum(captured) == 11  # t = 0, 0.05, ..., 0.5 s
    assert len(imageio.mimread(tmp_path / "sampled.mp4", memtest=False)) == 11
    with pytest.raises(RenderError, match="closed"):
        recorder.capture(simulator.data)


def test_bad_video_options(world, tmp_path) -> None:
    with pytest.raises(ControllerInputError, match="width"):
        VideoRecorder(world, tmp_path / "x.mp4", width=641)
    with pytest.raises(ControllerInputError, match="fps"):
        VideoRecorder(world, tmp_path / "x.mp4", fps=0)
