"""The TactileReflexWrapper on PiperEnv in dry-run mode (SDK, virtual CAN, threads, watchdog),
and the hardware calibration protocol driven by scripted prompts."""

import json

import pytest

from tactilereflex_gym.apps.dry_run import DRY_RUN_CONFIG, run_dry_run
from tactilereflex_gym.apps.real_calibration import ProtocolConfig, run_real_calibration
from tactilereflex_gym.testing.piper_fixtures import RELAXED_LIVENESS

pytestmark = pytest.mark.slow  # whole dry-run sessions on the simulated Piper node

# Liveness timing is tested in test_hardware_watchdog.py; here a loaded CI core must not end the
# grasp early, so the liveness limits are relaxed (every other check stays as in production).
RELAXED = DRY_RUN_CONFIG.replace(watchdog=RELAXED_LIVENESS)


def test_reflex_holds_the_grasp_that_fixed_effort_drops(no_leaks):
    lines = []
    held = run_dry_run(RELAXED, duration_s=4.0, lift_s=2.0, reflex=True, say=lines.append)
    assert held.fault is None, held.fault
    assert [s for _, s in held.states][-2:] == ["CLOSING", "HOLDING"]
    assert held.fired.get("slip", 0) >= 1 and held.effort_max > 1200  # the weight made it slip, it tightened
    assert held.held and not held.dropped
    assert any("grasp held" in line for line in lines)
    passthrough = run_dry_run(RELAXED, duration_s=4.0, lift_s=2.0, reflex=False, say=lambda s: None)
    assert passthrough.fault is None
    assert passthrough.dropped and passthrough.effort_max == 1200  # same script, nominal effort only


def test_cli_dry_run_exit_code(no_leaks, capsys):
    from tactilereflex_gym.cli import main

    rc = main(["real", "--dry-run", "--duration", "3", "--lift-s", "1.8"])
    out = capsys.readouterr().out
    assert "simulated Piper" in out and "watchdog fault:" in out
    # production watchdog limits here: on a heavily loaded machine it may (correctly) stop the session
    if "watchdog fault: none" in out:
        assert rc == 0 and "reflex -> HOLDING" in out and "grasp held" in out
    else:
        # a fault ends the session with exit code 1 whatever the grasp: the safe hold is meant to
        # keep a held object held, so "grasp held" is a valid outcome here too
        assert rc == 1 and "result: grasp" in out


def test_real_cli_refuses_to_move_without_yes(capsys):
    from tactilereflex_gym.cli import main

    assert main(["real", "--preset", "soft"]) == 2  # parameters chosen, the motion not confirmed
    assert "--yes" in capsys.readouterr().out


def test_calibration_protocol_with_scripted_prompts(no_leaks, tmp_path):
    seen = []
    protocol = ProtocolConfig(static_s=4.5, unloads=2, presses=1, noise_s=1.0, unload_window_s=1.0,
                              press_window_s=1.0, effort=2000.0)
    with pytest.warns(UserWarning, match="record longer"):  # few samples for P99.9: the core says so
        assert run_real_calibration(RELAXED.replace(control_hz=24.0), protocol, tmp_path, dry_run=True,
                                    say=seen.append) == 0
    params = json.loads((tmp_path / "params.json").read_text())
    assert (tmp_path / "report.txt").is_file() and (tmp_path / "recording.npz").is_file()
    assert params["tau"] > 0 and params["theta_s"] > 0 and params["f_stop"] < params["f_lim"]
    report = (tmp_path / "report.txt").read_text()
    assert "TPR 100.0% (2/2 slip events)" in report  # both support removals seen as slips
    text = "\n".join(seen)
    assert "static hold" in text and "Fn L/R" in text  # progress with live proxy readout
    assert "REMOVE the support" in text and "[dry run: done automatically]" in text
    # closes at the reflex's closing effort (the f_stop onsets), holds at the holding effort (f_lim)
    assert "close slowly at effort 1200 and hold at 2000" in text and "effort 2000" in text



def test_dry_run_gives_no_resolution_warning(no_leaks):
    import warnings

    from tactilereflex_gym.reflex.proxies import WARN_RESOLUTION

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # the project's pytest filters hide this warning elsewhere
        run_dry_run(RELAXED, duration_s=1.0, lift_s=0.8, say=lambda s: None)
    prefix = WARN_RESOLUTION.split("{")[0]
    assert not [w for w in caught if str(w.message).startswith(prefix)]
