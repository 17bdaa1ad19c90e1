"""``atlatl league``: its cells are pit's games, reruns reuse what matches, and the ranking."""

from __future__ import annotations

import glob
import json
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from atlatl_marl.cli import main
from atlatl_marl.errors import UsageError
from atlatl_marl.play import ScenarioSource, pit
from atlatl_marl.sweep.backends import folder_lock
from atlatl_marl.sweep.league import (CELLS_DIR, LOCK_FILE, LeagueConfig, bradley_terry, cell_file, field_margins,
                                      read_cell, run_league, split_policies)

POLICIES = ("pass-agg", "shootback", "mcts:rollouts=4,rollout=pass-agg")


def league(tmp_path, policies=POLICIES, games=8, seed=3, **kw) -> LeagueConfig:
    return LeagueConfig(policies=tuple(policies), out=str(tmp_path / "league"), games=games, seed=seed, size=3, **kw)


def cell_times(config):
    return {p: os.stat(p).st_mtime_ns for p in glob.glob(os.path.join(config.out, CELLS_DIR, "*.npz"))}


def test_every_cell_is_the_games_pit_plays(tmp_path):
    config = league(tmp_path)
    summary = run_league(config, progress=False)
    assert len(summary["cells"]) == len(POLICIES) ** 2
    for blue in POLICIES:
        for red in POLICIES:
            scores, meta = read_cell(os.path.join(config.out, CELLS_DIR, cell_file(blue, red)))
            expected = pit(blue, red, ScenarioSource(size=3), config.games, seed=config.seed, progress=False)
            assert np.array_equal(scores, expected.scores), (blue, red)
            assert meta["games"] == config.games and meta["seed"] == config.seed
    for name in ("matrix.csv", "matrix.json", "ranking.csv", "league.md", "heatmap.png"):
        assert os.path.getsize(os.path.join(config.out, name)) > 0
    saved = json.load(open(os.path.join(config.out, "matrix.json")))
    assert saved["policies"] == list(POLICIES) and len(saved["mean"]) == 3 and len(saved["sem"][0]) == 3


def test_a_model_cell_is_the_batched_pit_of_that_model(tmp_path):
    pytest.importorskip("torch")
    model = os.path.join(os.path.dirname(__file__), "..", "docs", "models", "dqn-local-small-L3.pt")
    from atlatl_marl.play.batched import pit_batched

    spec = "model:" + model
    config = league(tmp_path, policies=("pass-agg", spec), games=10)
    run_league(config, progress=False)
    scores, meta = read_cell(os.path.join(config.out, CELLS_DIR, cell_file(spec, "pass-agg")))
    assert np.array_equal(scores, pit_batched(spec, "pass-agg", ScenarioSource(size=3), 10, seed=3,
                                              progress=False).scores)
    assert meta["blue_model_sha256"] and meta["red_model_sha256"] is None


def test_a_rerun_reuses_its_cells_and_a_new_policy_plays_only_its_pairs(tmp_path):
    config = league(tmp_path, policies=("pass-agg", "passive"))
    run_league(config, progress=False)
    before = cell_times(config)
    run_league(config, progress=False)
    assert cell_times(config) == before
    bigger = league(tmp_path, policies=("pass-agg", "passive", "shootback"))
    run_league(bigger, progress=False)
    after = cell_times(bigger)
    assert len(after) == 9 and all(after[p] == t for p, t in before.items())


def test_cells_of_other_settings_are_refused_or_played_again_with_force(tmp_path):
    run_league(league(tmp_path, policies=("pass-agg", "passive")), progress=False)
    other = league(tmp_path, policies=("pass-agg", "passive"), games=13)
    with pytest.raises(UsageError, match="other settings: games=8"):
        run_league(other, progress=False)
    run_league(other, force=True, progress=False)
    scores, _ = read_cell(os.path.join(other.out, CELLS_DIR, cell_file("pass-agg", "passive")))
    assert len(scores) == 13


def test_a_second_league_in_the_same_folder_is_refused(tmp_path):
    config = league(tmp_path, policies=("pass-agg", "passive"))
    os.makedirs(config.out)
    with folder_lock(config.out, LOCK_FILE, "league"):
        with pytest.raises(UsageError, match="another league is running"):
            run_league(config, progress=False)


