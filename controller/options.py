"""What a user picks a run's controller by: its name, the MPC's rate (light: the command line offers them)."""

from __future__ import annotations

CONTROLLERS = ("mpc", "tracking")
"""The controllers a run may use: the online MPC, or the set-point tracker."""
MPC_RATE_HZ = 50.0
"""How often the MPC re-solves by default, in simulated time [Hz] (``MpcSettings.rate_hz``)."""
