"""`calibrate --real`: options from cli/calibrate.py map onto the protocol; prompts are injectable."""

import pytest

from tactilereflex_gym.apps.real_calibration import (
    STEPS,
    ConsolePrompter,
    protocol_from_args,
    run_real_calibration,
)
from tactilereflex_gym.apps.real_options import config_from_args
from tactilereflex_gym.testing.piper_fixtures import leaked_threads, live_threads, sdk_singletons


def _parse(*argv):
    from tactilereflex_gym.cli import build_parser

    return build_parser().parse_args(["calibrate", *argv])


def test_calibrate_cli_options_map_onto_the_protocol():
    args = _parse("--real", "--out", "x", "--cameras", "2", "3", "--resolution", "320x240",
                  "--episodes", "3", "--static-hold-s", "40")
    cfg = protocol_from_args(args)
    assert cfg.static_s == 120.0 and cfg.unloads == 3  # one 2-min hold, one unload per trial
    robot = config_from_args(args)
    assert robot.cameras == ("2", "3")  # indices, /dev/videoN paths or files; opened by cameras.py
    assert robot.tactile_size == (240, 320)  # --resolution is W x H, tactile_size (h, w)
    assert protocol_from_args(_parse("--real", "--out", "x", "--unloads", "5", "--presses", "4")).presses == 4


def test_console_prompter_uses_the_injected_reader():
    asked = []
    ConsolePrompter(read=lambda text: asked.append(text) or "").ask("no_contact", "Nothing touches the gels.")
    assert "Nothing touches the gels." in asked[0] and "Enter" in asked[0]
    assert "remove_support" in STEPS


def test_real_calibration_without_hardware_names_the_camera():
    before = live_threads()
    args = _parse("--real", "--out", "x", "--cameras", "97", "98", "--can-channel", "trnocan9")
    with pytest.raises(RuntimeError, match=r"cannot open the left tactile camera 97"):
        run_real_calibration(config_from_args(args), protocol_from_args(args), args.out, say=lambda s: None)
    assert leaked_threads(before) == [] and sdk_singletons("trnocan") == []


def test_real_and_calibrate_share_the_robot_options():
    from tactilereflex_gym.cli import build_parser

    opts = ["--can-channel", "can1", "--cameras", "2", "/dev/video4", "--resolution", "320x240", "--control-hz", "24"]
    parser = build_parser()
    real = parser.parse_args(["real", *opts])
    calib = parser.parse_args(["calibrate", "--real", "--out", "x", *opts])
    assert config_from_args(real) == config_from_args(calib)
    cfg = config_from_args(real)
    assert (cfg.can_channel, cfg.cameras, cfg.tactile_size, cfg.control_hz) == ("can1", ("2", "/dev/video4"),
                                                                               (240, 320), 24.0)
    # defaults: the hardware sensor size, or the dry run's synthetic one
    assert config_from_args(parser.parse_args(["real"])).tactile_size == (480, 640)
    assert config_from_args(parser.parse_args(["real", "--dry-run"])).tactile_size == (120, 160)
    assert config_from_args(parser.parse_args(["calibrate", "--real", "--dry-run", "--out", "x"])).tactile_size == (120, 160)


def test_parsing_the_command_line_needs_no_robot_stack():
    import subprocess
    import sys

    code = ("import sys; from tactilereflex_gym.cli import build_parser; build_parser(); "
            "print(sorted(m for m in ('can', 'piper_sdk') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
