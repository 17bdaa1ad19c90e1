"""Expert iteration: the network's own search labels the rounds after the first, the value head's
targets are what the docs say, a killed run resumes after its last round, and the settings that
cannot work are one line."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from atlatl_marl.learn import expert_iteration
from atlatl_marl.learn.config import TrainConfig
from atlatl_marl.learn.model_file import build_network, inference_state_dict, load_model, model_config
from atlatl_marl.learn.teacher import (SELF_GUIDED, Fitter, Labels, LabelTask, label_games, value_scale_of,
                                       value_targets)
from atlatl_marl.learn.train import build_model, make_training_env, train
from atlatl_marl.settings import SettingError
from conftest import load_script

ENV = dict(size=3, learner="blue", opponent="pass-agg", observation="local", reward="paper", interface="paper")
QUICK = dict(preset="search", algo="expert-iteration", size=3, teacher="flat-mc:rollouts=2", teacher_labels=180,
             teacher_rounds=3, teacher_updates=10, teacher_workers=0, eval_games=6, progress=False,
             tensorboard=False, threads=1, guided_search="sims=4,rollouts=1", value_target="search")
# (search: 60 labels a chunk end few of their games, so the outcome and mean targets, L = 3's
# preset, would leave these tiny runs' heads with almost nothing to fit.)


def test_the_value_targets_are_the_best_value_less_the_score_so_far():
    values = np.array([[10.0, 30.0, np.nan], [np.nan] * 3, [-5.0, -7.0, -6.0]], np.float32)
    scores = np.array([4.0, 1.0, -2.0], np.float32)
    targets = value_targets(values, scores)
    np.testing.assert_allclose(targets[[0, 2]], [26.0, -3.0])
    assert np.isnan(targets[1])  # no values: no target
    finals = np.array([50.0, 9.0, np.nan], np.float32)
    labels = Labels(np.zeros((3, 1), np.float16), np.ones((3, 3), bool), np.zeros(3, np.int64), values, scores, finals)
    np.testing.assert_array_equal(labels.value_targets(), targets)
    assert value_scale_of(labels) == pytest.approx(np.std([26.0, -3.0]))
    # the outcome: the final score less the score so far, none where the game had not ended
    outcome = labels.value_targets("outcome")
    np.testing.assert_allclose(outcome[:2], [46.0, 8.0])
    assert np.isnan(outcome[2])
    assert value_scale_of(labels, "outcome") == pytest.approx(np.std([46.0, 8.0]))
    mean = labels.value_targets("mean")  # both needed: row 1 has no values, row 2 no outcome
    np.testing.assert_allclose(mean[0], (30.0 + 50.0) / 2 - 4.0)
    assert np.isnan(mean[1:]).all()
    with pytest.raises(ValueError, match="value target"):
        labels.value_targets("final")


def test_the_labels_keep_their_games_final_score(monkeypatch):
    """A label's final is the score its game ended with, from the learner's side: one game at a
    time, the first game's labels all carry the final score of that game re-played alone with
    the same teacher, and the labels of the game still going when the chunk ended have none."""
    from atlatl_marl.envs.single_agent import SingleAgentEnv
    from atlatl_marl.learn import teacher as teacher_module
    from policies import make_policy

    monkeypatch.setattr(teacher_module, "GAMES_AT_ONCE", 1)
    for learner in ("blue", "red"):
        env_kwargs = {**ENV, "learner": learner}
        labels = label_games(LabelTask(env_kwargs, "flat-mc:rollouts=2", 150, 7, None, None))
        env, teacher = SingleAgentEnv(**env_kwargs), make_policy("flat-mc:rollouts=2", seed=7)
        _, info = env.reset(seed=7)
        teacher.reset(7)
        labelled, done = 0, False
        while not done:
            mask = info["action_mask"]
            if mask.sum() == 1:
                action = int(np.argmax(mask))
            else:
                action, labelled = int(teacher.act(env.game_state)), labelled + 1
            _, _, done, _, info = env.step(action)
        assert 0 < labelled < labels.rows
        np.testing.assert_array_equal(labels.finals[:labelled], np.float32(info["final_score"]))
        assert np.isnan(labels.finals[-1])  # the last game was cut by the chunk's end
        outcome = labels.value_targets("outcome")
        np.testing.assert_allclose(outcome[:labelled], info["final_score"] - labels.scores[:labelled])


def test_the_labels_keep_the_score_so_far_from_the_learners_side():
    """Each label's score is the learner's score at the decision: re-played from the same seeds,
    the teacher's decisions reach the same scores."""
    for learner in ("blue", "red"):
        env = {**ENV, "learner": learner}
        labels = label_games(LabelTask(env, "flat-mc:rollouts=2", 200, 7, None, None))
        assert labels.scores.dtype == np.float32 and np.isfinite(labels.scores).all()
        assert (labels.scores != 0).any()  # games go on past their first shots
        # the best value is a final score from the same side: what is left to add is bounded by the game
        targets = labels.value_targets()
        assert np.isfinite(targets).all() and np.abs(targets).max() < 5000


