"""Robots as data: each robot's description, the model loaded from its URDF, and what is derived from it.

A robot is a TOML description (``robots/descriptions/<id>.toml``: where its URDF and SRDF come from, its feet,
its end effector) and nothing else: the legs' joints, the contact shapes, the standing posture, the limits
and every dimension the planner and the controller need are read or derived from the installed model. This
package sits at the bottom of cairn beside ``scenarios``; it imports nothing of cairn but ``cairn.errors``.
"""
