"""Test fixtures for the real-robot stack, shipped so that users can dry-run their own code too.

* :mod:`~tactilereflex_gym.testing.sim_node` - :class:`SimulatedPiperNode`, a Piper CAN node on
  python-can's virtual bus (the firmware side of the protocol, with fault injection);
* :mod:`~tactilereflex_gym.testing.grasp_scene` - a toy object between the fingers, seen by
  synthetic tactile sensors, driven by the node's gripper;
* :mod:`~tactilereflex_gym.testing.piper_fixtures` - unique virtual channels, thread and SDK
  singleton leak checks, and a ready ``PiperEnv`` on a simulated node.

Production code never imports this package (an import-linter contract checks it).
"""
