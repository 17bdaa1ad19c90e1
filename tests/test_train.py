"""Tiny training runs (a few hundred steps): save, load, pit; masking; checkpoints and resume."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from atlatl_marl.play import ScenarioSource, pit
from atlatl_marl.errors import UsageError
from atlatl_marl.learn.checkpoints import CHECKPOINT_DIR, LATEST_FILE, METADATA_FILE, MODEL_FILE, RUN_FILE, Checkpointer
from atlatl_marl.learn.config import TrainConfig
from atlatl_marl.learn.model_file import inference_state_dict, model_config
from atlatl_marl.learn.train import build_model, current_policy, make_training_env, train
from policies import make_policy
from atlatl_marl.learn.model_file import ModelError, load_model, save_model
from atlatl_marl.play.batched import pit_batched

TINY = dict(preset="paper", size=3, net="small", steps=300, learning_starts=50, target_update_interval=50,
            eval_every=150, eval_games=10, checkpoint_every=100, progress=False, tensorboard=False, threads=1)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("run") / "dqn")
    return train(TrainConfig(out=out, obs="global", **TINY))


def test_tiny_run_writes_model_and_metadata(tiny_run):
    meta = json.load(open(os.path.join(tiny_run.out, METADATA_FILE)))
    assert meta == tiny_run.metadata
    assert (meta["obs"], meta["size"], meta["net"], meta["steps"], meta["algo"]) == ("global", 3, "small", 300, "dqn")
    assert meta["hyperparameters"]["gamma"] == 0.93 and meta["hyperparameters"]["learning_rate"] == 2e-4
    assert meta["hyperparameters"] == TrainConfig(out="x", obs="global", **TINY).hyperparameters()
    assert set(meta["hyperparameters"]) == {
        "learning_rate", "buffer_size", "learning_starts", "batch_size", "gamma", "target_update_interval",
        "exploration_initial_eps", "exploration_final_eps", "exploration_fraction", "train_freq",
        "gradient_steps", "net_arch", "n_envs", "demonstrations", "imitation_updates", "imitation",
        "imitation_weight", "imitation_decay_steps", "n_step"}  # DQN's own and the core's, no PPO or teacher settings
    run = json.load(open(os.path.join(tiny_run.out, RUN_FILE)))
    assert TrainConfig.from_dict(run) == TrainConfig(out=tiny_run.out, obs="global", **TINY)
    assert {"torch", "stable_baselines3", "atlatl_marl"} <= set(meta["versions"])
    assert [e["step"] for e in meta["evaluations"]][:1] == [152]  # the first rollout end past 150
    assert os.path.exists(os.path.join(tiny_run.out, CHECKPOINT_DIR, LATEST_FILE))


def test_saved_model_plays_both_colours_by_name(tiny_run):
    name = f"dqn:{tiny_run.model_path}"
    source = ScenarioSource(size=3)
    for blue, red in ((name, "pass-agg"), ("random", name)):
        result = pit(blue, red, source, games=12, seed=3)
        batched = pit_batched(blue, red, source, games=12, seed=3, batch=5)
        assert np.array_equal(result.scores, batched.scores)  # same games, same decisions
        assert result.decisions == batched.decisions


def test_loaded_network_equals_the_trained_one(tiny_run):
    net, config = load_model(tiny_run.model_path)
    assert config["obs_shape"] == [18, 3, 3] and config["n_actions"] == 7 and not config["masked"]
    env = make_training_env(TrainConfig(out="unused", obs="global", **TINY), seed=0)
    obs = env.reset()
    policy = make_policy(f"dqn:{tiny_run.model_path}")
    state = env.envs[0].unwrapped.game_state
    with torch.no_grad():
        q = net(torch.as_tensor(obs)).numpy()[0]
    expected = int(np.argmax(q))
    assert policy.act(state) == (expected if state.legal_action_mask()[expected] else 0)
    assert policy.act(state) == 0  # the paper's interface: this unit already had its turn


def test_model_loading_runs_no_code(tmp_path):
    """A file pickling an arbitrary object is refused by the weights-only loader."""
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pt"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    torch.save({"format": "atlatl-marl-model", "config": Payload()}, evil)
    with pytest.raises(ModelError):
        load_model(evil)
    assert not marker.exists()
    with pytest.raises(ModelError):
        load_model(tmp_path / "missing.pt")


@pytest.mark.parametrize("field, value", [("obs_shape", [18, 100000, 3]), ("net", "huge"),
                                          ("observation", "telepathy"), ("n_actions", 1000)])
def test_hostile_model_config_is_refused(tiny_run, tmp_path, field, value):
    payload = torch.load(tiny_run.model_path, weights_only=True)
    payload["config"][field] = value
    path = tmp_path / "bad.pt"
    save_model(path, payload["state_dict"], payload["config"])
    with pytest.raises(ModelError):
        load_model(path)


def test_masked_dqn_never_takes_an_illegal_action(tmp_path):
    from stable_baselines3.common.callbacks import BaseCallback

    config = TrainConfig(out=str(tmp_path / "masked"), obs="global", algo="masked-dqn", **TINY)
    model = build_model(config, make_training_env(config, seed=1), "cpu")
    illegal = []

    class Watch(BaseCallback):
        def _on_step(self):
            illegal.extend(info["illegal"] for info in self.locals["infos"])
            return True

    model.learn(200, callback=Watch())
    assert len(illegal) == 200 and not any(illegal)
    buffer = model.replay_buffer
    assert buffer.next_action_masks[: buffer.pos, 0, 0].all()  # skip is always legal
    assert not buffer.next_action_masks[: buffer.pos].all()  # and some moves were not
    policy = current_policy(config, model)
    assert policy.mask


def test_maskable_ppo_export_matches_its_actor(tmp_path):
    config = TrainConfig(out=str(tmp_path / "ppo"), obs="global", algo="maskable-ppo", ppo_n_steps=64,
                         batch_size=32, **{**TINY, "steps": 64, "eval_games": 4})
    result = train(config)
    net, cfg = load_model(result.model_path)
    assert cfg["activation"] == "tanh" and cfg["masked"]
    env = make_training_env(config, seed=2)
    obs = torch.as_tensor(env.reset())
    ppo = build_model(config, env, "cpu")
    exported = _net_from(ppo, config)
    with torch.no_grad():
        features = ppo.policy.extract_features(obs)
        logits = ppo.policy.action_net(ppo.policy.mlp_extractor.forward_actor(features))
        assert torch.allclose(exported(obs), logits, atol=1e-6)


def _net_from(model, config):
    from atlatl_marl.learn.model_file import build_network

    net = build_network(model_config(config, model))
    net.load_state_dict(inference_state_dict(model))
    return net.eval()


def test_checkpoint_round_trip(tmp_path):
    config = TrainConfig(out=str(tmp_path / "ck"), obs="global", algo="masked-dqn", **TINY)
    model = build_model(config, make_training_env(config, seed=1), "cpu")
    model.learn(120)
    ck = Checkpointer(config.out)
    ck.save(model, {"evaluations": []})
    model.learn(80, reset_num_timesteps=False)
    ck.save(model, {"evaluations": [1]})  # a second chunk
    fresh = build_model(config, make_training_env(config, seed=9), "cpu")
    extra = Checkpointer(config.out).restore(fresh)
    assert extra == {"evaluations": [1]}
    assert fresh.num_timesteps == model.num_timesteps == 200 and fresh._n_calls == model._n_calls
    for a, b in zip(model.policy.state_dict().values(), fresh.policy.state_dict().values()):
        assert torch.equal(a, b)
    n = model.replay_buffer.pos
    assert fresh.replay_buffer.pos == n
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "next_action_masks"):
        assert np.array_equal(getattr(fresh.replay_buffer, name)[:n], getattr(model.replay_buffer, name)[:n])


@pytest.mark.slow
def test_resume_after_sigkill(tmp_path):
    """Kill a CLI run with SIGKILL after its first checkpoint; --resume finishes it."""
    out = str(tmp_path / "killed")
    cli = "import sys; from atlatl_marl.cli import main; sys.exit(main())"  # the `atlatl` command
    base = [sys.executable, "-c", cli, "train", "--out", out, "--threads", "1", "--no-progress"]
    args = base + ["--preset", "lockstep", "--size", "3", "--obs", "global", "--net", "small", "--steps", "1280",
                   "--learning-starts", "50", "--checkpoint-every", "200", "--eval-every", "0",
                   "--eval-games", "0", "--no-tensorboard"]
    # the first run holds still once its first checkpoint is saved, so that it is surely alive
    # (and not finished) when it is killed: the checkpoint is the event the test waits for
    held = ("import sys, threading; from atlatl_marl.cli import main; from atlatl_marl.learn import checkpoints; "
            "save = checkpoints.Checkpointer.save; "
            "checkpoints.Checkpointer.save = lambda self, *a, **k: (save(self, *a, **k), threading.Event().wait()); "
            "sys.exit(main())")
    proc = subprocess.Popen([sys.executable, "-c", held, *args[3:]], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    latest = os.path.join(out, CHECKPOINT_DIR, LATEST_FILE)
    while not os.path.exists(latest) and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = json.load(open(latest))["step"]
    assert 200 <= killed_at < 1280
    assert not os.path.exists(os.path.join(out, MODEL_FILE))
    done = subprocess.run(base + ["--resume"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    meta = json.load(open(os.path.join(out, METADATA_FILE)))
    assert meta["steps"] == 1280 and meta["resumes"] == 1  # 20 steps of the 64 lockstep games
    assert json.load(open(latest))["step"] > killed_at
    # an existing run is not overwritten by a fresh start
    again = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "--resume" in again.stderr


def test_train_help_is_registered():
    from atlatl_marl.cli import build_parser

    parser = build_parser()
    args = parser.parse_args(["train", "--size", "4", "--obs", "global", "--net", "small"])
    assert args.func.__module__ == "atlatl_marl.cli.train" and args.size == 4


def _train_options(argv):
    from atlatl_marl.cli import build_parser
    from atlatl_marl.cli.options import config_kwargs

    return config_kwargs(build_parser().parse_args(["train", *argv]), TrainConfig)


def test_train_options_are_the_config_fields():
    """The command line's defaults are the dataclass's, and its options map onto the fields by name."""
    defaults = TrainConfig(**_train_options([]))
    assert defaults == TrainConfig(out=None)  # --out's default is chosen by the command
    assert (defaults.size, defaults.scenario) == (3, None)
    config = TrainConfig(**_train_options(["--scenario", "x.scn", "--lr", "0.001", "--envs", "2", "--buffer", "50",
                                           "--target-update", "7", "--final-eps", "0.2", "--frame-stack", "3",
                                           "--no-tensorboard", "--no-progress", "--algo", "masked-dqn", "--preset", "lockstep"]))
    assert (config.size, config.scenario) == (None, "x.scn")
    assert (config.learning_rate, config.n_envs, config.buffer_size, config.target_update_interval) == (0.001, 2, 50, 7)
    assert (config.exploration_final_eps, config.frame_stack, config.algo) == (0.2, 3, "masked-dqn")
    assert not config.tensorboard and not config.progress


def test_train_config_checks_its_fields():
    with pytest.raises(UsageError, match="algo"):
        TrainConfig(out="x", algo="ppo")
    with pytest.raises(UsageError, match="steps must be at least 0"):
        TrainConfig(preset="lockstep", out="x", steps=-1)
    with pytest.raises(UsageError, match="steps=0 trains nothing without a teacher"):
        TrainConfig(out="x", preset="lockstep", steps=0)


def test_library_errors_name_settings_and_the_command_line_names_flags(tmp_path, capsys):
    """A Python caller reads the names it typed (fields), the command line's user the flags."""
    from atlatl_marl.cli import main

    with pytest.raises(UsageError) as info:
        TrainConfig(out="x", imitation_weight=1.0)
    assert "imitation_weight" in str(info.value) and "demonstrations" in str(info.value) and "--" not in str(info.value)
    with pytest.raises(UsageError) as info:
        TrainConfig(out="x", sizes=(3, 4), obs="global")
    assert "--" not in str(info.value) and "obs=global" in str(info.value)
    assert main(["train", "--imitation-weight", "1", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "--imitation-weight keeps" in err and "--demonstrations and --algo masked-dqn" in err
    assert main(["train", "--preset", "lockstep", "--steps", "100", "--out", str(tmp_path / "r2"), "--no-tensorboard"]) == 2
    assert "--steps 100 leaves no gradient update" in capsys.readouterr().err
    assert main(["sweep", "--out", str(tmp_path / "s"), "--levels", "3", "--models", "local", "--train-steps", "100",
                 "--eval-games", "2", "--no-progress", "--demonstrations", "10", "--imitation-decay-steps", "5"]) == 2
    assert "--imitation-decay-steps lowers the kept warm-start loss: it needs --imitation-weight" in capsys.readouterr().err


def test_saved_settings_this_version_does_not_know_are_refused():
    saved = dataclasses.asdict(TrainConfig(out="x"))
    assert TrainConfig.from_dict(saved) == TrainConfig(out="x")
    with pytest.raises(UsageError, match="unknown setting.s. learning_rat "):
        TrainConfig.from_dict({**saved, "learning_rat": 0.1})


def test_train_help_lists_each_presets_values(capsys):
    from atlatl_marl.cli import main

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for option, values in (("--steps STEPS", "search: 0; lockstep: 200000; paper: 100000"),
                           ("--buffer BUFFER", "search: 300000; lockstep: 300000; paper: 1000000"),
                           ("--envs ENVS", "search: 64; lockstep: 64; paper: 1"),
                           ("--teacher SPEC", "search: flat-mc:rollouts=32, flat-mc:rollouts=8 at L = 6-12; lockstep: none; "
                                             "paper: none")):
        assert f"{option} " in text and f"(default: {values})" in text, option
    assert "the preset's" not in text and "PRESETS" not in text


@pytest.mark.parametrize("where, labels, rounds", [
    (dict(size=3), 96_000, 6),
    (dict(size=4), 480_000, 30),
    (dict(size=5), 480_000, 30),
    (dict(size=6), 840_000, 12),
    (dict(size=5, sizes=(4, 5)), 480_000, 30),
    (dict(size=5, sizes=(3, 4, 5)), 96_000, 6),  # every size must be within the range
    (dict(size=5, teacher_labels=1000), 1000, 30),  # what is given is kept
    (dict(size=None, scenario="x.scn"), 96_000, 6),
])
def test_the_search_preset_makes_more_rounds_from_l4(where, labels, rounds):
    config = TrainConfig(out="x", **where)
    assert (config.teacher_labels, config.teacher_rounds) == (labels, rounds)
    assert TrainConfig(out="x", preset="lockstep", **{k: v for k, v in where.items() if k != "teacher_labels"}).teacher_labels == 0


@pytest.mark.parametrize("where, said", [
    (dict(size=3), None), (dict(size=5), None), (dict(size=9, sizes=(6, 7, 8, 9, 10, 11, 12)), None),
    (dict(size=9), "not on these sizes alone"), (dict(size=7, sizes=(6, 7)), "not on these sizes alone"),
    (dict(size=None, scenario="x.scn"), "not on scenario files"), (dict(size=14), "up to L = 12"),
    (dict(size=9, preset="lockstep"), None),
])
def test_a_search_run_is_told_where_its_settings_were_measured(where, said):
    from atlatl_marl.learn.train import search_note

    note = search_note(TrainConfig(out="x", **where))
    assert note is None if said is None else said in note


def test_the_search_preset_at_l6_to_12_is_the_mixed_run_measured():
    config = TrainConfig(out="x", size=9, sizes=tuple(range(6, 13)))
    assert (config.teacher, config.teacher_labels, config.teacher_rounds, config.teacher_updates, config.teacher_pool) == (
        "flat-mc:rollouts=8", 840_000, 12, 2000, 900_000)
    assert TrainConfig(out="x", size=5, sizes=(5, 6)).teacher == "flat-mc:rollouts=32"  # 5 and 6 in no one range


def test_train_help_shows_where_a_preset_value_changes_with_the_board(capsys):
    from atlatl_marl.cli import main

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: search: 96000, 480000 at L = 4-5, 840000 at L = 6-12; lockstep: 0; paper: 0)" in text
    assert "(default: search: 6, 30 at L = 4-5, 12 at L = 6-12; lockstep: 1; paper: 1)" in text
    # adjacent ranges that give one value are said once
    assert "(default: search: teacher, expert-iteration at L = 3-5; lockstep: masked-dqn; paper: dqn)" in text


def test_sweep_help_shows_defaults_as_they_are_typed(capsys):
    from atlatl_marl.cli import main

    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 3-12)" in text and "(default: local,global,rule-based,random)" in text
    assert "(3, 4" not in text and "('local'" not in text


