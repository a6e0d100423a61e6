"""Golden images of the tactile renderer: a few seeded contact states of the tactile test scene,
rendered at 80x60 and compared with the images stored in ``tests/golden/tactile_80x60.npz``.

The images are exactly equal on the machine that made them. Elsewhere (another CPU, another MuJoCo
or OpenCV build) the physics can differ in its last bits, so the comparison allows
``MAX_CHANGED_FRACTION`` (1 %) of the pixels to differ. Measured here: squeezing 2.0001 N instead of
2 N changes 0.04 % of the pixels, by one grey level; 1 % more force changes 5.6 %; 10 % more grey
per mm of indentation changes 26 % (``test_a_changed_renderer_is_caught``).

After a deliberate change to the sensor model, regenerate the file and say why in the commit:

    MUJOCO_GL=egl .venv/bin/python tests/test_tactile_golden.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tactilereflex_gym.sim.tactile import TactileConfig, TactileSensorModel
from tactilereflex_gym.sim.tactile_testscene import build_test_scene, squeeze

GOLDEN = Path(__file__).parent / "golden" / "tactile_80x60.npz"
CONFIG = TactileConfig(width=80, height=60)
SEED = 7
MAX_CHANGED_FRACTION = 0.01

# name: (scene options, squeeze force N per pad, seconds squeezed, support removed for the last s)
STATES: dict[str, tuple[dict, float, float, float]] = {
    "no_contact": ({}, 0.0, 0.1, 0.0),
    "light_squeeze": ({}, 2.0, 0.5, 0.0),
    "firm_asymmetric": ({"right_pad_pitch_deg": 6.0, "object_offset_z": 0.004}, 6.0, 0.5, 0.0),
    "slipping": ({"mass": 0.1}, 1.5, 0.4, 0.1),
}


def render_state(scene: dict, force: float, seconds: float, slip_s: float,
                 config: TactileConfig = CONFIG) -> np.ndarray:
    """(2, h, w) uint8: left and right images after squeezing (and, last, letting the cup slip)."""
    model, data = build_test_scene(**scene)
    sensor = TactileSensorModel(model, config)
    sensor.reset(np.random.default_rng(SEED))
    squeeze(model, data, force, seconds - slip_s)
    if slip_s > 0:
        g = model.geom("support").id
        model.geom_contype[g] = model.geom_conaffinity[g] = 0
        squeeze(model, data, force, slip_s)
    mujoco.mj_forward(model, data)
    return np.stack(sensor.render(data))


def render_all(config: TactileConfig = CONFIG) -> dict[str, np.ndarray]:
    return {name: render_state(*spec, config=config) for name, spec in STATES.items()}


def _changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean(a != b))


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(GOLDEN) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def rendered() -> dict[str, np.ndarray]:
    return render_all()


def test_the_golden_file_covers_every_state(golden):
    assert set(golden) == set(STATES)
    for img in golden.values():
        assert img.dtype == np.uint8 and img.shape == (2, CONFIG.height, CONFIG.width)


@pytest.mark.parametrize("name", sorted(STATES))
def test_renderer_matches_the_golden_images(name, golden, rendered):
    frac = _changed_fraction(rendered[name], golden[name])
    assert frac <= MAX_CHANGED_FRACTION, (
        f"{name}: {100 * frac:.2f} % of the pixels differ from "
        f"{GOLDEN.name}; if the sensor model changed on purpose, regenerate it (see the module docstring)"
    )


def test_the_states_are_distinct(golden):
    """Each state shows something the others do not (else the file guards less than it seems)."""
    names = sorted(golden)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert _changed_fraction(golden[a], golden[b]) > 20 * MAX_CHANGED_FRACTION, (a, b)


def test_a_changed_renderer_is_caught(golden):
    """A small change to the sensor model (10 % more grey per mm of gel indentation) must exceed the
    tolerance: the test guards the model, not only the file format."""
    changed = dataclasses.replace(CONFIG, depth_gain_grey_per_mm=1.1 * CONFIG.depth_gain_grey_per_mm)
    frac = _changed_fraction(render_state(*STATES["light_squeeze"], config=changed), golden["light_squeeze"])
    assert frac > 10 * MAX_CHANGED_FRACTION


if __name__ == "__main__":
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, **render_all())
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes)")
