"""Learning from a teacher: labels, their independence of the workers, the fit's loss, a run."""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest
import torch

from atlatl_marl.errors import UsageError
from atlatl_marl.learn.checkpoints import METADATA_FILE, Checkpointer
from atlatl_marl.learn.config import TrainConfig
from atlatl_marl.learn.model_file import inference_state_dict, model_config
from atlatl_marl.learn.teacher import (Collector, Fitter, Labels, LabelTask, average_into, averaged_rounds, label_games,
                                       label_stakes, round_learning_rate, round_tasks, stake_weights, teacher_loss,
                                       value_spread)
from atlatl_marl.learn.train import build_model, make_training_env, train
from atlatl_marl.play import ScenarioSource, pit
from conftest import child_pids

ENV = dict(size=3, learner="blue", opponent="pass-agg", observation="local", reward="paper", interface="paper")
QUICK = dict(preset="search", size=3, teacher="flat-mc:rollouts=2", teacher_labels=240, teacher_rounds=2,
             teacher_updates=10, teacher_workers=0, eval_games=6, progress=False, tensorboard=False, threads=1)


def test_the_teacher_labels_each_decision_with_a_choice_with_its_action_and_values():
    labels = label_games(LabelTask(ENV, "flat-mc:rollouts=2", 120, 5, None, None))
    assert labels.rows == 120 and labels.observations.dtype == np.float16
    assert np.all(labels.masks.sum(axis=1) > 1)  # decisions without a choice are not labelled
    assert np.all(labels.masks[np.arange(120), labels.actions])
    legal_values = np.isfinite(labels.values)
    assert np.array_equal(legal_values, labels.masks)  # flat-mc values every legal action, nothing else
    chosen = labels.values[np.arange(120), labels.actions]
    assert np.all(chosen == np.nanmax(labels.values, axis=1))  # and plays the best of them
    plain = label_games(LabelTask(ENV, "pass-agg", 50, 5, None, None))
    assert np.all(np.isnan(plain.values)) and np.all(plain.masks[np.arange(50), plain.actions])


def test_after_the_first_fit_the_learner_plays_the_labelled_games(monkeypatch):
    """The same seed, the teacher's or a network's decisions: the first position is the same,
    the games then part, and every labelled decision was played by the network's greedy choice
    (here: always skip)."""
    import atlatl_marl.learn.teacher as teacher_module

    config = TrainConfig(out="x", **QUICK)
    model = build_model(config, make_training_env(config, 0), "cpu")
    with torch.no_grad():
        last = [m for m in model.q_net.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.copy_(torch.tensor([5.0, 0, 0, 0, 0, 0, 0]))  # skip, whatever the position
    weights = {k: v.numpy() for k, v in inference_state_dict(model).items()}
    played = []
    real_greedy = teacher_module._greedy

    def greedy(net, obs, masks):
        chosen = real_greedy(net, obs, masks)
        played.extend(chosen.tolist())
        return chosen

    monkeypatch.setattr(teacher_module, "_greedy", greedy)
    teacher_played = label_games(LabelTask(ENV, "pass-agg", 60, 9, None, None))
    assert not played
    learner_played = label_games(LabelTask(ENV, "pass-agg", 60, 9, model_config(config, model), weights))
    assert played == [0] * 60  # one greedy decision per label, the network's skip
    assert np.array_equal(teacher_played.observations[0], learner_played.observations[0])
    assert not np.array_equal(teacher_played.observations, learner_played.observations)
    assert np.any(learner_played.actions != 0)  # the labels are still the teacher's


@pytest.mark.slow
def test_the_labels_are_the_same_whatever_the_worker_count():
    config = TrainConfig(out="x", **{**QUICK, "teacher_labels": 400})
    tasks = round_tasks(config, ENV, 1, 400, None, None)
    assert len(tasks) > 2 and sum(t.labels for t in tasks) == 400 and len({t.seed for t in tasks}) == len(tasks)
    alone, _ = Collector(0).submit(tasks)()
    pool = Collector(2)
    try:
        together, seconds = pool.submit(tasks)()
    finally:
        pool.close()
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(alone, together)) and seconds > 0


def test_a_deadline_cuts_a_chunk_to_the_first_of_its_labels_and_changes_nothing_else(monkeypatch):
    """A chunk past its deadline keeps the labels it has, the first of those the uncut chunk of
    the same seed gives; a chunk that ends before its deadline is the chunk without one, and the
    round's seeds do not depend on the deadline (the committed results reproduce)."""
    config = TrainConfig(out="x", **QUICK)
    assert [t.seed for t in round_tasks(config, ENV, 1, 120, None, None, time.time())] == \
        [t.seed for t in round_tasks(config, ENV, 1, 120, None, None)]
    full = label_games(LabelTask(ENV, "flat-mc:rollouts=2", 200, 5, None, None))
    far = label_games(LabelTask(ENV, "flat-mc:rollouts=2", 200, 5, None, None, time.time() + 3600))
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(full, far))
    started = time.perf_counter()
    past = label_games(LabelTask(ENV, "flat-mc:rollouts=2", 10**6, 5, None, None, time.time() - 1))
    assert past.rows == 0 and past.observations.shape[1:] == full.observations.shape[1:]
    assert past.values.shape == (0, full.values.shape[1])
    assert time.perf_counter() - started < 5  # not a million labels
    calls = []  # the check before the chunk begins, then one before each of the teacher's decisions
    monkeypatch.setattr(LabelTask, "past_deadline", lambda self: calls.append(1) or len(calls) > 51)
    cut = label_games(LabelTask(ENV, "flat-mc:rollouts=2", 200, 5, None, None, 0.0))
    assert cut.rows == 50 and all(np.array_equal(getattr(cut, f), getattr(full, f)[:50], equal_nan=True)
                                  for f in Labels._fields if f != "finals")
    # the outcomes of the games the cut stopped are unknown; the others are the uncut chunk's
    known = np.isfinite(cut.finals)
    assert np.array_equal(cut.finals[known], full.finals[:50][known]) and not known.all()