def _small_net(value: bool):
    config = {"algo": "expert-iteration", "observation": "local", "obs_shape": [18, 7, 7], "frame_stack": 1,
              "n_actions": 7, "net": "small", "net_arch": [16], "activation": "relu",
              "extractor_kwargs": {"channels": 8, "layers": 1, "features_dim": 32}, "masked": True,
              "interface": "paper"}
    if value:
        config["value_head"] = {"hidden": [16], "scale": 50.0}
    torch.manual_seed(0)
    return build_network(config).eval(), config


def test_a_guided_round_labels_with_the_networks_own_search_and_its_completed_values():
    net, config = _small_net(value=False)
    weights = {k: v.numpy() for k, v in net.state_dict().items()}
    task = LabelTask(ENV, SELF_GUIDED + "sims=6,rollouts=1", 60, 3, config, weights)
    labels = label_games(task)
    assert labels.rows == 60
    legal = labels.masks
    # every legal action has a value (a visited one's mean, else the root's), every illegal none
    assert np.isfinite(labels.values[legal]).all() and np.isnan(labels.values[~legal]).all()
    assert legal[np.arange(60), labels.actions].all()
    again = label_games(task)  # the searches are seeded by the task and the positions
    np.testing.assert_array_equal(labels.actions, again.actions)
    np.testing.assert_array_equal(labels.values, again.values)


def test_a_guided_round_can_value_its_leaves_by_the_value_head_alone():
    net, config = _small_net(value=True)
    weights = {k: v.numpy() for k, v in net.state_dict().items()}
    labels = label_games(LabelTask(ENV, SELF_GUIDED + "sims=5,rollouts=0", 40, 3, config, weights))
    assert labels.rows == 40 and np.isfinite(labels.values[labels.masks]).all()


@pytest.mark.parametrize("target", ["search", "outcome"])
def test_the_fit_moves_the_value_head_onto_its_targets(target):
    config = TrainConfig(out=None, **{**QUICK, "value_weight": 1.0, "value_target": target})
    env = make_training_env(config, 0)
    model = build_model(config, env, "cpu")
    q_net = model.q_net
    labels = label_games(LabelTask(ENV, "flat-mc:rollouts=2", 300, 11, None, None))
    fitter = Fitter(q_net, "cpu", 0, "soft")
    targets = labels.value_targets(target)
    known = np.isfinite(targets)

    def value_error():
        obs = torch.as_tensor(labels.observations[known]).float()
        with torch.no_grad():
            v = q_net.v_net(q_net.extract_features(obs, q_net.features_extractor)).squeeze(-1).numpy()
        return float(np.mean((v * q_net.value_scale - targets[known]) ** 2))

    fitter.fit(labels, 1)
    before = value_error()
    fitter.fit(labels, 300)
    assert value_error() < 0.7 * before
    assert q_net.value_scale == pytest.approx(value_scale_of(labels, target))
    env.close()


