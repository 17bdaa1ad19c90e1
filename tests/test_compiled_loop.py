"""The compiled whole-game loop plays exactly the games of the plain per-decision rules."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from atlatl_marl.engine import compile as _jit
from atlatl_marl.kernel_cache import prune_stale_caches
from atlatl_marl.play import ScenarioSource, game_rng, pit, play_game
from atlatl_marl.engine.scenario import load_scenario
from policies import make_policy

from conftest import REPO

PAIRS = [("pass-agg", "pass-agg"), ("random", "pass-agg"), ("random-uniform", "random")]
SOURCES = [("size", 3), ("size", 5), ("size", 8), ("scenario", "3v3-3x3c"), ("scenario", "harder")]
GAMES = 40

needs_numba = pytest.mark.skipif(not _jit.COMPILED, reason="numba is not installed: there is no compiled path")


def _source(kind, value, samples):
    if kind == "size":
        return ScenarioSource(size=value)
    return ScenarioSource(scenario=load_scenario(os.path.join(samples, value + ".scn")))


def _per_decision_scores(source, blue, red, games, seed):
    """Python policy objects asked decision by decision (no compiled game loop)."""
    scores = []
    for i in range(games):
        rng = game_rng(seed, i)
        game = source.game_for(rng)
        b, r = make_policy(blue), make_policy(red)
        b.reset(rng)
        r.reset(rng)
        scores.append(play_game(game.new_initial_state(), b, r).score)
    return np.array(scores)


@pytest.mark.slow
@needs_numba
@pytest.mark.parametrize("kind,value", SOURCES)
@pytest.mark.parametrize("blue,red", PAIRS)
def test_compiled_loop_equals_per_decision_play(samples, kind, value, blue, red):
    source = _source(kind, value, samples)
    fast = pit(blue, red, source, GAMES, seed=11, progress=False).scores
    assert np.array_equal(fast, _per_decision_scores(source, blue, red, GAMES, seed=11))


PLAIN_SCRIPT = """
import json, sys
from atlatl_marl.engine import compile as _jit
from atlatl_marl.kernel_cache import prune_stale_caches
from atlatl_marl.play import ScenarioSource, pit
from atlatl_marl.engine.scenario import load_scenario
assert not _jit.COMPILED
kind, value, blue, red, games = sys.argv[1:6]
source = ScenarioSource(size=int(value)) if kind == "size" else ScenarioSource(scenario=load_scenario(value))
print(json.dumps(pit(blue, red, source, int(games), seed=11, progress=False).scores.tolist()))
"""


@pytest.mark.slow
@needs_numba
def test_compiled_path_equals_interpreted_rules(samples):
    """The same kernels interpreted by CPython (ATLATL_NO_JIT=1) give bit-identical scores."""
    env = dict(os.environ, ATLATL_NO_JIT="1", PYTHONPATH=REPO)
    for kind, value in [("size", 4), ("size", 7), ("scenario", os.path.join(samples, "mobile-defense.scn"))]:
        for blue, red in PAIRS:
            out = subprocess.run([sys.executable, "-c", PLAIN_SCRIPT, kind, str(value), blue, red, "25"],
                                 capture_output=True, text=True, env=env, check=True).stdout
            plain = np.array(json.loads(out))
            source = ScenarioSource(size=value) if kind == "size" else ScenarioSource(scenario=load_scenario(value))
            fast = pit(blue, red, source, 25, seed=11, progress=False).scores
            assert np.array_equal(plain, fast), (kind, value, blue, red)


def test_stale_cache_folders_are_pruned(tmp_path):
    """Cache folders of earlier kernel sources go once a day old; the current and young ones stay."""
    import time

    now = time.time()
    for name, age in (("numba-old", 2 * 86400), ("numba-young", 60), ("numba-current", 3 * 86400),
                      ("unrelated", 3 * 86400)):
        (tmp_path / name).mkdir()
        os.utime(tmp_path / name, (now - age, now - age))
    prune_stale_caches(str(tmp_path), keep="numba-current")
    assert sorted(os.listdir(tmp_path)) == ["numba-current", "numba-young", "unrelated"]
