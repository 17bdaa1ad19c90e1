"""The committed models by name (``model:best-L5``) and in a list (``atlatl models``)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from atlatl_marl import cli
from atlatl_marl.errors import UsageError
from atlatl_marl.play import ScenarioSource
from atlatl_marl.play.batched import pit_batched
from conftest import REPO

pytest.importorskip("torch")


def _best():
    with open(os.path.join(REPO, "docs", "results", "best.json"), encoding="utf-8") as f:
        return json.load(f)["levels"]


def test_a_named_model_resolves_to_best_json_and_plays_as_its_file():
    from atlatl_marl.learn.zoo import resolve_model_name

    path = _best()["3"]["student"]["model"]
    assert os.path.samefile(resolve_model_name("best-L3"), os.path.join(REPO, path))
    named = pit_batched("model:best-L3", "pass-agg", ScenarioSource(size=3), games=30, seed=2026)
    direct = pit_batched(f"model:{os.path.join(REPO, path)}", "pass-agg", ScenarioSource(size=3), games=30, seed=2026)
    assert np.array_equal(named.scores, direct.scores) and named.blue == "model:best-L3"


def test_an_unknown_name_is_one_line_and_a_file_of_that_name_wins(tmp_path, monkeypatch):
    from atlatl_marl.learn.zoo import resolve_model_name

    with pytest.raises(UsageError, match="names no model for that level; named: best-L3") as caught:
        resolve_model_name("best-L31")
    assert "\n" not in str(caught.value)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "best-L5").write_text("")
    assert resolve_model_name("best-L5") == "best-L5"  # a file by that name is played as a file


def test_the_rebuilt_training_command_of_each_best_model_is_best_json_s():
    """best.json's commands are rebuilt from each run's run.json against its preset: the README's
    table of commands shows what actually ran."""
    from atlatl_marl.learn.zoo import training_command

    for level, entry in _best().items():
        assert training_command(os.path.dirname(entry["student"]["model"])) == entry["student"]["train"], level


def test_atlatl_models_lists_every_committed_model_with_what_it_is(capsys):
    assert cli.main(["models", "--json"]) == 0
    models = json.loads(capsys.readouterr().out)
    with open(os.path.join(REPO, "docs", "results", "MODELS.sha256"), encoding="utf-8") as f:
        manifest = [line.split("  ", 1)[1].strip() for line in f if line.strip()]
    assert [m["path"] for m in models] == manifest
    by_path = {m["path"]: m for m in models}
    for level, entry in _best().items():
        m = by_path[entry["student"]["model"]]
        assert f"best-L{level}" in m["names"] and m["obs"] and m["side"] == "blue" and int(level) in m["sizes"]
        assert any(e["file"] == entry["student"]["eval"] and round(e["mean"], 1) == entry["student"]["score"]
                   for e in m["evaluations"])
    # what trained each: the algorithm its model.json names, with the teacher it learned from
    for m in models:
        meta_file = os.path.join(REPO, os.path.dirname(m["path"]), "model.json")
        if os.path.basename(m["path"]) == "model.pt" and os.path.exists(meta_file):
            meta = json.load(open(meta_file, encoding="utf-8"))
            algo = meta.get("algo")
            if algo == "expert-iteration":
                assert m["algo"].startswith("expert iteration (flat-mc"), m
                target = meta["teacher"].get("value_target") or "search"
                assert m["algo"].endswith(f"fitted to the {target} target)"), m
                # guided or not as the run was: model.json says so, or (files from before it
                # did) its run.json; every committed expert-iteration model had guided rounds
                run = json.load(open(os.path.join(REPO, os.path.dirname(m["path"]), "run.json"), encoding="utf-8"))
                assert (run.get("guided_from_round") or 3) <= meta["teacher"]["rounds"], m
                assert f"then its own az search ({run['guided_search']})" in m["algo"], m
            elif algo == "teacher":
                assert m["algo"].startswith("teacher (flat-mc"), m
    assert cli.main(["models", "--best"]) == 0
    text = capsys.readouterr().out
    assert "model:best-L5" in text and "made by: atlatl train --size 5" in text
