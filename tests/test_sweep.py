"""A tiny sweep end to end, and a sweep killed mid-way then restarted."""

from __future__ import annotations

import glob
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from conftest import REPO

TINY = ["--levels", "3,4", "--models", "local,rule-based,random", "--train-steps", "200", "--eval-games", "20",
        "--net", "small", "--seed", "3", "--no-progress"]
OUTPUTS = ["table1.md", "table1.csv", "table2.md", "table2.csv", "hsd.md", "hsd.csv", "fig7.png", "fig8.png",
           "report.md", "sweep.json"]
COMPARED = ["table1.csv", "table2.csv", "hsd.csv"]


def _sweep(out, *extra, wait=True):
    cmd = [sys.executable, "-m", "atlatl_marl", "sweep", "--out", str(out), *TINY, *extra]
    env = dict(os.environ, PYTHONPATH=REPO)
    if wait:
        return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)


def _scores(out):
    result = {}
    for path in sorted(glob.glob(os.path.join(out, "scores", "*.npz"))):
        with np.load(path) as data:
            result[os.path.basename(path)] = data["scores"].copy()
    return result


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    proc = _sweep(out)
    assert proc.returncode == 0, proc.stderr
    return out, proc


@pytest.mark.slow
def test_tiny_sweep_produces_every_output(straight):
    out, proc = straight
    for name in OUTPUTS:
        assert os.path.getsize(os.path.join(out, name)) > 0, name
    assert len(_scores(out)) == 6
    table = open(os.path.join(out, "table1.md")).read()
    assert "rule-based (paper) | 50.0 | 97.4" in table and "local (ours)" in table
    report = open(os.path.join(out, "report.md")).read()
    assert "atlatl sweep" in report and "--train-steps 200" in report
    assert "Table 1" in proc.stdout


@pytest.mark.slow
def test_killed_sweep_restarted_gives_the_same_files(straight, tmp_path):
    out_a, _ = straight
    out_b = tmp_path / "killed"
    proc = _sweep(out_b, wait=False)
    deadline = time.time() + 300
    # kill it once it is part-way: a model trained, or the first scores written
    while time.time() < deadline and not glob.glob(os.path.join(out_b, "models", "*", "model.pt")):
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not os.path.exists(os.path.join(out_b, "table1.md"))  # really cut short
    again = _sweep(out_b)
    assert again.returncode == 0, again.stderr
    a, b = _scores(out_a), _scores(out_b)
    assert a.keys() == b.keys()
    for name in a:
        assert np.array_equal(a[name], b[name]), name
    for name in COMPARED:
        assert open(os.path.join(out_a, name)).read() == open(os.path.join(out_b, name)).read(), name
    # a third run has nothing left to do and changes no cell
    before = {p: os.path.getmtime(p) for p in glob.glob(os.path.join(out_b, "scores", "*.npz"))}
    assert _sweep(out_b).returncode == 0
    assert before == {p: os.path.getmtime(p) for p in glob.glob(os.path.join(out_b, "scores", "*.npz"))}


def _needs_ray():
    """Ray, or a skip; where ATLATL_REQUIRE_RAY is set (CI), a missing Ray fails instead."""
    if os.environ.get("ATLATL_REQUIRE_RAY"):
        import ray  # noqa: F401 - fails the test where CI promised Ray

        return
    pytest.importorskip("ray")


def _running_cluster() -> bool:
    """Whether a Ray cluster of this machine is up (``ray start --head``: CI starts one)."""
    if os.environ.get("RAY_ADDRESS"):
        return True
    temp = os.environ.get("RAY_TMPDIR") or "/tmp"
    return os.path.exists(os.path.join(temp, "ray", "ray_current_cluster"))


@pytest.mark.slow
def test_ray_backend_gives_the_same_cells(straight, tmp_path):
    """--backend ray computes the very same cells as local processes: on the running cluster where
    there is one (``--ray-address auto``; CI starts one with ``ray start --head``), else on a
    Ray instance of its own."""
    _needs_ray()
    if os.environ.get("ATLATL_REQUIRE_RAY"):
        assert _running_cluster(), "CI starts a Ray cluster (ray start --head) before the tests"
    out_a, _ = straight
    out_r = tmp_path / "ray"
    address = ["--ray-address", "auto"] if _running_cluster() else []
    proc = _sweep(out_r, "--backend", "ray", *address, "--levels", "3")  # half the cells: CI's time
    assert proc.returncode == 0, proc.stderr
    a, r = _scores(out_a), _scores(out_r)
    assert r and set(r) == {name for name in a if "L3" in name}, (sorted(a), sorted(r))
    for name in r:
        assert np.array_equal(a[name], r[name]), name


