"""The controller: executes library motions with an MPC and whole-body inverse dynamics.

Layout (dependencies point down, never up):

- :mod:`controller.harness`: the run loop, the batch runner, the command line, the demo and the plots;
- :mod:`controller.sim`: the MuJoCo world, the simulator, the sensor and the renderer;
- :mod:`controller.control`: the controllers (tracking, MPC), their models and the whole-body inverse
  dynamics; it never imports MuJoCo;
- :mod:`controller.state` and :mod:`controller.errors`: the state the controllers read, and the errors.
"""