@pytest.mark.slow
def test_a_killed_league_resumes_to_the_same_cells(tmp_path):
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "atlatl_marl", "league", "--policies", "pass-agg,shootback,random,passive",
            "--size", "3", "--games", "400", "--seed", "5", "--out", str(out), "--no-progress"]
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    for line in process.stderr:  # the event: a first cell written
        if line.startswith("league: 1/"):
            break
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    done = len(glob.glob(str(out / CELLS_DIR / "*.npz")))
    assert 1 <= done < 16 and not os.path.exists(out / "matrix.json")
    assert subprocess.run(args, capture_output=True).returncode == 0
    whole = tmp_path / "whole"
    assert subprocess.run(args[:-3] + ["--out", str(whole), "--no-progress"], capture_output=True).returncode == 0
    assert json.load(open(out / "matrix.json"))["mean"] == json.load(open(whole / "matrix.json"))["mean"]


@pytest.mark.parametrize("text, specs", [
    ("a,b,c", ["a", "b", "c"]),
    ("pass-agg,mcts:rollouts=300,rollout=pass-agg,random", ["pass-agg", "mcts:rollouts=300,rollout=pass-agg", "random"]),
    ("flat-mc:rollouts=4,mcts:c=2,nodes=9", ["flat-mc:rollouts=4", "mcts:c=2,nodes=9"]),
    (" a , ,b ", ["a", "b"]),
    ("model:runs/x/model.pt,pass-agg", ["model:runs/x/model.pt", "pass-agg"]),
])
def test_policies_split_at_the_commas_between_specs(text, specs):
    assert split_policies(text) == specs


def test_bradley_terry_recovers_a_known_ratio_and_ties():
    two = bradley_terry(np.array([[0.0, 30.0], [10.0, 0.0]]), prior=0.0)
    assert two[0] - two[1] == pytest.approx(math.log(3.0), abs=1e-6)
    even = bradley_terry(np.full((3, 3), 5.0) * (1 - np.eye(3)))
    assert np.allclose(even, 0.0)
    shutout = bradley_terry(np.array([[0.0, 50.0], [0.0, 0.0]]))  # the prior keeps it finite
    assert np.all(np.isfinite(shutout)) and shutout[0] > shutout[1]


def test_field_margins_average_both_sides():
    cells = {("a", "b"): {"mean": 100.0, "sem": 4.0}, ("b", "a"): {"mean": -50.0, "sem": 3.0},
             ("a", "a"): {"mean": 0.0, "sem": 0.0}, ("b", "b"): {"mean": 0.0, "sem": 0.0}}
    (ma, sa), (mb, sb) = field_margins(["a", "b"], cells)
    assert ma == pytest.approx(75.0) and mb == pytest.approx(-75.0) and sa == pytest.approx(2.5) == sb


@pytest.mark.parametrize("argv, says", [
    (["--policies", "pass-agg"], "at least two policies"),
    (["--policies", "pass-agg,nope"], "unknown policy 'nope'"),
    (["--policies", "pass-agg,pass-agg"], "listed twice"),
    (["--policies", "pass-agg,mcts:rollouts=0"], "rollouts must be an integer"),
])
def test_bad_leagues_are_one_line(tmp_path, capsys, argv, says):
    code = main(["league", *argv, "--size", "3", "--games", "2", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and says in err and "\n" not in err


def test_the_command_prints_the_ranking(tmp_path, capsys):
    assert main(["league", "--policies", "pass-agg,passive", "--size", "3", "--games", "6", "--out",
                 str(tmp_path / "cli"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "1. pass-agg" in out and "2. passive" in out and "heatmap.png" in out


@pytest.mark.parametrize("spec, label", [
    ("pass-agg", "pass-agg"),
    ("model:docs/results/x/local-L5-seed2/model.pt", "model:local-L5-seed2"),
    ("model:runs/best.pt", "model:best.pt"),
    ("mcts:rollouts=300,rollout=pass-agg,c=2,nodes=99999", "mcts:rollouts=300,rollout=pa.."),
])
def test_the_heatmap_labels_are_short(spec, label):
    from atlatl_marl.sweep.league import short_label

    assert short_label(spec) == label


@pytest.mark.slow
def test_a_league_on_ray_plays_the_same_cells(tmp_path):
    """--backend ray: the same cells as local processes, on CI's running cluster (``--ray-address
    auto``) or on a Ray of this machine."""
    from test_sweep import _needs_ray, _running_cluster

    _needs_ray()
    policies = ("pass-agg", "shootback", "flat-mc:rollouts=1")
    local = run_league(league(tmp_path / "local", policies=policies, games=8), progress=False)
    address = "auto" if _running_cluster() else None
    import ray

    try:
        remote = run_league(league(tmp_path / "ray", policies=policies, games=8, backend="ray",
                                   ray_address=address), progress=False)
    finally:
        ray.shutdown()
    assert local["mean"] == remote["mean"] and local["sem"] == remote["sem"]