def test_mixed_sizes_share_each_round_evenly():
    config = TrainConfig(out="x", **{**QUICK, "sizes": (3, 4, 5), "teacher_labels": 900})
    tasks = round_tasks(config, ENV, 0, 900, None, None)
    per_size = {}
    for task in tasks:
        per_size[task.env_kwargs["size"]] = per_size.get(task.env_kwargs["size"], 0) + task.labels
    assert per_size == {3: 300, 4: 300, 5: 300}


def _batch(q, actions, masks, values):
    return (torch.tensor(q, dtype=torch.float32), torch.tensor(actions), torch.tensor(masks),
            torch.tensor(values, dtype=torch.float32))


NAN = float("nan")


@pytest.mark.parametrize("loss,q,expected", [
    # values: the legal outputs centred, against the values centred and over the spread (2)
    ("values", [[1.0, 3.0, 0.0]], 0.0),  # centred (-1, 1) = centred (4, 8) / 2
    ("values", [[0.0, 0.0, 0.0]], 1.0),  # each off by 1
    ("values", [[3.0, 1.0, 9.0]], 4.0),  # wrong way round by 2 each; the illegal output does not count
    ("action", [[0.0, 0.0, 0.0]], float(np.log(2))),  # two legal actions, even odds
    ("both", [[1.0, 3.0, 0.0]], float(np.log(1 + np.exp(-2.0)))),  # values exact, cross-entropy left
    # soft: the target is softmax(values / spread) over the legal actions, (e^2, e^4) / (e^2 + e^4)
    ("soft", [[0.0, 0.0, 0.0]], float(np.log(2))),  # even odds against any target
    ("soft", [[2.0, 4.0, -5.0]], float(np.log(1 + np.exp(-2.0)) + 2 / (1 + np.exp(2.0)))),  # the target's entropy
])
def test_the_fit_loss_table(loss, q, expected):
    batch = _batch(q, [1], [[True, True, False]], [[4.0, 8.0, NAN]])
    assert float(teacher_loss(*batch, loss, spread=2.0)) == pytest.approx(expected, rel=1e-5)


def test_states_without_values_are_fitted_to_the_action():
    batch = _batch([[0.0, 0.0, 0.0]], [0], [[True, True, False]], [[NAN, NAN, NAN]])
    assert float(teacher_loss(*batch, "values", spread=1.0)) == pytest.approx(np.log(2))
    assert float(teacher_loss(*batch, "both", spread=1.0)) == pytest.approx(np.log(2))
    assert float(teacher_loss(*batch, "soft", spread=1.0)) == pytest.approx(np.log(2))


@pytest.mark.parametrize("values,temperature,best", [
    ([5.0, 5.0, NAN], 1.0, None),  # a tie: the target is even, whichever action the teacher named
    ([0.0, 50.0, NAN], 0.01, 1),  # a cold softmax: all on the better action, not the named one
    ([50.0, 0.0, NAN], 0.01, 0),
])
def test_the_soft_loss_follows_the_values_not_the_named_action(values, temperature, best):
    named = 0  # the teacher's first best action, as flat-mc names it on a tie
    for q, action in (([3.0, 0.0, 9.0], 0), ([0.0, 3.0, 9.0], 1)):  # the illegal output does not count
        loss = float(teacher_loss(*_batch([q], [named], [[True, True, False]], [values]), "soft", spread=1.0,
                                  temperature=temperature))
        if best is None:
            assert loss == pytest.approx(np.log(1 + np.exp(-3.0)) + 1.5, rel=1e-5)  # half on each
        else:  # cross-entropy onto a one-hot target: low when q prefers it
            expected = np.log(1 + np.exp(-3.0)) if action == best else 3.0 + np.log(1 + np.exp(-3.0))
            assert loss == pytest.approx(expected, rel=1e-4)


@pytest.mark.parametrize("values,stakes", [
    ([10.0, 0.0, NAN], 5.0),  # the best less the legal mean
    ([5.0, 5.0, NAN], 0.0),  # a tie risks nothing
    ([9.0, 0.0, 0.0], 6.0),
    ([NAN, NAN, NAN], NAN),  # no values: no stakes
])
def test_a_labels_stakes_are_its_best_value_less_its_legal_mean(values, stakes):
    got = float(label_stakes(np.array([values], np.float32))[0])
    assert got == pytest.approx(stakes, nan_ok=True)


