"""The control core: references, the MPC and its models, the whole-body inverse dynamics, the QP layer.

Nothing here imports MuJoCo or :mod:`controller.sim`: the controllers read a
:class:`controller.state.RobotState`, whoever produced it (``tests/test_architecture.py`` checks it).
"""
