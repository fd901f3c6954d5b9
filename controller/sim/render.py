"""Offscreen video of a simulation: MuJoCo's renderer (OSMesa on a machine without a GPU) to an MP4 file.

MuJoCo picks its OpenGL backend when it is first imported, from ``MUJOCO_GL``; ``controller.sim`` sets
``MUJOCO_GL=osmesa`` (unless already set) before any of its modules imports mujoco. A program that imports
mujoco itself before any ``controller.sim`` module must set ``MUJOCO_GL`` first. OSMesa needs the system
library
``libOSMesa`` (Debian/Ubuntu: ``apt-get install libosmesa6``).

The camera is the world's ``track`` camera: a fixed world-frame offset from the torso's centre of mass,
looking at it, so the robot stays in view as it walks. Frames are encoded with H.264 by imageio-ffmpeg.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

import imageio.v2 as imageio
import mujoco
import numpy as np
from mujoco.rendering.classic import gl_context

from controller.errors import ControllerInputError, RenderError
from controller.sim.world import World


class VideoRecorder:
    """Renders frames of a world's simulation from the tracking camera and writes them to an MP4 file.

    Call :meth:`capture` for every frame (or :meth:`capture_due` on every physics step to sample at ``fps`` in
    simulated time), then :meth:`close`; or use it as a context manager.

    Attributes:
        path: The MP4 file.
        fps: Frames per second of the video (of simulated time for :meth:`capture_due`).
        frame_count: How many frames were written.
    """

    def __init__(self, world: World, path: str | Path, *, fps: int = 30, width: int = 640, height: int = 480):
        """Opens the renderer and the video file.

        Args:
            world: The world whose simulation is filmed.
            path: The MP4 file to write (its folder must exist).
            fps: Frames per second, >= 1.
            width: Image width [pixels], even, at most the model's offscreen width (1920).
            height: Image height [pixels], even, at most the model's offscreen height (1080).

        Raises:
            ControllerInputError: On a bad size or frame rate.
            RenderError: When no offscreen OpenGL context can be made or the file cannot be opened.
        """
        model = world.mjmodel
        if not (isinstance(fps, int) and fps >= 1):
            raise ControllerInputError(f"video: fps must be an integer >= 1, got {fps!r}")
        max_width, max_height = model.vis.global_.offwidth, model.vis.global_.offheight
        for name, value, limit in (("width", width, max_width), ("height", height, max_height)):
            if not (isinstance(value, int) and 16 <= value <= limit and value % 2 == 0):
                raise ControllerInputError(
                    f"video: {name} must be an even integer in [16, {limit}], got {value!r}"
                )
        self.path = Path(path)
        self.fps = fps
        self.frame_count = 0
        self._world = world
        self._next_time = 0.0
        self._closed = False
        _check_backend()
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as error:  # the backends raise many types (RuntimeError, AttributeError, OSError...)
            raise RenderError(
                f"cannot create an offscreen OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}; "
                f"OSMesa needs libOSMesa, e.g. apt-get install libosmesa6): {error}"
            ) from error
        try:
            self._writer = imageio.get_writer(
                str(self.path), format="FFMPEG", mode="I", fps=fps, codec="libx264", macro_block_size=2
            )
        except Exception as error:
            self._renderer.close()
            raise RenderError(f"cannot open the video file {self.path}: {error}") from error

    def capture(self, data: mujoco.MjData) -> np.ndarray:
        """Renders the current state of ``data`` and appends it to the video.

        Args:
            data: The simulation's MuJoCo data (positions must be current, as after ``Simulator.step``).

        Returns:
            The frame, shape (height, width, 3), uint8 RGB.

        Raises:
            RenderError: When the recorder is closed, or rendering or encoding fails.
        """
        if self._closed:
            raise RenderError(f"the video {self.path} is already closed")
        try:
            self._renderer.update_scene(data, camera=self._world.camera_name)
            frame = self._renderer.render()
            self._writer.append_data(frame)
        except Exception as error:
            raise RenderError(f"cannot render or encode a frame of {self.path}: {error}") from error
        self.frame_count += 1
        self._next_time = float(data.time) + 1.0 / self.fps
        return frame

    def capture_due(self, data: mujoco.MjData) -> bool:
        """Captures a frame when ``1 / fps`` of simulated time has passed since the last one (or none yet).

        Args:
            data: The simulation's MuJoCo data.

        Returns:
            Whether a frame was captured.
        """
        if self.frame_count and float(data.time) + 1e-9 < self._next_time:
            return False
        next_time = self._next_time if self.frame_count else float(data.time)
        self.capture(data)
        self._next_time = next_time + 1.0 / self.fps
        return True

    def close(self) -> None:
        """Finishes the video file and frees the renderer (idempotent).

        Raises:
            RenderError: When the encoder fails to finish the file.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        except Exception as error:
            raise RenderError(f"cannot finish the video file {self.path}: {error}") from error
        finally:
            self._renderer.close()

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.close()


def _check_backend() -> None:
    """Refuses GLFW without a display: it would abort the process instead of raising."""
    backend = getattr(getattr(gl_context, "GLContext", None), "__module__", "")
    if backend.startswith("mujoco.glfw") and not os.environ.get("DISPLAY"):
        raise RenderError(
            "mujoco was imported before MUJOCO_GL was set, so it renders with GLFW, which needs a display; "
            "set MUJOCO_GL=osmesa (or egl) before the first import of mujoco"
        )
