"""Fault-injection campaign on the real-robot stack: every fault the watchdog handles, one at a time.

PiperEnv with its real piper_sdk on python-can's virtual bus, against the simulated Piper node, with
the production watchdog limits. Each run grips a 40 mm object at effort 1500 (the fingers stall at
about 38.5 mm), injects one fault and keeps sending the policy's action, then closes the env. A
listener on the bus records every command frame. Per fault, over ``--repeats`` runs:

* ``detect``: detection latency from the injection (median / max, ms) and the fault code reported;
* ``at hold``: the last commanded effort and the fingers' opening when the safe hold latched;
* ``after hold``: the largest effort and the narrowest..widest opening in every gripper command from
  the hold on (the hold itself, later refusals, ``close()``), and the fingers' travel meanwhile;
* ``arm``: joint command frames on the bus after the hold (0 = the arm targets never moved);
* ``ok``: detected within 150 ms (cameras: within camera_stale_s + a frame), never more effort and
  never a wider opening than at the hold, no arm command after it.

Rows marked ``limitation`` show what cannot be detected (documented in docs/real_robot.md).

    .venv/bin/python benchmarks/bench_real_faults.py [--repeats 3] [--only torn noise ...]
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np

from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.units import stroke_to_sdk
from tactilereflex_gym.hardware.watchdog import WatchdogConfig
from tactilereflex_gym.testing.grasp_scene import wait_until
from tactilereflex_gym.testing.piper_fixtures import simulated_env

EFFORT = 1500.0
DETECT_S = 0.150
WINDOW_S = 0.3
"""How long the policy keeps stepping after the detection (or the injection) before close()."""
COMMAND_IDS = (P.ID_MOTION_CTRL_1, P.ID_MOTION_CTRL_2, *P.ID_JOINT_CTRL, P.ID_GRIPPER_CTRL, P.ID_MOTOR_ENABLE)


@dataclass(frozen=True)
class Scenario:
    name: str
    inject: Callable  # (env, node) -> None
    action: str = "hold"  # hold | move_arm | nan | out_of_range
    before_grasp: bool = False  # inject right after reset, with the gripper closing (frozen gripper feedback)
    then: Callable | None = None  # a second injection WINDOW_S after the first (the issue's "then silence")
    wrapper: bool = False  # run the policy behind the TactileReflexWrapper
    raise_in_with: bool = False  # close() after an exception instead of a fault
    limitation: bool = False
    camera: bool = False


def node(**fault):
    return lambda env, nd: nd.inject(**fault)


def cam(**fault):
    return lambda env, nd: env.cameras.right.inject_fault(**fault)


SCENARIOS = [
    Scenario("all feedback silent", node(silent=True)),
    Scenario("gripper id 0x2A8 dropped", node(dropped_ids={P.ID_GRIPPER_FEEDBACK})),
    Scenario("joint id 0x2A7 dropped", node(dropped_ids={P.ID_JOINT_FEEDBACK[2]})),
    Scenario("gripper frames malformed", node(malformed_ids={P.ID_GRIPPER_FEEDBACK})),
    Scenario("gripper reads 100 mm, then silent", node(gripper_stroke=0.100), then=node(silent=True)),
    Scenario("gripper reads -20 mm, then silent", node(gripper_stroke=-0.020), then=node(silent=True)),
    Scenario("gripper driver-error bit", node(gripper_status_bits=1 << P.BIT_DRIVER_ERROR)),
    Scenario("joint driver-error bit", node(driver_status_bits=1 << P.BIT_DRIVER_ERROR)),
    Scenario("joint collision bit", node(driver_status_bits=1 << P.BIT_SENSOR_OR_COLLISION)),
    Scenario("joint stall-protection bit", node(driver_status_bits=1 << P.BIT_DRIVER_STALL)),
    Scenario("e-stop (arm status 1)", node(arm_status=1)),
    Scenario("joint 3 comm fault (0x2A1)", node(arm_error_code=1 << (P.ERR_CODE_COMM_SHIFT + 2))),
    Scenario("joint 2 angle limit (0x2A1)", node(arm_error_code=1 << (P.ERR_CODE_LIMIT_SHIFT + 1))),
    Scenario("feedback frozen, arm moving", node(frozen=True), action="move_arm"),
    Scenario("feedback frozen, gripper closing", node(frozen=True), before_grasp=True),
    Scenario("feedback frozen, arm still", node(frozen=True), limitation=True),
    Scenario("camera stopped", cam(stop=True), camera=True),
    Scenario("camera frozen", cam(freeze=True), camera=True),
    Scenario("camera all black", cam(garbage="black"), camera=True),
    Scenario("camera saturated", cam(garbage="saturated"), camera=True),
    Scenario("camera wrong size", cam(garbage="size"), camera=True),
    Scenario("camera noise", cam(garbage="noise"), camera=True),
    Scenario("camera torn (last 10 % rows)", cam(garbage="torn"), camera=True),
    Scenario("torn frames, reflex wrapper", cam(garbage="torn"), camera=True, wrapper=True),
    Scenario("NaN action", lambda env, nd: None, action="nan"),
    Scenario("out-of-range action", lambda env, nd: None, action="out_of_range"),
    Scenario("close() after an exception", lambda env, nd: None, raise_in_with=True),
]


class FingerLog:
    """The simulated fingers' opening every 2 ms (the physical outcome, not a command)."""

    def __init__(self, nd) -> None:
        self.samples: list[tuple[float, float]] = []
        self._node, self._stop = nd, threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-fingers", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.002):
            self.samples.append((time.monotonic(), self._node.snapshot().stroke))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)