def test_stake_weights_average_one_and_leave_labels_without_values_at_one():
    values = np.array([[10.0, 0.0, NAN], [5.0, 5.0, NAN], [NAN, NAN, NAN], [2.0, 0.0, NAN]], np.float32)
    assert stake_weights(values).tolist() == pytest.approx([2.5, 0.0, 1.0, 0.5])  # stakes 5, 0, -, 1 over 2
    ties = np.array([[5.0, 5.0, NAN], [NAN, NAN, NAN]], np.float32)
    assert stake_weights(ties).tolist() == [1.0, 1.0]  # no stakes anywhere: the unweighted fit


def test_a_weighted_soft_loss_ignores_a_label_of_weight_zero_and_equals_the_plain_one_at_one():
    q = torch.tensor([[0.0, 0.0, 0.0], [2.0, 4.0, -5.0]], requires_grad=True)
    rest = (torch.tensor([1, 1]), torch.tensor([[True, True, False]] * 2),
            torch.tensor([[4.0, 8.0, NAN], [4.0, 8.0, NAN]]))
    plain = teacher_loss(q, *rest, "soft", spread=2.0)
    assert float(teacher_loss(q, *rest, "soft", 2.0, 1.0, torch.ones(2)).detach()) == pytest.approx(float(plain.detach()))
    weighted = teacher_loss(q, *rest, "soft", 2.0, 1.0, torch.tensor([0.0, 2.0]))
    weighted.backward()
    assert torch.all(q.grad[0] == 0) and torch.any(q.grad[1] != 0)
    assert float(weighted.detach()) == pytest.approx(float(np.log(1 + np.exp(-2.0)) + 2 / (1 + np.exp(2.0))), rel=1e-5)
    with pytest.raises(ValueError, match="soft loss"):
        teacher_loss(q, *rest, "action", 2.0, 1.0, torch.ones(2))


def test_a_stakes_weighted_run_fits_each_minibatch_with_its_weights(tmp_path, monkeypatch):
    import atlatl_marl.learn.teacher as teacher_module

    seen = []
    real = teacher_module.teacher_loss

    def records_the_weights(*args, **kwargs):
        seen.append(args[7] if len(args) > 7 else kwargs.get("weights"))
        return real(*args, **kwargs)

    monkeypatch.setattr(teacher_module, "teacher_loss", records_the_weights)
    train(TrainConfig(out=str(tmp_path / "run"), **{**QUICK, "teacher_weights": "stakes"}))
    assert len(seen) == 20 and all(w is not None and float(w.mean()) == pytest.approx(1.0, abs=1e-4) for w in seen)
    assert any(float(w.std()) > 0 for w in seen)


def test_agreement_and_regret_of_the_networks_choices():
    net = torch.nn.Linear(3, 3)
    with torch.no_grad():  # the network's outputs are the observation itself
        net.weight.copy_(torch.eye(3))
        net.bias.zero_()
    fitter = Fitter(net, "cpu", 0, "soft")
    labels = Labels(np.eye(3, dtype=np.float16), np.array([[True, True, False], [True, True, False], [True] * 3]),
                    np.array([1, 0, 2]), np.array([[4.0, 8.0, NAN], [1.0, 1.0, NAN], [NAN] * 3], np.float32),
                    np.zeros(3, np.float32), np.zeros(3, np.float32))
    # chosen: 0 (the teacher named 1, worth 4 more), 1 (a tie: no regret), 2 (no values: not counted)
    assert fitter.agreement(labels) == pytest.approx(1 / 3)
    assert fitter.regret(labels) == pytest.approx(2.0)
    assert fitter.regret(labels._replace(values=np.full((3, 3), np.nan, np.float32))) is None
    chosen = fitter.greedy(labels)  # given the choices, the same figures
    assert fitter.agreement(labels, chosen) == pytest.approx(1 / 3) and fitter.regret(labels, chosen) == pytest.approx(2.0)
    assert fitter.regret(labels, np.array([1, 1, 0])) == pytest.approx(0.0)  # the best and the tie: no regret


def test_the_value_spread_is_that_of_centred_values():
    labels = Labels(np.zeros((2, 1), np.float16), np.array([[True, True], [True, True]]), np.zeros(2, np.int64),
                    np.array([[0.0, 2.0], [10.0, 14.0]], np.float32), np.zeros(2, np.float32), np.zeros(2, np.float32))
    assert value_spread(labels) == pytest.approx(np.std([-1.0, 1.0, -2.0, 2.0]))
    assert value_spread(labels._replace(values=np.full((2, 2), np.nan, np.float32))) == 1.0