def test_ray_with_no_cluster_is_one_line(tmp_path):
    """--ray-address auto with no cluster running was a 32-line traceback. (Where a cluster runs,
    auto finds it, so CI runs this test before it starts its cluster.)"""
    _needs_ray()
    if _running_cluster():
        pytest.skip("a Ray cluster is running here: --ray-address auto finds it")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["PYTHONPATH"] = REPO
    cmd = [sys.executable, "-m", "atlatl_marl", "sweep", "--out", str(tmp_path / "out"), *TINY,
           "--backend", "ray", "--ray-address", "auto"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and "no Ray cluster at --ray-address auto" in lines[-1], proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr


# --- the configuration --------------------------------------------------------------------------

def _sweep_options(argv):
    from atlatl_marl.cli import build_parser
    from atlatl_marl.cli.options import config_kwargs
    from atlatl_marl.sweep import SweepConfig

    return SweepConfig(**config_kwargs(build_parser().parse_args(["sweep", *argv]), SweepConfig))


def test_sweep_options_are_the_config_fields():
    from atlatl_marl.sweep import SweepConfig

    assert _sweep_options([]) == SweepConfig(out="runs/sweep")
    config = _sweep_options(["--levels", "3-5,8", "--models", "local,random", "--algo", "masked-dqn",
                             "--train-steps", "300", "--resume-training"])
    assert config.levels == (3, 4, 5, 8) and config.models == ("local", "random")
    assert (config.algo, config.train_steps, config.resume_training) == ("masked-dqn", 300, True)


def test_training_settings_come_from_train_config():
    from dataclasses import fields

    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.sweep import SweepConfig
    from atlatl_marl.sweep.report import command_line

    train_fields = {f.name: f for f in fields(TrainConfig)}
    derived = {f.name: f.metadata["source_field"] for f in fields(SweepConfig) if "source_field" in f.metadata}
    assert derived == {"preset": "preset", "train_steps": "steps", "net": "net", "algo": "algo", "eval_batch": "eval_batch",
                       "learning_starts": "learning_starts", "max_minutes": "max_minutes",
                       "demonstrations": "demonstrations", "exploration_initial_eps": "exploration_initial_eps",
                       "imitation": "imitation", "imitation_weight": "imitation_weight",
                       "imitation_decay_steps": "imitation_decay_steps", "n_step": "n_step",
                       **{name: name for name in ("teacher", "teacher_labels", "teacher_rounds", "teacher_updates",
                                                  "teacher_loss", "teacher_temperature", "teacher_pool", "teacher_average",
                                                  "teacher_workers")}}
    sweep_fields = {f.name: f for f in fields(SweepConfig)}
    assert sweep_fields["train_steps"].metadata["minimum"] == train_fields["steps"].metadata["minimum"]
    assert sweep_fields["net"].metadata["choices"] == train_fields["net"].metadata["choices"]
    config = SweepConfig(out="o", train_steps=5000, net="paper", algo="masked-dqn")
    settings = config.train_settings()
    assert settings == {"preset": "lockstep", "steps": 5000, "net": "paper", "algo": "masked-dqn", "eval_batch": 256,
                        "learning_starts": 500, "demonstrations": 0, "exploration_initial_eps": 1.0,
                        "imitation": "ranking", "imitation_weight": 0.0, "imitation_decay_steps": 0, "n_step": 1,
                        "teacher_loss": "soft", "teacher_temperature": 0.3, "teacher_average": 0}
    search = SweepConfig(out="o", preset="search", train_steps=0, teacher="flat-mc:rollouts=8", teacher_labels=2000)
    from atlatl_marl.sweep.run import train_config
    assert (train_config(search, "local", 6).teacher, train_config(search, "local", 6).teacher_labels) == (
        "flat-mc:rollouts=8", 2000)
    by_side = train_config(SweepConfig(out="o", preset="search", train_steps=0), "local", 5)
    assert (by_side.teacher_labels, by_side.teacher_rounds, by_side.steps) == (480_000, 30, 0)
    # the preset's algorithm at L = 4 and 5 is expert iteration (its last third averaged), which a sweep
    # does not run: the preset's own teacher, unaveraged, at every level
    assert (by_side.algo, by_side.teacher_average) == ("teacher", 0)
    assert TrainConfig(out="o", size=5).algo == TrainConfig(out="o", size=4).algo == "expert-iteration"
    warm = SweepConfig(out="o", train_steps=5000, max_minutes=2.5, demonstrations=300, exploration_initial_eps=0.1)
    assert {k: warm.train_settings()[k] for k in ("max_minutes", "demonstrations", "exploration_initial_eps")} == {
        "max_minutes": 2.5, "demonstrations": 300, "exploration_initial_eps": 0.1}
    assert {"--train-minutes 2.5", "--demonstrations 300", "--initial-eps 0.1"} <= {
        " ".join(pair) for pair in zip(command_line(warm).split(), command_line(warm).split()[1:])}
    TrainConfig(out="o", size=3, **settings)  # they are TrainConfig's keyword arguments
    assert command_line(config).startswith("atlatl sweep --out o --levels 3,4,5,6,7,8,9,10,11,12 --models ")
    assert "--train-steps 5000" in command_line(config) and "--resume-training" not in command_line(config)


def test_the_report_says_how_the_models_were_trained(tmp_path):
    from atlatl_marl.sweep import SweepConfig
    from atlatl_marl.sweep.report import _training_description

    paper = _training_description(SweepConfig(out=str(tmp_path), preset="paper", train_steps=20000), [])
    assert paper.startswith("- trained models: dqn (paper preset), small network, 20,000 steps each, learning starts 2,000")
    assert paper.endswith("the paper's other hyperparameters")
    warm = _training_description(SweepConfig(out=str(tmp_path), train_steps=10**6, max_minutes=10, demonstrations=20000,
                                             exploration_initial_eps=0.1), [{"steps": 127_424}, {"steps": 1_000_000}])
    assert "masked-dqn (lockstep preset)" in warm and "or 10 minutes, whichever came first" in warm
    assert "warm-started from 20,000 of Pass-Agg's decisions (`--imitation ranking`" in warm
    assert "first epsilon 0.1" in warm and "the preset's other settings" in warm
    assert warm.endswith("steps reached: 127,424 to 1,000,000") and "steps reached" not in paper
    assert "-step returns" not in warm
    assert ", 3-step returns;" in _training_description(SweepConfig(out=str(tmp_path), train_steps=1000, n_step=3), [])
    search = _training_description(SweepConfig(out=str(tmp_path), preset="search", train_steps=0, levels=(3, 4, 5, 6)), [])
    assert ("learned from a teacher first with the soft loss (`flat-mc:rollouts=32`, 96,000 labels in 6 rounds a "
            "model at L = 3; `flat-mc:rollouts=32`, 480,000 labels in 30 rounds a model at L = 4, 5; "
            "`flat-mc:rollouts=8`, 840,000 labels in 12 rounds a model at L = 6), 0 DQN steps after;") in search
    mine = _training_description(SweepConfig(out=str(tmp_path), preset="search", train_steps=0, levels=(3, 7),
                                             teacher="mcts:rollouts=30", teacher_labels=1000, teacher_rounds=2), [])
    assert "soft loss (`mcts:rollouts=30`, 1,000 labels in 2 rounds a model), 0 DQN" in mine
    assert "learned from" not in warm and "learning starts" not in search and "mean of" not in search
    averaged = _training_description(SweepConfig(out=str(tmp_path), preset="search", train_steps=0, levels=(4, 5),
                                                 teacher_average=10), [])
    assert "30 rounds a model), each model the mean of its last 10 rounds' weights, 0 DQN steps after" in averaged


# --- one mixed-size local model, and models another sweep trained -----------------------------------

def test_local_mixed_is_one_training_cell_for_its_levels():
    from atlatl_marl.sweep import SweepConfig, model_dir, train_cells
    from atlatl_marl.sweep.run import train_config

    config = _sweep_options(["--out", "o", "--levels", "3-12", "--local-mixed", "6-12", "--preset", "search",
                             "--train-steps", "0"])
    assert config.local_mixed == (6, 7, 8, 9, 10, 11, 12)
    assert train_cells(config)[:4] == [("local", 3), ("local", 4), ("local", 5), ("local", 9)]
    assert [cell for cell in train_cells(config) if cell[0] == "global"] == [("global", lv) for lv in range(3, 13)]
    assert {model_dir(config, "local", lv) for lv in range(6, 13)} == {os.path.join("o", "models", "local-L6-12")}
    assert model_dir(config, "local", 5) == os.path.join("o", "models", "local-L5")
    assert model_dir(config, "global", 7) == os.path.join("o", "models", "global-L7")
    mixed = train_config(config, "local", 12)  # any of its levels names the one cell
    assert (mixed.sizes, mixed.size, mixed.seed, mixed.obs) == ((6, 7, 8, 9, 10, 11, 12), 9, 9000, "local")
    assert (mixed.teacher, mixed.teacher_labels, mixed.teacher_rounds) == ("flat-mc:rollouts=8", 840_000, 12)
    assert train_config(config, "local", 4).sizes is None
    odd = SweepConfig(out="o", levels=(3, 5, 8, 10), local_mixed=(5, 8, 10))
    assert model_dir(odd, "local", 8) == os.path.join("o", "models", "local-L5_8_10")
    from atlatl_marl.sweep.report import _training_description

    assert "- local at L = 5, 8, 10: one model" in _training_description(odd, [])
    assert "`atlatl train --size 8 --mixed-sizes 5,8,10`" in _training_description(odd, [])


@pytest.mark.parametrize("kwargs, message", [
    (dict(local_mixed=(6,)), "two or more of the levels"),
    (dict(levels=(3, 4, 5), local_mixed=(5, 6)), "two or more of the levels"),
    (dict(models=("global", "random"), local_mixed=(3, 4)), "needs the local model"),
    (dict(models=("local", "random"), models_from=("global=elsewhere",)), "not among --models local,random"),
    (dict(local_mixed=(3, 4), models_from=("local=elsewhere",)), "cannot also come from --models-from"),
])
def test_bad_mixed_or_borrowed_models_are_refused(kwargs, message):
    from atlatl_marl.errors import UsageError
    from atlatl_marl.sweep import SweepConfig

    with pytest.raises(UsageError, match=message):
        SweepConfig(out="o", **kwargs)


@pytest.mark.parametrize("text", ["global", "global=", "random=runs/x", "local-shared=runs/x", ","])
def test_models_from_needs_a_trained_model_and_a_folder(text):
    from atlatl_marl.sweep.config import parse_models_from

    with pytest.raises(ValueError, match="MODEL=DIR"):
        parse_models_from(text)


def test_borrowed_models_are_not_trained_and_must_all_be_there(tmp_path):
    from atlatl_marl.errors import UsageError
    from atlatl_marl.sweep import SweepConfig, model_dir, train_cells
    from atlatl_marl.sweep.run import check_borrowed, check_cells

    earlier = tmp_path / "earlier"
    config = _sweep_options(["--out", str(tmp_path / "new"), "--levels", "3,4", "--models-from", f"global={earlier}"])
    assert config.borrowed() == {"global": str(earlier)}
    assert train_cells(config) == [("local", 3), ("local", 4)]
    assert model_dir(config, "global", 4) == os.path.join(str(earlier), "models", "global-L4")
    with pytest.raises(UsageError, match="no sweep.json there"):
        check_borrowed(config)
    (earlier / "models" / "global-L3").mkdir(parents=True)
    (earlier / "models" / "global-L3" / "model.pt").write_bytes(b"x")
    (earlier / "sweep.json").write_text("{}")
    with pytest.raises(UsageError, match="no trained global model at L = 4"):
        check_borrowed(config)
    (earlier / "models" / "global-L4").mkdir()
    (earlier / "models" / "global-L4" / "model.pt").write_bytes(b"x")
    check_borrowed(config)
    (earlier / "models" / "global-L4" / "run.json").write_text('{"steps": 1}')  # other settings: not this sweep's
    check_cells(config, force=True)  # nothing of the other sweep is removed
    assert (earlier / "models" / "global-L4" / "run.json").exists()
    assert SweepConfig(out="o").borrowed() == {}


@pytest.mark.slow
def test_a_sweep_evaluates_borrowed_models_and_one_mixed_model(straight, tmp_path):
    """The tiny sweep's local models lent to a second sweep, which trains nothing and scores them
    as the first did; a third sweep trains one local model on both levels."""
    import hashlib
    import json

    out_a, _ = straight
    out_b = tmp_path / "borrowing"
    proc = _sweep(out_b, "--models-from", f"local={out_a}")
    assert proc.returncode == 0, proc.stderr
    assert not os.path.exists(out_b / "models")  # nothing trained here
    a, b = _scores(out_a), _scores(out_b)
    assert a.keys() == b.keys() and all(np.array_equal(a[name], b[name]) for name in a)
    with np.load(out_b / "scores" / "local-L4.npz") as data:
        meta = json.loads(str(data["meta"]))
    lent = open(os.path.join(out_a, "models", "local-L4", "model.pt"), "rb").read()
    assert meta["model_sha256"] == hashlib.sha256(lent).hexdigest()
    report = open(out_b / "report.md").read()
    assert f"- local: the models of the sweep in `{out_a}`, evaluated here, not trained" in report
    assert "that sweep ran `atlatl sweep --out" in report and "--train-steps 200" in report

    out_c = tmp_path / "mixed"
    proc = _sweep(out_c, "--local-mixed", "3,4")
    assert proc.returncode == 0, proc.stderr
    assert sorted(os.listdir(out_c / "models")) == ["local-L3-4"]
    with open(out_c / "models" / "local-L3-4" / "model.json") as f:
        assert json.load(f)["mixed_sizes"] == [3, 4]
    assert len(_scores(out_c)) == 6
    assert "- local at L = 3-4: one model trained on all these sizes at once" in open(out_c / "report.md").read()


@pytest.mark.parametrize("argv", [["--preset", "search", "--train-steps", "0"], ["--train-steps", "300"],
                                  ["--preset", "search", "--train-steps", "0", "--local-mixed", "3,4"]])
def test_a_training_cell_made_with_these_settings_is_this_sweeps(tmp_path, argv):
    """Its run.json as training writes it reads back as the same cell (with --train-steps 0 the
    buffer's cap made every search cell look foreign, so a resumed sweep refused them)."""
    import json
    from dataclasses import asdict

    from atlatl_marl.sweep import train_cells
    from atlatl_marl.sweep.run import stale_train_cell, train_config

    config = _sweep_options(["--out", str(tmp_path), "--levels", "3,4", *argv])
    for model, level in train_cells(config):
        folder = tmp_path / "models" / os.path.basename(train_config(config, model, level).out)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "run.json").write_text(json.dumps(asdict(train_config(config, model, level))))
        assert stale_train_cell(config, model, level) == [], (model, level)
    other = _sweep_options(["--out", str(tmp_path), "--levels", "3,4", *argv, "--seed", "1"])
    assert any(stale_train_cell(other, m, lv) for m, lv in train_cells(other))


