"""Real-robot stack: AgileX Piper over CAN (piper_sdk on python-can), tactile cameras, watchdog.

Modules (imported on demand so that the simulator never needs piper_sdk or python-can):

* :mod:`~tactilereflex_gym.hardware.piper_link` - :class:`PiperLink`, the only code that calls piper_sdk;
* :mod:`~tactilereflex_gym.hardware.units` - m / rad / effort counts <-> SDK integers, clipping;
* :mod:`~tactilereflex_gym.hardware.protocol` - CAN ids and byte layouts;
* :mod:`~tactilereflex_gym.hardware.watchdog` - fault detection and the safe hold;
* :mod:`~tactilereflex_gym.hardware.frames`, :mod:`~tactilereflex_gym.hardware.cameras` - threaded
  tactile streams (OpenCV cameras, recorded playback, rendered frames);
* :mod:`~tactilereflex_gym.hardware.sim_node` - the simulated Piper CAN node;
* :mod:`~tactilereflex_gym.hardware.grasp_scene` - a toy object seen by synthetic tactile sensors;
* :mod:`~tactilereflex_gym.hardware.dry_run`, :mod:`~tactilereflex_gym.hardware.real_calibration` -
  ``tactilereflex real [--dry-run]`` and ``tactilereflex calibrate --real``.

The env is :class:`tactilereflex_gym.envs.piper_env.PiperEnv` (``TactileReflex/PiperReal-v0``).
"""
