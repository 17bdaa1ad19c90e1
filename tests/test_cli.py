"""The command line's own checks: bad options end in argparse's message and exit status 2."""

import pytest

from atlatl_marl.cli import build_parser

BAD_OPTIONS = [
    ("train", ["--size", "3", "--scenario", "x.scn"]), ("train", ["--steps", "0"]), ("train", ["--algo", "ppo"]),
    ("train", ["--size", "2"]), ("train", ["--envs", "x"]),
    ("sweep", ["--eval-games", "1"]), ("sweep", ["--train-steps", "0"]), ("sweep", ["--levels", "2-4"]),
    ("sweep", ["--models", "local,alien"]), ("sweep", ["--algo", "maskable-ppo"]),
    ("pit", ["--size", "3", "--games", "0"]), ("pit", ["--size", "2"]), ("pit", []),
]


@pytest.mark.parametrize("command,argv", BAD_OPTIONS)
def test_bad_options_are_refused_by_the_parser(command, argv, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([command, *argv])
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


# --- Ctrl-C ends every long command within a second or two ---------------------------------------

LONG_COMMANDS = {
    "pit": ["pit", "--size", "12", "--games", "10000000", "--no-progress"],
    "pit, 2 workers": ["pit", "--size", "12", "--games", "10000000", "--workers", "2", "--no-progress"],
    "train": ["train", "--size", "5", "--obs", "local", "--steps", "10000000", "--envs", "8", "--no-progress",
              "--no-tensorboard", "--threads", "1", "--eval-every", "0", "--eval-games", "0"],
}


@pytest.mark.parametrize("name", list(LONG_COMMANDS))
def test_ctrl_c_stops_a_long_command_at_once(name, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    argv = list(LONG_COMMANDS[name])
    if argv[0] == "train":
        argv += ["--out", str(tmp_path / "run")]
    proc = subprocess.Popen([sys.executable, "-m", "atlatl_marl", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            env=dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    try:
        time.sleep(6.0)  # well into the work (imports and the first games or updates)
        assert proc.poll() is None, proc.stderr.read()
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=10)
        waited = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = proc.stderr.read()
    assert code == 130 and "interrupted" in err and "Traceback" not in err, err
    assert waited < 3.0, f"{name} took {waited:.1f} s to stop"