def test_an_expert_iteration_run_guides_its_later_rounds_and_writes_a_policy_value_model(tmp_path):
    import atlatl_marl.learn.teacher as teacher_module

    teachers = []
    real = teacher_module.round_tasks

    def recorded(*args, **kwargs):
        tasks = real(*args, **kwargs)
        teachers.append(tasks[0].teacher)
        return tasks

    teacher_module.round_tasks = recorded
    try:
        result = train(TrainConfig(out=str(tmp_path / "run"), **QUICK))
    finally:
        teacher_module.round_tasks = real
    # round 2 is collected while round 1 fits: the first network guides round 3
    assert teachers == ["flat-mc:rollouts=2", "flat-mc:rollouts=2", SELF_GUIDED + "sims=4,rollouts=1"]
    meta = result.metadata
    assert meta["algo"] == "expert-iteration" and meta["teacher"]["rounds"] == 3
    net, config = load_model(tmp_path / "run" / "model.pt")
    head = config["value_head"]
    assert head["hidden"] == list(expert_iteration.VALUE_HIDDEN) and head["scale"] > 1.0
    # the model plays greedily as any model does, and guides an az search by its value head alone
    from policies import make_policy
    from atlatl_marl.play import ScenarioSource, pit

    path = str(tmp_path / "run" / "model.pt")
    assert pit(f"model:{path}", "pass-agg", ScenarioSource.of(size=3), 2, seed=1, progress=False).mean is not None
    state = _first_state()
    assert state.legal_action_mask()[make_policy(f"az:model={path},sims=3").act(state)]


def test_keep_rounds_keeps_each_rounds_own_network_and_a_run_without_it_none(tmp_path):
    from atlatl_marl.learn.teacher import round_model_path

    kept = train(TrainConfig(out=str(tmp_path / "kept"), **{**QUICK, "keep_rounds": True})).metadata
    plain = train(TrainConfig(out=str(tmp_path / "plain"), **QUICK)).metadata
    assert not (tmp_path / "plain" / "rounds").exists()
    assert sorted(p.name for p in (tmp_path / "kept" / "rounds").iterdir()) == ["round-01.pt", "round-02.pt",
                                                                             "round-03.pt"]
    # the setting is of the invocation: the run and its figures are those of the run without it
    def scores(meta):
        return [(e["round"], e["mean"]) for e in meta["evaluations"]]

    assert kept["teacher"]["labels"] == plain["teacher"]["labels"] and scores(kept) == scores(plain)
    rounds = [load_model(round_model_path(str(tmp_path / "kept"), r)) for r in (1, 2, 3)]
    final, _ = load_model(tmp_path / "kept" / "model.pt")  # no averaging here: the last round's own network
    last = rounds[-1][0].state_dict()
    assert all(torch.equal(v, last[k]) for k, v in final.state_dict().items())
    first = rounds[0][0].state_dict()
    assert any(not torch.equal(v, last[k]) for k, v in first.items())  # each round's own, not one copied


def test_the_curve_by_round_scores_each_kept_round_on_the_same_games_and_resumes(tmp_path, capsys):
    import json

    bench = load_script("benchmarks", "bench_rounds")
    train(TrainConfig(out=str(tmp_path / "run"), **{**QUICK, "keep_rounds": True}))
    out = tmp_path / "rounds.json"
    args = [str(tmp_path / "run"), "--games", "4", "--every", "2", "--json", str(out)]
    assert bench.main(args) == 0
    rows = json.loads(out.read_text())["rows"]
    # the teacher and Pass-Agg once, then round 2 and the last (3), then the final model
    assert [(r["kind"], r["round"]) for r in rows] == [
        ("teacher", None), ("pass-agg", None), ("student", 2), ("search", 2), ("student", 3), ("search", 3),
        ("student", "final"), ("search", "final")]
    assert rows[0]["spec"] == "flat-mc:rollouts=2" and rows[3]["spec"].endswith(",sims=4,rollouts=1")
    assert all(len(r["scores"]) == 4 for r in rows)
    # no averaging: the final model is the last round's network, so it plays the same games alike
    assert rows[4]["scores"] == rows[6]["scores"]
    capsys.readouterr()
    assert bench.main(args) == 0  # a rerun keeps what the file holds and measures nothing again
    assert "[1/" not in capsys.readouterr().out and json.loads(out.read_text())["rows"] == rows
    with pytest.raises(SystemExit):
        bench.main([str(tmp_path / "run"), "--games", "5", "--json", str(out)])  # other games: refused


