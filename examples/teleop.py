"""Haptic-free keyboard teleoperation of Pour-v0 with the reflex minding the grip force.

    python examples/teleop.py --record runs/teleop_demo.npz

Keys: w/s x, a/d y, r/f z, u/o roll, i/k pitch, j/l yaw, space close/open, q quit. The session's
joint trajectory and grip intents are saved with --record and replay with TrajectoryPolicy
(examples: tactilereflex_gym.policies.TrajectoryPolicy("runs/teleop_demo.npz")).
"""

from __future__ import annotations

import argparse
import sys
import time

import gymnasium as gym

import tactilereflex_gym  # noqa: F401  (registers the env ids)
from tactilereflex_gym.contract import control_hz_of
from tactilereflex_gym.policies.teleop import KeyboardTeleop
from tactilereflex_gym.policies.trajectory import TrajectoryRecorder
from tactilereflex_gym.wrappers import TactileReflexWrapper


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cup", choices=("soft", "hard"), default="soft")
    p.add_argument("--volume-ml", type=float, default=45.0)
    p.add_argument("--params", default=None, help="reflex parameters: calibrated JSON path or preset "
                   "(default: the env's shipped calibration)")
    p.add_argument("--effort", type=float, default=1200.0, help="nominal grasp effort (counts)")
    p.add_argument("--record", default=None, help="save the joint trajectory + intents to this .npz")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-s", type=float, default=120.0)
    args = p.parse_args(argv)

    env = gym.make("TactileReflex/Pour-v0", cup=args.cup, volume_ml=args.volume_ml, arm_mode="ee_delta")
    env = TactileReflexWrapper(env, params=args.params, control_hz=control_hz_of(env))
    teleop = KeyboardTeleop.for_env(env, nominal_effort=args.effort)
    hz = control_hz_of(env)
    recorder = TrajectoryRecorder(hz, meta={"source": "keyboard teleop", "env": "TactileReflex/Pour-v0",
                                            "cup": args.cup, "volume_ml": args.volume_ml})
    obs, info = env.reset(seed=args.seed)
    print(__doc__.split("\n\n")[2])
    try:
        for _ in range(int(args.max_s * hz)):
            t0 = time.monotonic()
            action = teleop.act(obs, info)
            recorder.record(obs, action)
            obs, _, terminated, truncated, info = env.step(action)
            r = info.get("reflex", {})
            print(f"\rgrip {'closed' if teleop.grip_closed else 'open  '} state {r.get('state', '?'):8s} "
                  f"effort {r.get('sent_cmd', (0, 0))[1]:6.0f} poured {info.get('water_poured_ml', 0):5.1f} ml ",
                  end="", flush=True)
            if teleop.finished or terminated or truncated:
                break
            time.sleep(max(0.0, 1.0 / hz - (time.monotonic() - t0)))  # real time for a person
    finally:
        teleop.key_source.close()
        print()
    if args.record and len(recorder):
        path = recorder.to_trajectory().save(args.record)
        print(f"saved {len(recorder)} steps to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