@pytest.mark.slow
def test_cells_learning_from_a_teacher_run_two_at_a_time(tmp_path):
    """--workers 2 with cells that start collection workers of their own (the pool's processes
    were daemonic, and a daemonic process may have no children: every such cell failed)."""
    out = tmp_path / "two"
    cmd = [sys.executable, "-m", "atlatl_marl", "sweep", "--out", str(out), "--levels", "3,4", "--models", "local",
           "--preset", "search", "--train-steps", "0", "--teacher", "flat-mc:rollouts=2", "--teacher-labels", "300",
           "--teacher-rounds", "1", "--teacher-updates", "10", "--teacher-workers", "1", "--workers", "2",
           "--eval-games", "10", "--no-progress"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=REPO), timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import json

    for level in (3, 4):
        with open(out / "models" / f"local-L{level}" / "model.json") as f:
            teacher = json.load(f)["teacher"]
        assert (teacher["labels"], teacher["workers"]) == (300, 1), teacher
    assert len(_scores(out)) == 2


def test_leaving_local_cells_early_ends_the_running_ones():
    """Closing the cells' generator (an error, Ctrl-C) ends a running cell rather than waiting
    the ten minutes it would take."""
    import threading

    from atlatl_marl.sweep.backends import run_tasks

    cells = run_tasks(time.sleep, [0, 600], workers=2)
    assert next(cells) is None
    closing = threading.Thread(target=cells.close)
    closing.start()
    closing.join(timeout=120)
    assert not closing.is_alive()
