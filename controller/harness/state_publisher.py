"""The robot's state over zenoh: ``cairn/controller/<id>/state`` at 50 Hz of simulated time.

Each sample is JSON: ``t`` (the simulated time [s]), ``base_position`` [m], ``base_orientation`` (quaternion
x, y, z, w), ``joint_positions`` [rad] (the robot model's joint order) and ``contact`` (per foot, whether it
presses on the terrain). ``cairn run --connect`` publishes through a client session of its own
(:meth:`StatePublisher.connected`); ``cairn control`` publishes on the session that serves its queryables.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["STATE_RATE_HZ", "StatePublisher", "state_key", "state_sample"]

STATE_RATE_HZ = 50.0
"""How often the state is published [Hz of simulated time]."""


def state_key(controller_id: str) -> str:
    """The key expression a run's or a controller's state is published on."""
    return f"cairn/controller/{controller_id}/state"


def state_sample(sim: Any) -> str:
    """The JSON sample of a simulator's current state (``controller.sim.simulator.Simulator``)."""
    state = sim.state()
    contacts = [bool(touching) for touching in sim.contact_summary().feet_touching]
    return json.dumps(
        {
            "t": round(state.time, 4),
            "base_position": np.round(state.base_position, 5).tolist(),
            "base_orientation": np.round(state.base_quaternion_xyzw, 6).tolist(),
            "joint_positions": np.round(state.joint_positions, 5).tolist(),
            "contact": contacts,
        }
    )


class StatePublisher:
    """Publishes a simulator's state on ``cairn/controller/<id>/state`` every 1/50 s of simulated time."""

    def __init__(self, session: Any, controller_id: str, *, owns_session: bool = False) -> None:
        """Declares the publisher on an open zenoh session.

        Args:
            session: The zenoh session.
            controller_id: The run's or controller's id (the key's middle part).
            owns_session: Close the session in :meth:`close` (it was opened for this publisher).
        """
        self._session = session
        self._owns_session = owns_session
        self.key = state_key(controller_id)
        self._publisher = session.declare_publisher(self.key)
        self._next_s = 0.0

    @classmethod
    def connected(cls, connect: Sequence[str], controller_id: str) -> StatePublisher:
        """A publisher on a client session of its own, connected to ``connect`` (``cairn run --connect``)."""
        import zenoh

        from library.service import zenoh_config

        # A client session: the service (a peer) or a router routes its samples to every watcher.
        session = zenoh.open(zenoh_config((), list(connect), scouting=False, mode="client"))
        return cls(session, controller_id, owns_session=True)

    def maybe_publish(self, sim: Any) -> None:
        """Publishes the state when 1/50 s of simulated time has passed since the last sample."""
        if sim.time + 1e-9 < self._next_s:
            return
        self._next_s = max(self._next_s + 1.0 / STATE_RATE_HZ, sim.time)
        self._publisher.put(state_sample(sim))

    def close(self) -> None:
        """Undeclares the publisher (and closes its own session)."""
        self._publisher.undeclare()
        if self._owns_session:
            self._session.close()
