"""F_n proxy of a grasped static hold vs grip effort (the tactile model's normal response).

    MUJOCO_GL=egl .venv/bin/python benchmarks/tactile_fn_response.py [--cup soft] [--efforts 1200 2500 5000]
        [--resolution 160x120 --params tactilereflex_gym/data/calibrated_soft_160x120.json]

Per effort: ``grasped_hold`` (45 ml, support removed, 0.5 s settle), then the median over 6 frames
at 12 Hz of max(F_n_raw L, R) with the shipped calibration's tau / n_min / gamma. Compare
F_n(e_max) with the shipped F_lim (docs/tactile.md, "Normal response").
"""

from __future__ import annotations

import argparse
from importlib import resources

import mujoco
import numpy as np

from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.reflex.proxies import TactileProxies
from tactilereflex_gym.sim.tactile import TactileConfig, TactileSensorModel
from tactilereflex_gym.sim.world import grasped_hold

FRAMES = 6
CONTROL_DT = 1 / 12


def fn_at(cup: str, effort: float, params: ReflexParams, size: tuple[int, int] = (640, 480),
          offset=(0.0, 0.0, 0.0)) -> tuple[float, float, int]:
    """(pad normal force N, median F_n proxy, contact cells of the left pad)."""
    w = grasped_hold(cup, 45.0, effort=effort, settle_s=0.5, grasp_offset=offset)
    sensor = TactileSensorModel(w.model, TactileConfig(width=size[0], height=size[1]))
    sensor.reset(np.random.default_rng(0))
    empty = mujoco.MjData(w.model)       # the open-gripper reference: nothing in contact
    mujoco.mj_forward(w.model, empty)
    proxies = TactileProxies(params)
    proxies.set_reference(*sensor.render(empty))
    fns = []
    for _ in range(FRAMES):
        w.step(CONTROL_DT)
        r = proxies.update(*sensor.render(w.data))
        fns.append(max(r.left.fn_raw, r.right.fn_raw))
    c = sensor.last_contacts[0]
    return float(c.fn), float(np.median(fns)), int((sensor._depth(c, float(c.gap.min()), 0) > 0).sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cup", default="soft", choices=("soft", "hard"))
    ap.add_argument("--efforts", type=float, nargs="+", default=[1200.0, 2500.0, 5000.0])
    ap.add_argument("--resolution", default="640x480", help="tactile image WxH")
    ap.add_argument("--grasp-offset-mm", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"),
                    help="cup placed off the gripper centre (SimWorld grasp_offset, mm)")
    ap.add_argument("--params", default=None, help="calibrated parameters (default: the shipped 640x480 file)")
    args = ap.parse_args()
    size = tuple(int(v) for v in args.resolution.lower().split("x"))
    path = args.params or resources.files("tactilereflex_gym") / "data" / f"calibrated_{args.cup}.json"
    params = ReflexParams.load(str(path))
    print(f"{args.cup} cup, {size[0]}x{size[1]}, f_lim = {params.f_lim:.1f} ({path})")
    for e in args.efforts:
        fn, proxy, cells = fn_at(args.cup, e, params, size, tuple(v / 1000 for v in args.grasp_offset_mm))
        print(f"effort {e:6.0f}: pad force {fn:.2f} N  F_n {proxy:6.1f}  F_n/f_lim {proxy / params.f_lim:.2f}"
              f"  contact cells {cells}")


if __name__ == "__main__":
    main()
