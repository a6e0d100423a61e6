"""`calibrate --real`: options from cli/calibrate.py map onto the protocol; prompts are injectable."""

import pytest

from tactilereflex_gym.apps.real_calibration import (
    STEPS,
    ConsolePrompter,
    _cameras_from_args,
    _config_from_args,
    _size_from_args,
    run_real_calibration,
)
from tactilereflex_gym.testing.piper_fixtures import leaked_threads, live_threads, sdk_singletons


def _parse(*argv):
    from tactilereflex_gym.cli import build_parser

    return build_parser().parse_args(["calibrate", *argv])


def test_calibrate_cli_options_map_onto_the_protocol():
    args = _parse("--real", "--out", "x", "--cameras", "2", "3", "--resolution", "320x240",
                  "--episodes", "3", "--static-hold-s", "40")
    cfg = _config_from_args(args)
    assert cfg.static_s == 120.0 and cfg.unloads == 3  # one 2-min hold, one unload per trial
    assert _cameras_from_args(args) == ("2", "3")  # indices, /dev/videoN paths or files; opened by cameras.py
    assert _size_from_args(args) == (240, 320)


def test_console_prompter_uses_the_injected_reader():
    asked = []
    ConsolePrompter(read=lambda text: asked.append(text) or "").ask("no_contact", "Nothing touches the gels.")
    assert "Nothing touches the gels." in asked[0] and "Enter" in asked[0]
    assert "remove_support" in STEPS


def test_real_calibration_without_hardware_names_the_camera():
    before = live_threads()
    args = _parse("--real", "--out", "x", "--cameras", "97", "98", "--can-channel", "trnocan9")
    with pytest.raises(RuntimeError, match=r"cannot open the left tactile camera 97"):
        run_real_calibration(args, say=lambda s: None)
    assert leaked_threads(before) == [] and sdk_singletons("trnocan") == []
