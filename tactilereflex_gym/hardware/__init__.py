"""Real-robot stack: AgileX Piper over CAN (piper_sdk on python-can), tactile cameras, watchdog.

Modules (imported on demand so that the simulator never needs piper_sdk or python-can):

* :mod:`~tactilereflex_gym.hardware.piper_link` - :class:`PiperLink`, the only code that calls piper_sdk;
* :mod:`~tactilereflex_gym.hardware.units` - m / rad / effort counts <-> SDK integers, clipping;
* :mod:`~tactilereflex_gym.hardware.protocol` - CAN ids and byte layouts;
* :mod:`~tactilereflex_gym.hardware.watchdog` - fault detection and the safe hold;
* :mod:`~tactilereflex_gym.hardware.frames`, :mod:`~tactilereflex_gym.hardware.cameras` - threaded
  tactile streams (OpenCV cameras, recorded playback, rendered frames);

These are drivers: they import only the reflex core and the shared contract, never envs, experiments
or applications. The simulated Piper node and the synthetic grasp scene are test fixtures
(:mod:`tactilereflex_gym.testing`); ``tactilereflex real`` and ``tactilereflex calibrate --real`` are
applications (:mod:`tactilereflex_gym.apps`).

The env is :class:`tactilereflex_gym.envs.piper_env.PiperEnv` (``TactileReflex/PiperReal-v0``).
"""
