"""Bounds on what a command line can ask for: processes, seeds, digits, labels a round."""

from __future__ import annotations

import pytest

from atlatl_marl import cli
from atlatl_marl.play.pit import MAX_WORKERS

HUGE = "9" * 5000  # past Python's 4,300-digit limit for int()


@pytest.mark.parametrize("argv,says", [
    (["pit", "--workers", "300", "--games", "300"], f"--workers/-j: must be at most {MAX_WORKERS}, got 300"),
    (["pit", "--workers", str(10**8)], f"must be at most {MAX_WORKERS}"),
    (["league", "--policies", "pass-agg,random", "--workers", "100", "--out", "x"], f"must be at most {MAX_WORKERS}"),
    (["league", "--policies", "pass-agg,random", "--seed", str(10**150), "--out", "x"], "must be at most 2**256 - 1"),
    (["sweep", "--out", "x", "--workers", "100"], f"must be at most {MAX_WORKERS}"),
    (["pit", "--seed", HUGE], "--seed: invalid int value: '999"),
    (["pit", "--games", HUGE], "--games/-n: invalid int value: '999"),
    (["pit", "--games", "9" * 300], "must be at most 100000000, got an integer of 997 bits"),
    (["train", "--size", "3", "--teacher-labels", "5", "--teacher-rounds", "10", "--out", "x"],
     "--teacher-labels 5 is fewer than one label a round for --teacher-rounds 10"),
    (["train", "--size", "32", "--obs", "global", "--teacher-labels", str(10**8), "--out", "x"],
     "GiB (the pool of --teacher-pool 400000 and a round's new labels), more than this machine's"),
])
def test_out_of_bounds_is_one_short_line_before_anything_runs(argv, says, capsys, tmp_path, monkeypatch):
    """pit forked 294 processes for --workers 300; league's --seed of 150 digits was a traceback;
    a 5,000-digit --seed printed a 5,058-character line; 5 labels for 10 rounds crashed after the
    fifth round; 10**8 labels at L = 32 global failed after 9 s allocating 429 GiB."""
    monkeypatch.chdir(tmp_path)
    try:
        code = cli.main(argv)
    except SystemExit as exit:  # argparse's own refusals
        code = exit.code
    assert code == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]  # argparse's usage lines come first
    assert says in line and len(line) < 300, line[:400]
    assert not (tmp_path / "x").exists()