def test_a_teacher_run_writes_a_model_that_plays_and_says_what_it_does(tmp_path, capsys):
    result = train(TrainConfig(out=str(tmp_path / "run"), **{**QUICK, "tensorboard": True}))
    err = capsys.readouterr().err
    assert "atlatl train:" in err and "teacher flat-mc:rollouts=2" in err
    assert "teacher round 1/2" in err and "teacher round 2/2" in err and "score" in err
    meta = json.load(open(os.path.join(result.out, METADATA_FILE)))
    assert meta["steps"] == 0 and meta["teacher"]["rounds"] == 2 and meta["teacher"]["labels"] == 240
    assert meta["teacher"]["updates"] == 20 and meta["teacher"]["labels_per_second"] > 0
    assert [e["round"] for e in meta["evaluations"]] == [1, 2] and meta["final_evaluation"]["round"] == 2
    scores = pit("model:" + result.model_path, "pass-agg", ScenarioSource(size=3), games=4, seed=0).scores
    assert np.all(np.isfinite(scores))
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(os.path.join(result.out, "tb", "TEACHER")).Reload()
    assert [e.step for e in events.Scalars("eval/mean_score")] == [120, 240]  # labels so far, a point a round
    assert [e.value for e in events.Scalars("eval/mean_score")] == pytest.approx([e["mean"] for e in meta["evaluations"]])
    assert "regret" in err and len(events.Scalars("teacher/regret")) == 1  # from the second round's new labels