def test_a_training_setting_marked_for_sweeps_is_a_sweep_option_too():
    """Declared once: every TrainConfig field marked sweep=True is a SweepConfig field with the
    same flag, passed on to the training cells."""
    from dataclasses import fields

    from atlatl_marl.cli import build_parser
    from atlatl_marl.sweep import SweepConfig

    marked = [f for f in fields(TrainConfig) if f.metadata.get("sweep")]
    assert {"n_step", "imitation_weight", "preset"} <= {f.name for f in marked}
    sweep_fields = {f.name: f for f in fields(SweepConfig)}
    sweep_options = {s for a in build_parser()._subparsers._group_actions[0].choices["sweep"]._actions
                     for s in a.option_strings}
    for f in marked:
        assert sweep_fields[f.name].metadata["source_field"] == f.name
        assert set(f.metadata["flags"]) <= sweep_options
    settings = SweepConfig(out="o", n_step=3).train_settings()
    assert settings["n_step"] == 3 and TrainConfig(out="o", size=3, **settings).n_step == 3


def test_user_errors_are_one_line(tmp_path, capsys):
    from atlatl_marl.cli import main

    assert main(["train", "--resume"]) == 2
    assert capsys.readouterr().err.strip() == "atlatl train: error: --resume needs --out DIR of the run to continue"
    assert main(["train", "--resume", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "holds no run.json" in err and "\n" not in err


def test_frame_stacked_run_plays_with_its_own_history(tmp_path):
    config = TrainConfig(out=str(tmp_path / "stacked"), obs="local", frame_stack=2,
                         **{**TINY, "steps": 200, "eval_games": 4, "checkpoint_every": 0})
    result = train(config)
    _, cfg = load_model(result.model_path)
    assert cfg["obs_shape"] == [36, 7, 7] and cfg["frame_stack"] == 2
    name = f"dqn:{result.model_path}"
    one = pit(name, "pass-agg", ScenarioSource(size=3), games=6, seed=1)
    many = pit_batched(name, "pass-agg", ScenarioSource(size=3), games=6, seed=1, batch=3)
    assert np.array_equal(one.scores, many.scores)


def test_the_batched_pit_loads_a_model_once_warm_up_included(tiny_run, monkeypatch):
    import atlatl_marl.learn.model_policy as model_policy

    loads = []
    real = model_policy.load_model
    monkeypatch.setattr(model_policy, "load_model", lambda *a, **k: loads.append(a) or real(*a, **k))
    monkeypatch.setattr(model_policy, "_LOADED", {})  # as in a fresh process
    name = f"dqn:{tiny_run.model_path}"
    result = pit_batched(name, "pass-agg", ScenarioSource(size=3), games=5, seed=2, batch=4)
    assert len(loads) == 1
    assert np.array_equal(result.scores, pit(name, "pass-agg", ScenarioSource(size=3), games=5, seed=2).scores)


# --- the lockstep preset ----------------------------------------------------------------------

def test_presets_fill_only_what_is_left_out():
    from atlatl_marl.learn.config import PRESETS, preset_values

    default = TrainConfig(out="x")
    assert default.preset == "search" and default.has_teacher and default.steps == 0
    on_its_board = preset_values("search", default.board_sides())  # the preset's values at its size
    assert all(getattr(default, k) == v for k, v in on_its_board.items() if k != "buffer_size")
    # at L = 4 and 5 the guided search plays red as Pass-Agg inside its tree; elsewhere it searches red
    assert TrainConfig(out="x", size=4).guided_search == TrainConfig(out="x", size=5).guided_search == \
        "sims=16,rollouts=4,c=0.6,opponent=pass-agg"
    assert TrainConfig(out="x", size=3).guided_search == TrainConfig(out="x", size=9, sizes=tuple(range(6, 13))).guided_search == \
        "sims=16,rollouts=4,c=0.6"
    assert TrainConfig(out="x", size=4, guided_search="sims=8").guided_search == "sims=8"  # given: kept
    lockstep = TrainConfig(out="x", preset="lockstep")
    assert all(getattr(lockstep, k) == v for k, v in PRESETS["lockstep"].items() if k != "buffer_size")
    assert lockstep.buffer_size == min(PRESETS["lockstep"]["buffer_size"], lockstep.steps) == 200_000  # capped
    assert not lockstep.has_teacher and lockstep.interface == "paper"
    paper = TrainConfig(out="x", preset="paper", train_freq=1)
    assert (paper.algo, paper.net, paper.n_envs, paper.train_freq, paper.gradient_steps) == ("dqn", "paper", 1, 1, 1)
    assert paper.learning_starts == 10_000 and paper.exploration_fraction == 1.0
    assert paper.buffer_size == paper.steps == 100_000  # the paper's 10^6, capped at the run's steps
    assert TrainConfig(out="x", preset="paper", steps=2_000_000).buffer_size == 1_000_000


def test_the_paper_preset_is_the_papers_dqn():
    """Learning rate 2e-4, buffer 1e6, learning starts 10k, batch 64, gamma 0.93, target update
    1000, epsilon 1.0 -> 0.01 over the whole run, an update of 1 gradient step every 4 steps
    (at 10^6 steps or more: a shorter run caps the buffer at its steps, which changes nothing)."""
    c = TrainConfig(out="x", preset="paper", steps=1_000_000)
    assert (c.algo, c.net, c.n_envs, c.learning_rate, c.buffer_size, c.learning_starts, c.batch_size, c.gamma,
            c.target_update_interval, c.exploration_initial_eps, c.exploration_final_eps, c.exploration_fraction,
            c.train_freq, c.gradient_steps) == ("dqn", "paper", 1, 2e-4, 1_000_000, 10_000, 64, 0.93, 1000, 1.0,
                                                0.01, 1.0, 4, 1)


@pytest.mark.parametrize("settings,message", [
    (dict(steps=3000), "no gradient update"),  # the paper's learning starts at 10k
    (dict(steps=5000, learning_starts=5000), "no gradient update"),
    (dict(algo="maskable-ppo", steps=1000), "never update"),
])
def test_a_run_too_short_to_learn_is_refused(tmp_path, settings, message):
    from atlatl_marl.learn.train import check_run_length

    preset = "lockstep" if "learning_starts" in settings or settings.get("algo") else "paper"
    config = TrainConfig(out=str(tmp_path / "short"), preset=preset, **settings)
    with pytest.raises(UsageError, match=message):
        check_run_length(config)
    with pytest.raises(UsageError, match=message):
        train(config)
    assert not os.path.exists(tmp_path / "short" / MODEL_FILE)


def test_a_run_with_few_updates_is_warned_about():
    from atlatl_marl.learn.train import check_run_length

    assert "only 12 gradient updates" in check_run_length(TrainConfig(out="x", preset="paper", steps=10_048))
    assert check_run_length(TrainConfig(out="x")) is None  # the default run


@pytest.mark.slow
def test_lockstep_training_run(tmp_path):
    """The default preset trains masked DQN over the lockstep vector env and writes a model that
    plays as model:PATH."""
    from atlatl_marl.envs.vector import AtlatlVecEnv

    config = TrainConfig(preset="lockstep", out=str(tmp_path / "lockstep"), obs="local", size=3, n_envs=8, steps=800,
                         learning_starts=100, eval_every=400, eval_games=10, checkpoint_every=0, progress=False,
                         tensorboard=False, threads=1)
    env = make_training_env(config, seed=0)
    assert isinstance(env.venv, AtlatlVecEnv) and env.num_envs == 8
    env.close()
    result = train(config)
    meta = result.metadata
    assert (meta["algo"], meta["preset"], meta["vec_env"]) == ("masked-dqn", "lockstep", "AtlatlVecEnv")
    assert meta["steps"] == 800 and abs(meta["gradient_updates"] - config.updates_planned) <= config.gradient_steps
    scores = pit("model:" + result.model_path, "pass-agg", ScenarioSource(size=3), games=20, seed=0,
                 progress=False).scores
    assert np.all(np.isfinite(scores))


def test_lockstep_falls_back_where_it_cannot_play(tmp_path):
    stacked = TrainConfig(out="x", preset="lockstep", obs="local", size=3, n_envs=2, frame_stack=2)
    env = make_training_env(stacked, seed=0)
    assert type(env).__name__ == "DummyVecEnv"
    with pytest.raises(UsageError, match="lockstep"):
        make_training_env(TrainConfig(out="x", preset="lockstep", size=3, vec_env="lockstep", opponent="mcts:ms=5"),
                          seed=0)
    # a model answers in batches: the lockstep env asks it for all its waiting games at once
    batched = make_training_env(TrainConfig(out="x", preset="lockstep", obs="local", size=3, n_envs=2,
                                            opponent="model:best-L3"), seed=0)
    assert type(batched.venv).__name__ == "AtlatlVecEnv"


def test_a_time_limit_stops_training_and_keeps_the_model(tmp_path):
    config = TrainConfig(preset="lockstep", out=str(tmp_path / "timed"), obs="local", size=3, n_envs=4, steps=10**6, learning_starts=10,
                         max_minutes=0.02, eval_every=0, eval_games=0, checkpoint_every=0, progress=False,
                         tensorboard=False, threads=1)
    meta = train(config).metadata
    assert meta["stopped_at_time_limit"] and 0 < meta["steps"] < 10**6
    assert load_model(os.path.join(config.out, MODEL_FILE))[1]["algo"] == "masked-dqn"


@pytest.mark.slow
def test_a_resumed_run_has_only_the_time_its_first_part_left(tmp_path, monkeypatch):
    """--max-minutes bounds the run's whole wall time: resumed from a checkpoint saved after
    (as if) an hour, a one-minute run stops at once instead of training another minute."""
    config = TrainConfig(preset="lockstep", out=str(tmp_path / "resumed"), obs="local", size=3, n_envs=4, steps=4000, learning_starts=10,
                         max_minutes=1.0, eval_every=0, eval_games=0, checkpoint_every=400, progress=False,
                         tensorboard=False, threads=1)
    train(dataclasses.replace(config, steps=800))  # leaves a checkpoint at 800 steps
    for name in (MODEL_FILE, METADATA_FILE):
        os.remove(os.path.join(config.out, name))
    real = Checkpointer.restore
    monkeypatch.setattr(Checkpointer, "restore", lambda self, model, check=None: {**real(self, model, check), "wall_seconds": 3600.0})
    meta = train(config, resume=True).metadata
    assert meta["stopped_at_time_limit"] and meta["steps"] <= 800 + 4 and meta["wall_seconds"] >= 3600


@pytest.mark.slow
def test_a_warm_start_imitates_pass_agg_before_training(tmp_path):
    """The Q-network first learns to rank Pass-Agg's decisions first (a random one agrees on
    about a third of them); the warm start's time counts in the run's wall time."""
    config = TrainConfig(preset="lockstep", out=str(tmp_path / "warm"), obs="local", size=3, n_envs=4, steps=300, learning_starts=50,
                         demonstrations=2000, imitation_updates=300, eval_every=0, eval_games=0, checkpoint_every=0,
                         progress=False, tensorboard=False, threads=1)
    meta = train(config).metadata
    assert meta["warm_start"]["demonstrations"] == 2000 and meta["warm_start"]["agreement"] > 0.7
    assert meta["wall_seconds"] >= meta["warm_start"]["seconds"]
    assert meta["warm_start"]["target"] == "ranking"
    with pytest.raises(UsageError, match="warm-starts DQN"):
        train(TrainConfig(preset="lockstep", out=str(tmp_path / "ppo"), obs="local", size=3, algo="maskable-ppo", n_envs=4, steps=512,
                          ppo_n_steps=64, demonstrations=100, eval_every=0, eval_games=0, checkpoint_every=0,
                          progress=False, tensorboard=False, threads=1))


@pytest.mark.parametrize("rewards, game_ends, gamma, expected", [
    ([1.0], [1], 0.5, [1.0]),
    ([1.0, 2.0, 4.0], [3], 0.5, [1 + 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4, 4.0]),
    ([1.0, 2.0, 4.0], [1, 3], 0.5, [1.0, 4.0, 4.0]),          # a return stops at its game's end
    ([0.0, 0.0, 25.0], [3], 1.0, [25.0, 25.0, 25.0]),
    ([3.0, -1.0], [1, 2], 0.9, [3.0, -1.0]),
])
def test_discounted_returns_stop_at_each_game_end(rewards, game_ends, gamma, expected):
    from atlatl_marl.learn.warm_start import discounted_returns

    assert discounted_returns(rewards, game_ends, gamma) == pytest.approx(expected)


@pytest.mark.slow
def test_the_returns_warm_start_ranks_pass_agg_first_on_the_returns_scale():
    """``--imitation returns``: Pass-Agg's action comes first (a random net agrees on about a third)
    and its Q-values are on the scale of the returns that followed it, where the ``ranking``
    fit's logits are not."""
    import torch

    from atlatl_marl.learn.train import build_model, make_training_env
    from atlatl_marl.learn.warm_start import collect_demonstrations, imitate

    config = TrainConfig(preset="lockstep", out="unused", obs="local", size=3, n_envs=2, steps=1000, threads=1)
    observations, actions, masks, returns = collect_demonstrations(config, 1500, seed=5)
    assert returns.shape == (1500,) and returns.min() > 0  # the paper's reward is never negative
    fitted = {}
    for target in ("ranking", "returns"):
        torch.manual_seed(0)
        model = build_model(config, make_training_env(config, 0), "cpu")
        agreement = imitate(model, observations, actions, masks, returns, updates=400, seed=0, target=target)
        with torch.no_grad():
            q = model.policy.q_net(torch.as_tensor(observations))
        chosen = q.gather(1, torch.as_tensor(actions).reshape(-1, 1)).squeeze(1).numpy()
        fitted[target] = (agreement, abs(chosen.mean() - returns.mean()))
    assert fitted["returns"][0] > 0.7
    assert fitted["returns"][1] < 0.25 * returns.mean() < fitted["ranking"][1]
    with pytest.raises(ValueError, match="target must be one of"):
        imitate(model, observations, actions, masks, returns, updates=1, seed=0, target="other")


@pytest.mark.parametrize("kwargs, message", [
    (dict(sizes=(3,), obs="local"), "two or more"),
    (dict(sizes=(3, 4), obs="global"), "local observation"),
    (dict(sizes=(3, 4), obs="local", vec_env="dummy"), "lockstep"),
    (dict(sizes=(3, 4, 5), obs="local", n_envs=2), "at least 3 games"),
    (dict(sizes=(2, 4), obs="local"), "from 3 to 32"),
    (dict(sizes=("x", 4), obs="local"), "from 3 to 32"),
])
def test_mixed_sizes_are_checked_before_a_run(kwargs, message):
    with pytest.raises(UsageError, match=message):
        TrainConfig(out="unused", **kwargs)


@pytest.mark.slow
def test_one_local_model_trains_across_sizes(tmp_path):
    """``--mixed-sizes 3,5``: the games and the warm start's demonstrations cover both sizes, and
    the model is saved as any other (it plays any size)."""
    from atlatl_marl.learn.warm_start import collect_demonstrations

    config = TrainConfig(preset="lockstep", out=str(tmp_path / "mixed"), obs="local", size=5, sizes=[5, 3], n_envs=4, steps=400,
                         learning_starts=100, demonstrations=60, imitation_updates=5, eval_every=0, eval_games=0,
                         checkpoint_every=0, progress=False, tensorboard=False, threads=1)
    assert config.sizes == (3, 5)
    meta = train(config).metadata
    assert meta["mixed_sizes"] == [3, 5] and meta["vec_env"] == "MixedSizesVecEnv"
    assert TrainConfig.from_dict(json.load(open(os.path.join(config.out, RUN_FILE)))).sizes == (3, 5)
    # each size's share of the demonstrations is that size's own, in size order
    observations = collect_demonstrations(config, 60, seed=1)[0]
    single = [collect_demonstrations(TrainConfig(out="unused", obs="local", size=size, n_envs=4), 30, seed=seed)[0]
              for size, seed in ((3, 1), (5, 1 + 7919))]
    assert np.array_equal(observations, np.concatenate(single))


@pytest.mark.slow
def test_a_kept_warm_start_loss_holds_pass_aggs_ranking_through_training(tmp_path, monkeypatch):
    """``--imitation-weight``: masked DQN's updates keep the margin loss on the demonstrations,
    so the greedy policy still agrees with Pass-Agg after training; a resumed run keeps them
    too. It needs a masked-DQN warm start."""
    from atlatl_marl.learn.masked_dqn import large_margin_loss

    q = torch.tensor([[1.0, 3.0, 2.0], [5.0, 0.0, 4.5]])
    masks = torch.tensor([[True, True, True], [True, True, False]])
    # row 0: the demonstrated action 1 leads by 1 < margin 2: loss 2 - 1; row 1: action 0 leads by 5 >= 2
    assert float(large_margin_loss(q, torch.tensor([1, 0]), masks, margin=2.0)) == pytest.approx((1.0 + 0.0) / 2)

    from atlatl_marl.learn.warm_start import collect_demonstrations

    common = dict(obs="local", size=3, n_envs=4, learning_starts=50, demonstrations=1500, imitation_updates=300,
                  eval_every=0, eval_games=0, progress=False, tensorboard=False, threads=1, learning_rate=5e-3)
    agreement = {}
    for weight in (0.0, 1.0):
        config = TrainConfig(preset="lockstep", out=str(tmp_path / f"w{weight}"), steps=3000, checkpoint_every=1500,
                             imitation_weight=weight, **common)
        train(config)
        obs, actions, masks, _ = collect_demonstrations(config, 1500, seed=99)  # other games than the fit's
        net, _ = load_model(os.path.join(config.out, MODEL_FILE))
        with torch.no_grad():
            greedy = net(torch.as_tensor(obs)).masked_fill(~torch.as_tensor(masks), -torch.inf).argmax(dim=1)
        agreement[weight] = float((greedy.numpy() == actions).mean())
    assert agreement[1.0] > agreement[0.0] + 0.05 and agreement[1.0] > 0.8, agreement
    # a run killed after its checkpoint at 1,500 steps resumes with the same demonstrations kept
    from atlatl_marl.learn.masked_dqn import MaskedDQN
    from atlatl_marl.learn.train import DEMONSTRATION_SEED_OFFSET

    kept = []
    real = MaskedDQN.keep_demonstrations
    monkeypatch.setattr(MaskedDQN, "keep_demonstrations", lambda self, *a, **k: kept.append(a) or real(self, *a, **k))
    for name in (MODEL_FILE, METADATA_FILE):
        os.remove(os.path.join(config.out, name))
    train(config, resume=True)
    assert len(kept) == 1 and np.array_equal(kept[0][1], collect_demonstrations(config, 1500, config.seed + DEMONSTRATION_SEED_OFFSET)[1])
    with pytest.raises(UsageError, match="imitation_weight"):
        TrainConfig(out="unused", imitation_weight=1.0)
    with pytest.raises(UsageError, match="imitation_weight"):
        TrainConfig(preset="lockstep", out="unused", demonstrations=10, imitation_decay_steps=100)


@pytest.mark.parametrize("weight, decay_steps, steps, expected", [
    (2.0, 0, 0, 2.0), (2.0, 0, 10**6, 2.0),  # fixed (DQfD)
    (2.0, 1000, 0, 2.0), (2.0, 1000, 250, 1.5), (2.0, 1000, 1000, 0.0), (2.0, 1000, 5000, 0.0),
])
def test_kept_weight_falls_linearly_to_zero(weight, decay_steps, steps, expected):
    from atlatl_marl.learn.masked_dqn import kept_weight

    assert kept_weight(weight, decay_steps, steps) == pytest.approx(expected)


@pytest.mark.slow
def test_a_decayed_kept_loss_stops_drawing_demonstrations(tmp_path, monkeypatch):
    """With --imitation-decay-steps the margin loss is in the early updates only: past the decay
    no update draws a demonstration batch."""
    import atlatl_marl.learn.masked_dqn as masked_dqn

    calls = []
    real = masked_dqn.large_margin_loss

    def counted(*args, **kwargs):
        calls.append(None)
        return real(*args, **kwargs)

    monkeypatch.setattr(masked_dqn, "large_margin_loss", counted)
    config = TrainConfig(preset="lockstep", out=str(tmp_path / "decay"), obs="local", size=3, n_envs=4, steps=2000, learning_starts=50,
                         train_freq=4, gradient_steps=1, demonstrations=200, imitation_updates=10,
                         imitation_weight=1.0, imitation_decay_steps=600, eval_every=0, eval_games=0,
                         checkpoint_every=0, progress=False, tensorboard=False, threads=1)
    train(config)
    # an update every 4 x 4 steps of the four games: about 34 from 50 to 600, the ~87 after it have none
    assert 28 <= len(calls) <= 40, len(calls)


def test_a_run_tells_stderr_its_start_and_each_evaluation_off_a_terminal(tmp_path, capsys):
    """Redirected to a file, a run still says what it starts and each evaluation (steps, score,
    elapsed): the lines are plain, not a progress bar's."""
    config = TrainConfig(preset="lockstep", out=str(tmp_path / "told"), obs="local", size=3, n_envs=4, steps=400,
                         learning_starts=50, eval_every=200, eval_games=4, checkpoint_every=0, progress=True,
                         tensorboard=False, threads=1)
    train(config)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("warning: this run makes only")  # a short run says so first
    assert err[1].startswith("atlatl train: blue local learner against pass-agg, L = 3, preset lockstep")
    evaluations = [line for line in err if line.startswith("step ")]
    assert len(evaluations) >= 2 and all("/400: score " in line and "games), " in line for line in evaluations)
    assert not any("\r" in line for line in err)  # no bar off a terminal
