"""The command line's own checks: bad options end in argparse's message and exit status 2."""

import pytest

from atlatl_marl.cli import build_parser

BAD_OPTIONS = [
    ("train", ["--size", "3", "--scenario", "x.scn"]), ("train", ["--steps", "-1"]), ("train", ["--algo", "ppo"]),
    ("train", ["--size", "2"]), ("train", ["--envs", "x"]),
    ("sweep", ["--eval-games", "1"]), ("sweep", ["--train-steps", "-1"]), ("sweep", ["--levels", "2-4"]),
    ("sweep", ["--models", "local,alien"]), ("sweep", ["--algo", "maskable-ppo"]),
    ("pit", ["--size", "3", "--games", "0"]), ("pit", ["--size", "2"]), ("pit", []),
]


@pytest.mark.parametrize("command,argv", BAD_OPTIONS)
def test_bad_options_are_refused_by_the_parser(command, argv, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([command, *argv])
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err
