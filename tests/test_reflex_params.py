"""ReflexParams: presets from the thresholds table, validation messages, exact save/load."""

from __future__ import annotations

import json

import pytest

from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.reflex import params as pm


def test_presets_carry_the_thresholds_table():
    soft, hard = ReflexParams.preset("soft"), ReflexParams.preset("hard")
    assert (soft.theta_s, soft.theta_q, soft.theta_c, soft.f_lim, soft.f_stop) == (0.20, 0.12, -10.0, 45.0, 1.3)
    assert (hard.theta_s, hard.theta_q, hard.theta_c, hard.f_lim, hard.f_stop) == (0.20, 0.10, -3.5, 100.0, 5.5)
    assert soft.gamma == hard.gamma == 1.5 and soft.alpha == hard.alpha == 0.3
    assert (soft.e_init, soft.e_max, soft.de_slip, soft.de_prot) == (1200, 5000, 300, 400)
    with pytest.raises(ValueError) as info:
        ReflexParams.preset("glass")
    assert str(info.value) == pm.ERR_UNKNOWN_PRESET.format(name="glass", choices=["hard", "soft"])


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        (dict(de_prot=300.0), "de_prot=300.0 must exceed de_slip=300.0"),
        (dict(alpha=0.0), "alpha=0.0 must be in (0, 1]"),
        (dict(alpha=1.5), "alpha=1.5 must be in (0, 1]"),
        (dict(theta_c=0.0), "theta_c=0.0 must be < 0"),
        (dict(e_init=6000.0), "e_init (6000.0) <= e_max"),
        (dict(e_init=3000.0, e_max=2000.0), "e_init (3000.0) <= e_max (2000.0)"),
        (dict(morph_kernel=4), "morph_kernel=4 must be a positive odd number"),
        (dict(f_stop=50.0, f_lim=45.0), "f_stop=50.0 must be below f_lim=45.0"),
        (dict(flow_backend="sparse"), "flow_backend='sparse'"),
        (dict(n_min=200.5), "n_min=200.5 must be an integer"),
        (dict(parallel_sensors=1), "parallel_sensors=1 must be true or false"),
    ],
)
def test_validation_refuses_impossible_sets(changes, needle):
    with pytest.raises(ValueError) as info:
        ReflexParams(**changes)
    msg = str(info.value)
    assert msg.startswith(pm.ERR_INVALID.format(reason="")) and needle in msg


def test_non_finite_refused():
    with pytest.raises(ValueError) as info:
        ReflexParams(tau=float("nan"))
    assert str(info.value) == pm.ERR_NOT_FINITE.format(name="tau", value=float("nan"))


def test_unknown_field_in_file(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"theta_s": 0.3, "thetas": 0.3}))
    with pytest.raises(ValueError) as info:
        ReflexParams.load(path)
    assert str(info.value).startswith("unknown parameter(s) ['thetas']")


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_save_load_round_trips_exactly(tmp_path, suffix):
    if suffix == ".yaml":
        pytest.importorskip("yaml")  # YAML is optional (PyYAML); JSON always works
    p = ReflexParams.preset("hard").replace(theta_s=0.1 + 0.2, tau=6.999999999999999, notes={"k": [1, 2.5]})
    loaded = ReflexParams.load(p.save(tmp_path / f"params{suffix}"))
    assert loaded == p and loaded.theta_s == 0.1 + 0.2


def test_missing_file_names_the_fix(tmp_path):
    with pytest.raises(FileNotFoundError, match="tactilereflex calibrate"):
        ReflexParams.load(tmp_path / "none.json")


def test_resolve():
    assert ReflexParams.resolve("soft") == ReflexParams.preset("soft")
    assert ReflexParams.resolve(None) == ReflexParams()