def test_the_curve_by_round_scores_a_mixed_size_run_on_the_size_it_is_given(tmp_path):
    import json

    bench = load_script("benchmarks", "bench_rounds")
    run = tmp_path / "run"
    train(TrainConfig(out=str(run), **{**QUICK, "sizes": (3, 4), "teacher_rounds": 2, "keep_rounds": True}))
    out = tmp_path / "rounds.json"
    for missing_or_foreign in ([], ["--size", "5"]):
        with pytest.raises(SystemExit):  # which size to score must be said, and be one the run trained on
            bench.main([str(run), "--games", "3", "--json", str(out), *missing_or_foreign])
    assert not out.exists()
    assert bench.main([str(run), "--games", "3", "--every", "2", "--size", "4", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["size"] == 4 and [r["kind"] for r in figures["rows"]][:2] == ["teacher", "pass-agg"]
    # its rows are played on L = 4's games, not on the run's own --size (3)
    from bench_guided import one_way
    from atlatl_marl.engine.source import ScenarioSource
    pass_agg = {size: one_way("pass-agg", "pass-agg", ScenarioSource.of(size=size), 3, 2026, 256)["scores"]
                for size in (3, 4)}
    assert pass_agg[3] != pass_agg[4] and figures["rows"][1]["scores"] == pass_agg[4]


def test_the_label_regret_benchmark_agrees_with_the_fits_own_regret(tmp_path, capsys):
    """benchmarks/label_regret.py's mean regret of a model on a run's newest labels is the one the
    fit reports for the same network and labels (Fitter.regret), and its shares add up."""
    import re

    bench = load_script("benchmarks", "label_regret")
    run = tmp_path / "run"
    train(TrainConfig(out=str(run), **QUICK))
    model = str(run / "model.pt")
    assert bench.main([str(run), model, "--chunks", "2"]) == 0
    out = capsys.readouterr().out
    printed = float(re.search(r"mean regret ([\d.]+) points", out).group(1))
    net, _ = load_model(model)
    labels = bench.newest_labels(str(run), 2)
    assert printed == pytest.approx(Fitter(net, "cpu", 0, "soft").regret(labels), abs=0.006)
    phases = [float(share) for share in re.findall(r"phases complete .*?([\d.]+)% of the regret", out)]
    assert phases and sum(phases) == pytest.approx(100.0, abs=0.1 * len(phases))
    with pytest.raises(SystemExit):
        bench.main([str(tmp_path), model])  # a folder without label chunks: one line


def _checkpoint_tensors(out):
    import json

    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    return torch.load(out / "checkpoints" / latest["checkpoint"], weights_only=True)["tensors"]


def _first_state():
    from atlatl_marl.engine.game import Game
    from atlatl_marl.engine.scenario import generate

    return Game(generate(3, 0)).new_initial_state()


def test_a_killed_expert_iteration_run_resumes_after_its_last_round(tmp_path, monkeypatch):
    import atlatl_marl.learn.teacher as teacher_module

    from test_teacher import kill_in_a_fit

    config = TrainConfig(out=str(tmp_path / "run"), **QUICK)
    kill_in_a_fit(monkeypatch, config)
    submitted, fits = [], []
    real_submit, real_fit = teacher_module.Collector.submit, teacher_module.Fitter.fit
    monkeypatch.setattr(teacher_module.Collector, "submit",
                        lambda self, tasks: submitted.append(tasks[0].teacher) or real_submit(self, tasks))
    monkeypatch.setattr(teacher_module.Fitter, "fit",
                        lambda self, pool, *a, **k: fits.append((pool.rows, self.spread)) or real_fit(self, pool, *a, **k))
    saved_spread = _checkpoint_tensors(tmp_path / "run")[teacher_module.VALUE_SPREAD_TENSORS]["spread"]
    meta = train(config, resume=True).metadata
    assert meta["resumes"] == 1 and [e["round"] for e in meta["evaluations"]] == [1, 2, 3]
    assert submitted == [SELF_GUIDED + "sims=4,rollouts=1"]  # only the third round, by the network's own search
    assert meta["teacher"]["labels"] == 180
    # the resumed round fits on the whole pool (its own labels and the two rounds' before them),
    # in the loss's unit of the first fit
    assert fits == [(180, pytest.approx(float(saved_spread)))]
    # the value head's unit came back from the checkpoint, not from the resumed round's labels
    _, saved = load_model(tmp_path / "run" / "model.pt")
    assert saved["value_head"]["scale"] > 1.0


@pytest.mark.parametrize("settings, says", [
    ({"guided_search": "sims=0"}, "sims"),
    ({"guided_search": "model=x"}, "model"),
    ({"guided_search": "rollouts=0,mix=0.5"}, "mix > 0"),
    ({"guided_search": "rollouts=0", "value_weight": 0.0}, "value head"),
    ({"steps": 100}, "rounds only"),
])
def test_expert_iteration_settings_that_cannot_work_are_one_line(settings, says):
    with pytest.raises(SettingError, match=says):
        TrainConfig(out=None, **{**QUICK, **settings})


def test_model_config_of_a_policy_value_network_round_trips(tmp_path):
    config = TrainConfig(out=None, **QUICK)
    env = make_training_env(config, 0)
    model = build_model(config, env, "cpu")
    cfg = model_config(config, model)
    assert cfg["value_head"] == {"hidden": list(expert_iteration.VALUE_HIDDEN), "scale": 1.0}
    net = build_network(cfg)
    net.load_state_dict(inference_state_dict(model))
    assert net.v_net is not None
    env.close()


def test_the_summary_names_the_algorithm_and_its_search():
    meta = {"net": "small", "obs": "local", "steps": 0,
            "teacher": {"teacher": "flat-mc:rollouts=32", "labels": 10, "labels_per_second": 1.0, "rounds": 3,
                        "updates": 30, "guided_search": "sims=4,rollouts=1"}}
    (line,) = expert_iteration.summary(meta)
    assert line.startswith("trained expert-iteration (small net, local obs), its own az search (sims=4,rollouts=1) "
                           "after learning from flat-mc:rollouts=32")


@pytest.mark.parametrize("guided_from, expected", [
    (3, ["flat-mc:rollouts=2", "flat-mc:rollouts=2", SELF_GUIDED + "sims=4,rollouts=1"]),
    (4, ["flat-mc:rollouts=2"] * 3),  # past the last round: every round from the teacher, the head fitted
])
def test_the_first_guided_round_is_a_setting(tmp_path, monkeypatch, guided_from, expected):
    import atlatl_marl.learn.teacher as teacher_module

    submitted = []
    real_submit = teacher_module.Collector.submit
    monkeypatch.setattr(teacher_module.Collector, "submit",
                        lambda self, tasks: submitted.append(tasks[0].teacher) or real_submit(self, tasks))
    config = TrainConfig(out=str(tmp_path / "run"), **{**QUICK, "guided_from_round": guided_from})
    assert ("own az search" in expert_iteration.describe(config)) == (guided_from == 3)
    meta = train(config).metadata
    assert submitted == expected
    assert meta["teacher"]["guided_from_round"] == guided_from
    assert (meta["teacher"]["guided_search"] is None) == (guided_from == 4)
    _, saved = load_model(tmp_path / "run" / "model.pt")
    assert saved["value_head"]["scale"] > 1.0  # the head is fitted either way


def test_the_first_guided_round_cannot_come_before_the_first_fit():
    with pytest.raises(SettingError, match="guided.from.round must be at least 3"):
        TrainConfig(out=None, **{**QUICK, "guided_from_round": 2})


def test_a_run_saved_before_value_targets_keeps_fitting_the_search_values():
    """The L = 3 preset fits the mean target now; a run.json from before ``--value-target`` fitted
    the search's values, and resumes doing so."""
    saved = TrainConfig(out="x", size=3).saved()
    assert saved["algo"] == "expert-iteration" and saved["value_target"] == "mean"
    del saved["value_target"]
    assert TrainConfig.from_dict(saved).value_target == "search"
    assert TrainConfig.from_dict({**saved, "value_target": "outcome"}).value_target == "outcome"