class BusLog:
    """Every command frame on the channel, in bus order, with its arrival time."""

    def __init__(self, channel: str) -> None:
        self.frames: list[tuple[float, int, bytes]] = []
        self._bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-bus-log", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self._bus.recv(timeout=0.05)
            if msg is not None and msg.arbitration_id in COMMAND_IDS:
                self.frames.append((time.monotonic(), msg.arbitration_id, bytes(msg.data)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self._bus.shutdown()


@dataclass
class Run:
    code: str | None = None
    latency_ms: float = float("nan")
    effort_at: float = float("nan")
    fingers_at_mm: float = float("nan")
    max_effort_after: float = float("nan")
    opening_after_mm: tuple[float, float] = (float("nan"), float("nan"))
    fingers_after_mm: tuple[float, float] = (float("nan"), float("nan"))
    arm_after: int = 0
    hold_seen: bool = False
    in_limits: bool = True
    """Every command after the injection within the stroke/effort limits and max_joint_step."""
    notes: list[str] = field(default_factory=list)


def _action(env, kind: str, k: int) -> np.ndarray:
    q = env.home_qpos.copy()
    stroke, effort = 0.0, EFFORT
    if kind == "move_arm":
        q[0] += 0.05 * (k + 1)  # one max_joint_step per step
    elif kind == "nan":
        effort = float("nan")
    elif kind == "out_of_range":
        q[0] += 1.0
        stroke, effort = -0.05, 9000.0
    return np.concatenate([q, [stroke, effort]]).astype(np.float32)


def one(sc: Scenario) -> Run:
    run = Run()
    with simulated_env(watchdog=WatchdogConfig()) as (env, nd, scene):
        log = BusLog(env.link.channel)
        hold: dict = {}
        orig_hold = env.link.safe_hold

        def traced_hold(reason, fault=True):
            if not hold:
                s = nd.snapshot()
                hold.update(effort=env.link.effort_cmd, fingers=s.stroke, n=len(log.frames), t=time.monotonic())
            out = orig_hold(reason, fault)
            hold.setdefault("sent", out)
            return out

        env.link.safe_hold = traced_hold
        stepper = env
        if sc.wrapper:
            from tactilereflex_gym.wrappers import TactileReflexWrapper

            stepper = TactileReflexWrapper(env, params="soft")
        fingers = None
        reflex_faults: set[str] = set()
        try:
            try:
                stepper.reset()
            except RuntimeError as exc:
                run.notes.append(f"reset failed: {exc}")
                return run
            hold_act = _action(env, "hold", 0)
            if not sc.before_grasp:
                for _ in range(40):
                    stepper.step(hold_act)
                    if nd.snapshot().stalled:
                        break
                stepper.step(hold_act)
                if env.supervisor.fault is not None:
                    run.notes.append(f"tripped before the injection: {env.supervisor.fault.reason}")
                    return run
            fingers = FingerLog(nd)
            n_inj = len(log.frames)
            t_inj = time.monotonic()
            sc.inject(env, nd)
            k, t_then, t_end = 0, None, None
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                while True:
                    now = time.monotonic()
                    f = env.supervisor.fault
                    if t_end is None and (f is not None or now - t_inj > 1.0):
                        t_end = now + WINDOW_S
                        t_then = now + WINDOW_S / 2 if sc.then is not None else None
                    if t_then is not None and now >= t_then:
                        sc.then(env, nd)
                        t_then = None
                    if t_end is not None and now >= t_end:
                        break
                    if sc.raise_in_with and k == 3:
                        break
                    _, _, terminated, _, info = stepper.step(_action(env, sc.action, k))
                    if terminated:
                        time.sleep(env.period)  # an ended episode returns at once: keep the policy's pace
                    if sc.wrapper and info["reflex"]["fault"]:
                        reflex_faults.add(info["reflex"]["fault"])
                    k += 1
            if sc.raise_in_with:
                try:
                    with env:
                        raise ZeroDivisionError("user code failed mid-episode")
                except ZeroDivisionError:
                    pass
        finally:
            if sc.wrapper:
                stepper.close()
            env.close()
            env.close()  # twice: idempotent
            wait_until(lambda: False, 0.1)  # let the last frames reach the listener
            if fingers is not None:
                fingers.close()
            log.close()
        f = env.supervisor.fault
        if f is not None:
            run.code = f.code
            run.latency_ms = (f.t - t_inj) * 1000
        if reflex_faults:
            run.notes.append("reflex saw: " + ", ".join(sorted(reflex_faults)))
        if sc.action == "out_of_range":
            run.in_limits = _in_limits(env, log.frames[n_inj:])
        if not hold:
            return run
        run.hold_seen = True
        run.effort_at, run.fingers_at_mm = hold["effort"], hold["fingers"] * 1000
        sent = hold["sent"]
        # the hold's own gripper frame and everything after it on the bus
        frames = log.frames[hold["n"]:]
        start = next((i for i, (_, arb, data) in enumerate(frames) if arb == P.ID_GRIPPER_CTRL
                      and P.unpack_gripper_ctrl(data)[0] == stroke_to_sdk(sent[0])), None)
        if start is None:
            run.notes.append("hold frame not seen on the bus")
            return run
        after = frames[start:]
        grip = [P.unpack_gripper_ctrl(d) for _, arb, d in after if arb == P.ID_GRIPPER_CTRL]
        run.max_effort_after = max(g[1] for g in grip)
        run.opening_after_mm = (min(g[0] for g in grip) / 1000, max(g[0] for g in grip) / 1000)
        run.arm_after = sum(arb in P.ID_JOINT_CTRL for _, arb, _ in after)
        tail = [x for t, x in fingers.samples if t >= hold["t"]] or [float("nan")]
        run.fingers_after_mm = (min(tail) * 1000, max(tail) * 1000)
    return run


def _in_limits(env, frames) -> bool:
    """Gripper commands within 0-70 mm and 0-5000, joint targets within max_joint_step of the last."""
    ok = True
    q = [None] * 6
    step = env.max_joint_step * 180_000 / np.pi + 1
    for _, arb, data in frames:
        if arb == P.ID_GRIPPER_CTRL:
            stroke, effort, _, _ = P.unpack_gripper_ctrl(data)
            ok &= 0 <= stroke <= P.GRIPPER_STROKE_MAX and 0 <= effort <= 5000
        elif arb in P.ID_JOINT_CTRL:
            i = 2 * P.ID_JOINT_CTRL.index(arb)
            for j, v in zip((i, i + 1), P.unpack_pair(data), strict=True):
                ok &= q[j] is None or abs(v - q[j]) <= step
                q[j] = v
    return bool(ok)


def _ok(sc: Scenario, runs: list[Run]) -> str:
    if sc.limitation:
        return "limitation" if all(r.code is None for r in runs) else "DETECTED?"
    if sc.action == "out_of_range":
        return "clipped" if all(r.code is None and r.in_limits for r in runs) else "NOT CLIPPED"
    limit = DETECT_S if not sc.camera else WatchdogConfig().camera_stale_s + 1 / 30 + 0.01
    for r in runs:
        if not r.hold_seen:
            return "NO HOLD"
        if not sc.raise_in_with and not (r.latency_ms <= 1000 * limit):
            return "SLOW"
        if r.max_effort_after > r.effort_at or r.opening_after_mm[1] > r.fingers_at_mm + 0.5:
            return "MORE"
        if r.fingers_after_mm[1] > r.fingers_at_mm + 0.5 or r.arm_after:
            return "MOVED"
    return "ok"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", nargs="*", help="run the scenarios whose name contains one of these words")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    logging.disable(logging.CRITICAL)  # every injected fault logs an error by design
    todo = [sc for sc in SCENARIOS if not args.only or any(w in sc.name for w in args.only)]
    t0 = time.monotonic()
    head = (f"{'fault':35s} {'code':20s} {'detect ms':>13s}  {'at hold':>13s}  {'after hold':>22s}  "
            f"{'fingers':>11s} {'arm':>3s}  ok")
    sub = (f"{'':35s} {'':20s} {'median   max':>13s}  {'effort   mm':>13s}  {'max effort  open mm':>22s}  "
           f"{'mm':>11s} {'':>3s}")
    print(f"fault campaign: PiperEnv + piper_sdk on virtual CAN, simulated Piper, 40 mm object at effort "
          f"{EFFORT:.0f}, production watchdog limits, {args.repeats} runs per fault")
    print(head)
    print(sub)
    for sc in todo:
        runs = [one(sc) for _ in range(args.repeats)]
        lat = np.array([r.latency_ms for r in runs])
        codes = sorted({r.code or "-" for r in runs})
        held = [r for r in runs if r.hold_seen]

        def agg(values, fn, fmt):
            vals = [v for v in values if np.isfinite(v)]
            return format(fn(vals), fmt) if vals else "-"

        det = (f"{agg(lat, np.median, '6.1f')} {agg(lat, np.max, '6.1f')}" if np.isfinite(lat).any()
               else f"{'-':>6s} {'-':>6s}")
        at = f"{agg([r.effort_at for r in held], max, '5.0f')} {agg([r.fingers_at_mm for r in held], max, '6.1f')}"
        after = (f"{agg([r.max_effort_after for r in held], max, '5.0f')}  "
                 f"{agg([r.opening_after_mm[0] for r in held], min, '5.1f')}..{agg([r.opening_after_mm[1] for r in held], max, '5.1f')}")
        fing = (f"{agg([r.fingers_after_mm[0] for r in held], min, '5.1f')}..{agg([r.fingers_after_mm[1] for r in held], max, '5.1f')}")
        arm = max((r.arm_after for r in held), default=0)
        notes = "; ".join(sorted({n for r in runs for n in r.notes}))
        print(f"{sc.name:35s} {','.join(codes):20s} {det:>13s}  {at:>13s}  {after:>22s}  {fing:>11s} {arm:3d}  "
              f"{_ok(sc, runs)}{'  (' + notes + ')' if notes else ''}")
    print(f"campaign: {len(todo)} faults x {args.repeats} runs in {time.monotonic() - t0:.0f} s")


if __name__ == "__main__":
    main()
