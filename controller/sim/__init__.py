"""The simulated world: the MuJoCo model of a scenario, the simulator, the sensor and the renderer.

MuJoCo picks its OpenGL backend at its first import, from ``MUJOCO_GL``; offscreen rendering on a machine
without a display needs OSMesa. This is the one place that sets ``MUJOCO_GL=osmesa`` (unless it is already
set, e.g. to ``egl`` on a GPU machine): every module that imports mujoco lives in this package, so this
runs first. A program that imports mujoco itself before any of them must set ``MUJOCO_GL`` first.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
