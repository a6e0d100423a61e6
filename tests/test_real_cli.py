"""`tactilereflex real`: never on the real robot without a calibration unless a preset is asked for by
name; the dry run has a calibration of its own sensors."""

from tactilereflex_gym.apps.dry_run import DRY_RUN_CONFIG, dry_run_params_path
from tactilereflex_gym.apps.real_options import DRY_RUN_RESOLUTION
from tactilereflex_gym.cli import build_parser, main
from tactilereflex_gym.cli.real import ERR_NEED_CALIBRATION, ERR_PRESET_AS_FILE, WARN_PRESET, reflex_params
from tactilereflex_gym.reflex.params import RESOLUTION_NOTE, ReflexParams


def test_real_robot_refuses_to_run_without_a_calibration(capsys):
    assert "tactilereflex calibrate --real" in ERR_NEED_CALIBRATION
    assert main(["real", "--yes"]) == 2  # refused before anything talks to the robot
    assert ERR_NEED_CALIBRATION in capsys.readouterr().err
    assert main(["real", "--yes", "--params", "soft"]) == 2  # a preset only when asked for as one
    assert ERR_PRESET_AS_FILE.format(name="soft") in capsys.readouterr().err


def test_a_preset_is_an_explicit_opt_in(capsys):
    params = reflex_params(build_parser().parse_args(["real", "--preset", "hard"]))
    assert params == ReflexParams.preset("hard")
    assert WARN_PRESET.format(name="hard") in capsys.readouterr().err


def test_dry_run_uses_the_calibration_of_its_own_sensors(tmp_path):
    params = reflex_params(build_parser().parse_args(["real", "--dry-run"]))
    assert params == ReflexParams.load(dry_run_params_path())
    assert params.notes[RESOLUTION_NOTE] == list(DRY_RUN_RESOLUTION) == list(DRY_RUN_CONFIG.tactile_size[::-1])
    # derived by the calibration protocol, every threshold: not typed in
    assert all(d["derived"] for d in params.notes["calibration"].values())
    assert {"tau", "n_min", "theta_s", "theta_q", "theta_c", "f_lim", "f_stop"} <= set(params.notes["calibration"])
    own = tmp_path / "params.json"
    ReflexParams.preset("soft").replace(source="mine").save(own)
    assert reflex_params(build_parser().parse_args(["real", "--dry-run", "--params", str(own)])).source == "mine"
