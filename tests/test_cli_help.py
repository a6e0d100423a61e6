"""Every sub-command's --help renders (argparse formats help strings with %, so a bare % breaks it)."""

import pytest

from tactilereflex_gym.cli import SUBCOMMANDS, main


@pytest.mark.parametrize("argv", [["--help"]] + [[name, "--help"] for name in SUBCOMMANDS], ids=lambda a: " ".join(a))
def test_help_renders(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    assert "usage: tactilereflex" in capsys.readouterr().out
