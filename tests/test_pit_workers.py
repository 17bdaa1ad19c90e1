"""``atlatl pit --workers K`` with a trained model: K processes, the same games and scores."""

from __future__ import annotations

import os

import numpy as np
import pytest

from atlatl_marl import cli
from atlatl_marl.engine.source import ScenarioSource
from atlatl_marl.play.batched import pit_batched
from conftest import REPO

pytest.importorskip("torch")

MODEL = os.path.join(REPO, "docs", "models", "dqn-local-small-L3.pt")


@pytest.mark.slow
def test_a_model_plays_in_several_processes_with_the_same_scores():
    source = ScenarioSource(size=3)
    alone = pit_batched(f"model:{MODEL}", "pass-agg", source, games=40, seed=3, batch=8)
    spread = pit_batched(f"model:{MODEL}", "pass-agg", source, games=40, seed=3, batch=8, workers=2)
    assert spread.workers == 2 and alone.workers == 1
    assert np.array_equal(alone.scores, spread.scores) and alone.decisions == spread.decisions
    red = pit_batched("random", f"model:{MODEL}", source, games=9, seed=4, batch=4, workers=3)
    assert np.array_equal(red.scores, pit_batched("random", f"model:{MODEL}", source, games=9, seed=4).scores)


@pytest.mark.slow
def test_atlatl_pit_says_how_many_processes_played_a_model(capsys):
    assert cli.main(["pit", "--blue", f"model:{MODEL}", "--red", "pass-agg", "--size", "3", "--games", "12",
                     "--workers", "2", "--no-progress"]) == 0
    assert "on 2 worker(s)" in capsys.readouterr().out


def test_built_policies_cannot_be_spread_over_processes():
    from policies import make_policy

    with pytest.raises(ValueError, match="names"):
        pit_batched(make_policy("pass-agg"), "random", ScenarioSource(size=3), games=4, workers=2)
