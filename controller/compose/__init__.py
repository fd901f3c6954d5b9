"""The trajectory composer: library motions aligned one after another, junctions bridged and costed.

It imports the control core (one MPC iteration costs a junction), never the simulator.
"""
