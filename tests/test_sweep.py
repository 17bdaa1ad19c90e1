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


def test_ray_backend_gives_the_same_cells(straight, tmp_path):
    """--backend ray (a local Ray instance here) computes the very same cells as local processes."""
    pytest.importorskip("ray")
    out_a, _ = straight
    out_r = tmp_path / "ray"
    proc = _sweep(out_r, "--backend", "ray")
    assert proc.returncode == 0, proc.stderr
    a, r = _scores(out_a), _scores(out_r)
    assert a.keys() == r.keys()
    for name in a:
        assert np.array_equal(a[name], r[name]), name
