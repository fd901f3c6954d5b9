"""The controller: executes library motions in MuJoCo with whole-body inverse dynamics.

MuJoCo picks its OpenGL backend at its first import; offscreen rendering on a machine without a
display needs OSMesa, so the package sets ``MUJOCO_GL=osmesa`` (unless already set) before anything
imports mujoco.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