def kill_in_a_fit(monkeypatch, config, fit: int = 3) -> None:
    """Train ``config`` until its ``fit``-th fit is killed (KeyboardInterrupt), then put the fit back."""
    import atlatl_marl.learn.teacher as teacher_module

    real = teacher_module.Fitter.fit
    calls = []

    def dies_in_that_fit(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == fit:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(teacher_module.Fitter, "fit", dies_in_that_fit)
    with pytest.raises(KeyboardInterrupt):
        train(config)
    monkeypatch.setattr(teacher_module.Fitter, "fit", real)


def test_a_killed_teacher_run_resumes_after_its_last_round(tmp_path, monkeypatch):
    import atlatl_marl.learn.teacher as teacher_module

    out = str(tmp_path / "run")
    config = TrainConfig(out=out, **{**QUICK, "teacher_rounds": 3, "teacher_labels": 180})
    kill_in_a_fit(monkeypatch, config)
    checkpointer = Checkpointer(out)
    latest = os.path.join(checkpointer.dir, checkpointer.latest()["checkpoint"])
    before_kill = json.loads(torch.load(latest, weights_only=True)["extra"])  # the state two rounds saved
    submitted = []
    real_submit = teacher_module.Collector.submit
    monkeypatch.setattr(teacher_module.Collector, "submit",
                        lambda self, tasks: submitted.append(len(tasks)) or real_submit(self, tasks))
    meta = train(config, resume=True).metadata
    assert meta["resumes"] == 1 and [e["round"] for e in meta["evaluations"]] == [1, 2, 3]
    assert len(submitted) == 1  # only the third round was collected again
    assert meta["teacher"]["labels"] == 180  # and the labels count the run's earlier parts too
    # so do the minibatches and the fitting time: three rounds' fits, two of them before the kill
    assert meta["teacher"]["updates"] == 3 * config.teacher_updates
    assert meta["teacher"]["fit_seconds"] > before_kill["teacher_fit_seconds"] > 0


def test_a_round_cut_at_the_time_limit_counts_as_done_with_the_labels_it_kept(tmp_path, monkeypatch, capsys):
    """The limit comes while round 1 of 3 collects: the round is fitted on the labels it kept,
    counted with exactly those, evaluated, checkpointed, and the run stops at the limit; a resume
    goes on from round 2, and counts the labels of both parts."""
    config = TrainConfig(out=str(tmp_path / "cut"), **{**QUICK, "teacher_rounds": 3, "teacher_labels": 240})
    real = LabelTask.past_deadline
    calls = []
    monkeypatch.setattr(LabelTask, "past_deadline", lambda self: calls.append(1) or len(calls) > 31)
    meta = train(config).metadata
    kept = meta["teacher"]["labels"]
    assert 0 < kept < 80 and meta["teacher"]["rounds"] == 1 and meta["stopped_at_time_limit"]
    assert meta["teacher"]["pool"] == kept and [e["round"] for e in meta["evaluations"]] == [1]
    err = capsys.readouterr().err
    assert f"teacher round 1/3: {kept} labels, pool {kept}" in err
    assert f"cut at the --max-minutes limit with {kept} of its 80 labels" in err
    assert f"teacher: stopped at the --max-minutes limit after 1 of 3 rounds, {kept} labels in all" in err
    monkeypatch.setattr(LabelTask, "past_deadline", real)
    meta = train(config, resume=True).metadata
    assert meta["teacher"]["rounds"] == 3 and meta["teacher"]["labels"] == kept + 160
    assert [e["round"] for e in meta["evaluations"]] == [1, 2, 3] and not meta["stopped_at_time_limit"]


def test_a_round_cut_before_its_first_label_is_not_counted_and_a_resume_collects_it_whole(tmp_path, monkeypatch,
                                                                                           capsys):
    """The limit comes before round 1 has a label: nothing is fitted or counted, the checkpoint
    keeps the time spent, and a resume plays the run as if it had not been cut (the teacher
    plays round 1, with the same seeds: the same evaluations as an uncut run)."""
    uncut = train(TrainConfig(out=str(tmp_path / "uncut"), **QUICK)).metadata
    config = TrainConfig(out=str(tmp_path / "cut"), **QUICK)
    real = LabelTask.past_deadline
    monkeypatch.setattr(LabelTask, "past_deadline", lambda self: True)
    meta = train(config).metadata
    assert meta["teacher"]["rounds"] == 0 and meta["teacher"]["labels"] == 0 and meta["stopped_at_time_limit"]
    assert "teacher round 1/2: cut at the --max-minutes limit before its first label, not counted" in \
        capsys.readouterr().err
    monkeypatch.setattr(LabelTask, "past_deadline", real)
    meta = train(config, resume=True).metadata
    assert meta["resumes"] == 1 and meta["teacher"]["rounds"] == 2 and meta["teacher"]["labels"] == 240
    assert [(e["round"], e["mean"]) for e in meta["evaluations"]] == \
        [(e["round"], e["mean"]) for e in uncut["evaluations"]]


@pytest.mark.parametrize("workers,minutes,labels", [
    (0, 0.05, 40_000), (1, 0.15, 80_000)])
def test_max_minutes_cuts_the_collection_keeps_its_labels_and_says_it_stopped(tmp_path, capsys, workers, minutes,
                                                                             labels):
    """Hardening round 3, item 11: ``--max-minutes 0.2`` ran a whole round of the teacher past
    its limit (176 s; 56 s here at L = 5). Rounds whose collection takes about 20 s (at L = 3,
    about 900 flat-mc:rollouts=32 labels a second in one process) under a limit of 3 s (9 s with
    a spawned worker, which must start within it): the collection stops at the limit, the round
    is fitted on what it kept, and the run says it stopped, within a few seconds of the limit."""
    from atlatl_marl.cli import main

    label_games(LabelTask(ENV, "flat-mc:rollouts=32", 1, 0, None, None))  # compiled before the clock starts
    out = str(tmp_path / "run")
    started = time.perf_counter()
    assert main(["train", "--size", "3", "--teacher", "flat-mc:rollouts=32", "--teacher-labels", str(labels),
                 "--teacher-rounds", "2", "--teacher-updates", "50", "--teacher-workers", str(workers),
                 "--eval-games", "4", "--no-progress", "--no-tensorboard", "--threads", "1", "--out", out,
                 "--max-minutes", str(minutes)]) == 0
    took = time.perf_counter() - started
    captured = capsys.readouterr()
    meta = json.load(open(os.path.join(out, METADATA_FILE)))
    kept = meta["teacher"]["labels"]
    assert 0 < kept < labels // 2 and meta["teacher"]["rounds"] == 1 and meta["stopped_at_time_limit"]
    assert f"cut at the --max-minutes limit with {kept:,} of its {labels // 2:,} labels" in captured.err
    assert (f"stopped at the --max-minutes limit ({minutes:g} min for the whole run) after 1 of 2 teacher rounds"
            in captured.out)
    assert meta["wall_seconds"] < 60 * minutes + 10 and took < 60 * minutes + 30, (meta["wall_seconds"], took)


def test_the_running_mean_of_networks_is_the_mean_of_their_weights():
    nets = [torch.nn.Linear(3, 2) for _ in range(3)]
    average = torch.nn.Linear(3, 2)
    for count, net in enumerate(nets, 1):
        average_into(average, net, count)
    assert torch.allclose(average.weight, torch.stack([n.weight for n in nets]).mean(0), atol=1e-6)
    assert torch.allclose(average.bias, torch.stack([n.bias for n in nets]).mean(0), atol=1e-6)


@pytest.mark.parametrize("rounds,r,decay,rate", [(5, 0, 0.1, 1e-3), (5, 4, 0.1, 1e-4), (5, 2, 0.1, 5.5e-4),
                                                 (5, 1, 0.1, 1e-4 + 9e-4 * (2 + 2 ** 0.5) / 4), (5, 3, 1.0, 1e-3),
                                                 (1, 0, 0.1, 1e-3), (30, 29, 0.03, 3e-5)])
def test_the_learning_rate_falls_along_a_half_cosine_over_the_rounds(rounds, r, decay, rate):
    assert round_learning_rate(rounds, r, decay) == pytest.approx(rate)


def test_each_rounds_fit_runs_at_its_learning_rate_a_resumed_run_too(tmp_path, monkeypatch):
    """The optimiser's rate in each fit is the schedule's for that round, and a run killed in its
    third fit fits that round again at the third round's rate, not the first's."""
    import atlatl_marl.learn.teacher as teacher_module

    rates = []
    real = teacher_module.Fitter.fit

    def records_the_rate(self, *args, **kwargs):
        loss = real(self, *args, **kwargs)
        rates.append(self.optimizer.param_groups[0]["lr"])
        return loss

    config = TrainConfig(out=str(tmp_path / "run"), **{**QUICK, "teacher_rounds": 3, "teacher_labels": 180,
                                                      "teacher_lr_decay": 0.1})
    kill_in_a_fit(monkeypatch, config)
    monkeypatch.setattr(teacher_module.Fitter, "fit", records_the_rate)
    train(config, resume=True)
    assert rates == [pytest.approx(1e-4)]
    rates.clear()
    train(TrainConfig(out=str(tmp_path / "whole"), **{**QUICK, "teacher_rounds": 3, "teacher_labels": 180,
                                                     "teacher_lr_decay": 0.1}))
    assert rates == [pytest.approx(1e-3), pytest.approx(5.5e-4), pytest.approx(1e-4)]


@pytest.mark.parametrize("average,done,rounds", [(0, 5, 0), (2, 3, 0), (2, 4, 1), (2, 5, 2), (5, 5, 5), (5, 1, 1)])
def test_the_averaged_rounds_are_the_last_ones(average, done, rounds):
    config = TrainConfig(out="x", **{**QUICK, "teacher_rounds": 5, "teacher_average": average})
    assert averaged_rounds(config, done) == rounds


def test_a_run_averaging_its_last_rounds_ends_with_their_mean(tmp_path, monkeypatch):
    """The model is the mean of the networks after rounds 2 and 3 (recorded as each fit ends),
    the last evaluation is of that mean, and collection played the network itself."""
    import atlatl_marl.learn.teacher as teacher_module

    fitted = []
    real = teacher_module.Fitter.fit

    def keeps_each_fit(self, *args, **kwargs):
        loss = real(self, *args, **kwargs)
        fitted.append({k: v.clone() for k, v in self.q_net.state_dict().items()})
        return loss

    monkeypatch.setattr(teacher_module.Fitter, "fit", keeps_each_fit)
    config = TrainConfig(out=str(tmp_path / "avg"), **{**QUICK, "teacher_rounds": 3, "teacher_labels": 180,
                                                      "teacher_average": 2})
    result = train(config)
    meta = result.metadata
    assert meta["teacher"]["averaged_rounds"] == 2 and len(fitted) == 3
    saved = torch.load(result.model_path, weights_only=True)
    weights = saved.get("state_dict", saved)
    for name, tensor in fitted[-1].items():
        if tensor.is_floating_point() and name in weights:
            mean = (fitted[1][name] + fitted[2][name]) / 2
            assert torch.allclose(weights[name].float(), mean, atol=1e-6), name
            assert not torch.allclose(mean, fitted[2][name])  # the mean is not the last network
    last = torch.load(os.path.join(config.out, "last-round.pt"), weights_only=True)["state_dict"]
    assert all(torch.equal(last[name], tensor) for name, tensor in fitted[-1].items())  # the network itself
    assert meta["final_evaluation"] == meta["evaluations"][-1]
    assert [e["round"] for e in meta["evaluations"]] == [1, 2, 3]


def test_a_run_stopped_at_its_time_limit_ends_with_the_mean_so_far(tmp_path, monkeypatch, capsys):
    """Stopped after round 3 of 4, averaging the last 3: the model is the mean of rounds 2 and 3,
    evaluated once more, and the checkpoint keeps the network itself for --resume. Round 4's
    collection, under way when the limit came, is dropped, and the log says so."""
    from atlatl_marl.learn.checkpoints import CHECKPOINT_DIR
    from atlatl_marl.learn.run_loop import RunState

    monkeypatch.setattr(RunState, "out_of_time", lambda self: self.teacher_round >= 3)
    config = TrainConfig(out=str(tmp_path / "stop"), **{**QUICK, "teacher_rounds": 4, "teacher_labels": 240,
                                                        "teacher_average": 3})
    result = train(config)
    meta = result.metadata
    assert meta["stopped_at_time_limit"] and meta["teacher"]["rounds"] == 3
    assert meta["teacher"]["labels"] == 180 and meta["teacher"]["averaged_rounds"] == 2
    err = capsys.readouterr().err
    assert "teacher: the 60 labels of round 4 collected before the limit are dropped" in err
    assert "teacher: stopped at the --max-minutes limit after 3 of 4 rounds, 180 labels in all" in err
    assert [e.get("phase") for e in meta["evaluations"]] == ["teacher"] * 3 + ["teacher-average"]
    assert meta["final_evaluation"] == meta["evaluations"][-1]
    model = torch.load(result.model_path, weights_only=True)["state_dict"]
    last = torch.load(os.path.join(config.out, "last-round.pt"), weights_only=True)["state_dict"]
    assert not all(torch.equal(model[name], last[name]) for name in model)
    checkpoint = [f for f in os.listdir(os.path.join(config.out, CHECKPOINT_DIR)) if f.endswith(".pt")]
    saved = torch.load(os.path.join(config.out, CHECKPOINT_DIR, checkpoint[0]), weights_only=False)
    online = {k.removeprefix("q_net."): v for k, v in saved["policy"].items() if k.startswith("q_net.")}
    assert all(torch.equal(online[name], last[name]) for name in last)  # not the mean


@pytest.mark.parametrize("settings,says", [
    (dict(teacher_average=3), "teacher_average averages the teacher's last rounds"),
    (dict(teacher="none", steps=100, teacher_average=1), "teacher_average averages the teacher's last rounds"),
    (dict(teacher="none"), "steps=0 trains nothing without a teacher"),
    (dict(algo="maskable-ppo"), "teacher fits a DQN's Q-network"),
    (dict(teacher_labels=0), "teacher_labels above 0"),
    (dict(teacher_weights="stakes", teacher_loss="both"), "teacher_weights=stakes weighs the soft loss's labels"),
])
def test_teacher_settings_that_cannot_work_are_one_line(settings, says):
    with pytest.raises(UsageError, match=says) as info:
        TrainConfig(out="x", **{**QUICK, **settings})
    assert "\n" not in str(info.value)


def test_an_unknown_teacher_is_one_line(tmp_path):
    with pytest.raises(UsageError, match="unknown policy") as info:
        train(TrainConfig(out=str(tmp_path / "r"), **{**QUICK, "teacher": "grandmaster"}))
    assert "\n" not in str(info.value)


def test_a_red_learner_learns_from_the_teacher_too(tmp_path):
    """The env is two-sided: the teacher labels red's decisions when the learner is red, and
    flat-mc's values are for the faction on move."""
    labels = label_games(LabelTask({**ENV, "learner": "red"}, "flat-mc:rollouts=2", 60, 3, None, None))
    assert np.all(labels.values[np.arange(60), labels.actions] == np.nanmax(labels.values, axis=1))
    meta = train(TrainConfig(out=str(tmp_path / "red"), **{**QUICK, "learner": "red"})).metadata
    assert meta["learner"] == "red" and meta["teacher"]["labels"] == 240
    assert np.isfinite(meta["final_evaluation"]["mean"])


def test_pass_agg_for_one_round_then_dqn_is_the_warm_start(tmp_path):
    config = TrainConfig(out=str(tmp_path / "warm"), **{**QUICK, "teacher": "pass-agg", "teacher_rounds": 1,
                                                         "steps": 300, "n_envs": 4, "learning_starts": 50,
                                                         "eval_every": 0, "checkpoint_every": 0})
    meta = train(config).metadata
    assert meta["teacher"]["rounds"] == 1 and meta["teacher"]["value_spread"] == 1.0  # Pass-Agg gives no values
    assert meta["steps"] == 300 and meta["gradient_updates"] > 0
    assert [e.get("phase") for e in meta["evaluations"]] == ["teacher", None]  # the fit's, then DQN's last


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().decode(errors="replace")
    except OSError:
        return ""


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_a_killed_runs_collection_workers_exit_too(tmp_path):
    """SIGKILL gives the run no chance to stop its pool: each worker sees its parent gone and exits."""
    import signal
    import subprocess
    import sys
    import time

    cli = "import sys; from atlatl_marl.cli import main; sys.exit(main())"
    proc = subprocess.Popen([sys.executable, "-c", cli, "train", "--size", "3", "--teacher", "flat-mc:rollouts=2",
                             "--teacher-labels", "10000000", "--teacher-rounds", "2", "--teacher-workers", "1",
                             "--eval-games", "0", "--no-tensorboard", "--threads", "1", "--out", str(tmp_path / "r")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: list[int] = []
    deadline = time.monotonic() + 600  # a bound for a stuck start, not a timing assert
    while not workers and proc.poll() is None and time.monotonic() < deadline:
        workers = [c for c in child_pids(proc.pid) if "spawn_main" in _cmdline(c)]
        time.sleep(0.2)
    assert workers and proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 120
    while any(_cmdline(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any("spawn_main" in _cmdline(w) for w in workers)


def test_a_teacher_run_records_only_the_teachers_settings():
    config = TrainConfig(out="x", **QUICK)
    assert config.algo == "teacher"
    for recorded in (config.saved(), config.hyperparameters()):
        assert "teacher_labels" in recorded
        assert not {"buffer_size", "exploration_fraction", "learning_starts", "ppo_n_steps"} & set(recorded)
    assert "buffer_size" in TrainConfig(out="x", **{**QUICK, "steps": 300, "n_envs": 4}).saved()  # then masked DQN


def _killed_run_and_its_first_chunk(tmp_path, monkeypatch):
    """A teacher run killed in a fit: its config, the path of its pool's first chunk of labels
    and that chunk's arrays (to edit and write back before a resume)."""
    import json

    out = tmp_path / "run"
    config = TrainConfig(out=str(out), **{**QUICK, "teacher_rounds": 3, "teacher_labels": 180})
    kill_in_a_fit(monkeypatch, config)
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    chunk = out / "checkpoints" / latest["label_chunks"][0]["file"]
    with np.load(chunk) as data:
        return config, chunk, {name: data[name] for name in data.files}


@pytest.mark.parametrize("damage", ["action outside its mask", "observations of another shape", "a missing array"])
def test_a_damaged_chunk_of_the_pool_is_refused_in_one_line_on_resume(tmp_path, monkeypatch, damage):
    """The pool's chunks beside a checkpoint are read back as untrusted files: edited, they stop
    the resume with one line that names the damage, never a pool of labels that cannot be."""
    config, chunk, arrays = _killed_run_and_its_first_chunk(tmp_path, monkeypatch)
    if damage == "action outside its mask":
        arrays["actions"][0] = int(np.flatnonzero(~arrays["masks"][0])[0])
    elif damage == "observations of another shape":
        arrays["observations"] = arrays["observations"][:, :3]
    else:
        del arrays["scores"]
    with open(chunk, "wb") as f:
        np.savez_compressed(f, **arrays)
    with pytest.raises(UsageError, match="is damaged") as info:
        train(config, resume=True)
    assert "\n" not in str(info.value)


def test_a_pool_chunk_from_before_the_outcomes_resumes_without_them(tmp_path, monkeypatch):
    """A chunk written before labels kept their game's final score has no ``finals``: the
    resumed run reads its rows with none (NaN) and goes on."""
    config, chunk, arrays = _killed_run_and_its_first_chunk(tmp_path, monkeypatch)
    del arrays["finals"]
    with open(chunk, "wb") as f:
        np.savez_compressed(f, **arrays)
    meta = train(config, resume=True).metadata
    assert meta["resumes"] == 1 and meta["teacher"]["labels"] == 180


def test_a_search_run_of_an_earlier_version_reads_as_the_teacher_algorithm():
    """Before the teacher was an algorithm of its own, a search run saved masked DQN's name and
    every setting; it reads as a teacher run, or is refused in one line where it cannot go on."""
    saved = {**TrainConfig(out="x", **QUICK).saved(), "algo": "masked-dqn", "buffer_size": 1,
             "exploration_fraction": 0.2, "ppo_n_steps": 128}
    config = TrainConfig.from_dict(saved)
    assert config.algo == "teacher" and config.saved() == TrainConfig(out="x", **QUICK).saved()
    with pytest.raises(UsageError, match="cannot be resumed") as info:
        TrainConfig.from_dict({**saved, "algo": "dqn", "steps": 100})
    assert "\n" not in str(info.value)



@pytest.mark.slow
def test_a_run_stopped_at_its_time_limit_goes_on_only_when_given_more_minutes(tmp_path, capsys):
    """``--max-minutes`` stops the run after its first round; ``--resume`` alone is refused in
    one line and leaves the model as it was; ``--resume --max-minutes 60`` goes on from the
    round after and finishes, with every label counted; a resume of the finished run trains
    nothing and leaves the model as it was."""
    from atlatl_marl.cli import main

    out = str(tmp_path / "run")
    options = ["--size", "3", "--teacher", "flat-mc:rollouts=2", "--teacher-labels", "240", "--teacher-rounds", "3",
               "--teacher-updates", "10", "--teacher-workers", "0", "--eval-games", "6", "--no-progress",
               "--no-tensorboard", "--threads", "1"]
    assert main(["train", *options, "--out", out, "--max-minutes", "0.0001"]) == 0
    printed = capsys.readouterr().out
    assert "trained teacher" in printed and "stopped at the --max-minutes limit" in printed
    assert "of 3 teacher rounds" in printed and "--resume" in printed
    first_part = json.load(open(os.path.join(out, METADATA_FILE)))["teacher"]  # round 1 cut, kept or not counted
    assert first_part["rounds"] <= 1 and first_part["labels"] <= 80
    model = os.path.join(out, "model.pt")
    first = open(model, "rb").read()
    assert main(["train", "--resume", "--out", out]) == 2
    err = capsys.readouterr().err.strip()
    assert "--max-minutes 0.0001" in err and "give --max-minutes above" in err and "\n" not in err
    assert open(model, "rb").read() == first
    assert main(["train", "--resume", "--out", out, "--max-minutes", "60"]) == 0
    printed = capsys.readouterr().out
    assert "stopped with its work done: 3 of 3 teacher rounds" in printed
    meta = json.load(open(os.path.join(out, METADATA_FILE)))
    assert meta["resumes"] == 1 and meta["teacher"]["rounds"] == 3
    assert meta["teacher"]["labels"] == first_part["labels"] + 80 * (3 - first_part["rounds"])
    assert [e["round"] for e in meta["evaluations"]] == [1, 2, 3] and not meta["stopped_at_time_limit"]
    done = open(model, "rb").read()
    assert main(["train", "--resume", "--out", out, "--max-minutes", "90"]) == 0
    assert "is complete (3 of 3 teacher rounds" in capsys.readouterr().err
    assert open(model, "rb").read() == done


def test_a_model_teacher_is_loaded_once_in_a_collection_worker(tmp_path, monkeypatch):
    """A model as the teacher was loaded once per side-by-side game (16 a task): a 137 MB model
    made each collection worker about 3 GB. The policies of one file share one network."""
    import atlatl_marl.learn.model_policy as model_policy

    student = train(TrainConfig(out=str(tmp_path / "student"), **{**QUICK, "teacher_rounds": 1,
                                                                     "teacher_labels": 60, "eval_games": 0}))
    loads = []
    real = model_policy.load_model
    monkeypatch.setattr(model_policy, "load_model", lambda *a, **k: loads.append(a) or real(*a, **k))
    monkeypatch.setattr(model_policy, "_LOADED", {})  # as in a fresh worker
    config = TrainConfig(out=str(tmp_path / "run"), **{**QUICK, "teacher": f"model:{student.model_path}"})
    tasks = round_tasks(config, dict(ENV), 0, 120, None, None)
    first = label_games(tasks[0])
    assert len(loads) == 1 and first.rows == tasks[0].labels
    label_games(tasks[1])
    assert len(loads) == 1  # the worker's next task too
