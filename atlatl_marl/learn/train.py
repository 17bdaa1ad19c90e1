"""Training: one run of any registered learning algorithm against a policy.

The run is set up here, the same for every algorithm: the run folder and its lock, the env, the
model the algorithm builds, the clock and its ``--max-minutes`` deadline, the checkpoint to
resume from, and in the end the final evaluation, the model file and ``model.json``. What
happens between is the algorithm's own ``run`` (:mod:`atlatl_marl.learn.algorithms`: the
teacher's rounds, masked DQN, MaskablePPO), found by ``config.algo`` in the registry.

The configuration is :class:`atlatl_marl.learn.config.TrainConfig`; the run folder, its files
and the checkpoints are :mod:`atlatl_marl.learn.checkpoints`; ``atlatl train`` parses its
options into a TrainConfig and calls :func:`train`. Resuming continues the run (same schedule,
same step count, the buffer as it was); it is not bit-identical to an unbroken run, because
the environment's and the explorer's random streams start afresh.

torch and Stable-Baselines3 are imported inside the functions, so ``atlatl pit`` starts quickly.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

from atlatl_marl.errors import AtlatlError, UsageError
from atlatl_marl.learn.algorithms import Run, algorithm
from atlatl_marl.learn.checkpoints import (MODEL_FILE, RUN_FILE, TENSORBOARD_DIR, Checkpointer, holding_run_folder,
                                           write_metadata, write_run_config)
from atlatl_marl.learn.config import SEARCH_MIXED_SIDES, TrainConfig
from atlatl_marl.learn.dqn import DEMONSTRATION_SEED_OFFSET

#: Evaluation games are drawn from this seed offset plus the run's seed (never trained on).
EVAL_SEED_OFFSET = 10_000


# --- building blocks ----------------------------------------------------------------------------

def resolve_device(device: str) -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise UsageError("device cuda: torch sees no CUDA device")
    return device


def env_kwargs(config: TrainConfig) -> dict:
    kw = dict(learner=config.learner, opponent=config.opponent, observation=config.obs,
              reward=config.reward, interface=config.interface)
    if config.scenario is not None:
        kw["scenario"] = config.scenario
    else:
        kw["size"] = config.size
    return kw


def search_note(config: TrainConfig) -> str | None:
    """What a search-preset run should know of where its settings were measured (None: there)."""
    if config.preset != "search" or not config.has_teacher:
        return None
    sizes = config.board_sides()
    if sizes is None:
        return "the search preset is measured on generated boards only (docs/learning.md), not on scenario files"
    low, high = SEARCH_MIXED_SIDES
    if max(sizes) > high:
        return f"the search preset is measured up to L = {high} (docs/learning.md)"
    if min(sizes) >= low and sizes != tuple(range(low, high + 1)):
        return (f"at L = {low}..{high} the search preset is measured as one model on all of them "
                f"(--mixed-sizes {low}-{high}, docs/learning.md), not on these sizes alone")
    return None


def make_training_env(config: TrainConfig, seed: int):
    """The run's ``n_envs`` games as an SB3 VecEnv (game k seeded ``seed + k``): the lockstep
    vector env where ``config.vec_env`` allows and the games permit, else SB3's DummyVecEnv."""
    from atlatl_marl.envs.make import make_mixed_sizes_vec_env, make_vec_env

    if config.sizes:
        return make_mixed_sizes_vec_env(config.n_envs, config.sizes, seed=seed, **env_kwargs(config))
    return make_vec_env(config.n_envs, seed=seed, stack=config.frame_stack, vec_env=config.vec_env,
                        **env_kwargs(config))



def current_policy(config: TrainConfig, model):
    """The model's current greedy policy as a :class:`atlatl_marl.learn.model_policy.ModelPolicy` (weights copied)."""
    from atlatl_marl.learn.model_file import exported_network
    from atlatl_marl.learn.model_policy import ModelPolicy

    net, cfg = exported_network(config, model)
    return ModelPolicy(network=net, config=cfg, device=str(model.device))


def evaluation_source(config: TrainConfig):
    from atlatl_marl.engine.source import ScenarioSource

    return ScenarioSource.of(size=config.size, scenario=config.scenario)


def evaluate(config: TrainConfig, model, games: int, seed: int) -> dict:
    """The current greedy policy against the opponent on ``games`` games; the learner's side."""
    from atlatl_marl.play.batched import pit_batched

    learner = current_policy(config, model)
    pair = (learner, config.opponent) if config.learner == "blue" else (config.opponent, learner)
    result = pit_batched(*pair, evaluation_source(config), games, seed=seed, batch=config.eval_batch,
                         progress=False)
    sign = 1.0 if config.learner == "blue" else -1.0
    return {"step": int(model.num_timesteps), "games": games, "seed": seed,
            "mean": sign * result.mean, "sem": result.sem}


# --- the run --------------------------------------------------------------------------------------

def check_run_length(config: TrainConfig) -> str | None:
    """SettingError for a run that would learn nothing; a one-line warning for one that would
    barely learn (None when there is nothing to say): the algorithm's ``preflight``."""
    return algorithm(config.algo).preflight(config)


def build_model(config: TrainConfig, env, device: str, tensorboard: str | None = None):
    """The model of the run's algorithm, on ``env``."""
    return algorithm(config.algo).build(config, env, device, tensorboard)


def describe_run(config: TrainConfig) -> str:
    """One line of what a run will do."""
    where = f"scenario {config.scenario}" if config.scenario else (
        f"L = {','.join(map(str, config.sizes))}" if config.sizes else f"L = {config.size}")
    parts = [f"{config.learner} {config.obs} learner against {config.opponent}, {where}, preset {config.preset}"]
    describe = algorithm(config.algo).describe
    parts.append(describe(config) if describe is not None else config.algo)
    if config.max_minutes:
        parts.append(f"at most {config.max_minutes:g} min")
    return ", ".join(parts)


@dataclass
class TrainResult:
    out: str
    model_path: str
    metadata: dict


@holding_run_folder
def train(config: TrainConfig, resume: bool = False) -> TrainResult:
    """Train (or resume) the run ``config.out``; writes the model file and its metadata."""
    import torch

    from policies import make_policy

    try:
        make_policy(config.opponent)  # fail fast on a bad name
        if config.has_teacher:
            make_policy(config.teacher)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    warning = check_run_length(config)
    if warning is not None:
        print(warning, file=sys.stderr)
    torch.set_num_threads(int(config.threads))
    device = resolve_device(config.device)
    try:
        os.makedirs(config.out, exist_ok=True)
        checkpointer = Checkpointer(config.out)
    except OSError as exc:
        raise UsageError(f"cannot make the run folder {config.out}: {exc.strerror or exc}") from None
    latest = checkpointer.latest() if resume else None
    if not resume:
        write_run_config(config)
    try:
        return _train_run(config, checkpointer, latest, device)
    except BaseException:
        if not resume and checkpointer.latest() is None and not os.path.exists(os.path.join(config.out, MODEL_FILE)):
            # nothing to resume: the same command, run again, must not be refused as a used folder
            os.remove(os.path.join(config.out, RUN_FILE))
        raise


class NothingToTrain(AtlatlError):
    """A resumed run whose work is all done: nothing is trained and its model is left as it is."""


def refuse_a_resume_with_nothing_to_do(config: TrainConfig, state, steps_done: int) -> None:
    """A resumed run goes on only if it has work left and time for it: otherwise the model
    file is not written again with nothing new (:class:`NothingToTrain` for a finished run, a
    one-line :class:`UsageError` for a run whose ``--max-minutes`` is spent)."""
    if not os.path.exists(os.path.join(config.out, MODEL_FILE)):
        return  # a run killed before its model was written: the checkpoint's model is something new
    rounds_left = config.has_teacher and state.teacher_round < config.teacher_rounds
    steps_left = steps_done < config.steps
    done = (f"{state.teacher_round} of {config.teacher_rounds} teacher rounds and " if config.has_teacher else "") \
        + f"{steps_done:,} of {config.steps:,} steps"
    if not rounds_left and not steps_left:
        raise NothingToTrain(f"the run in {config.out} is complete ({done}): nothing to train, its model is unchanged")
    if state.out_of_time():
        raise UsageError(f"the run in {config.out} has trained {state.wall_before / 60:.3g} min ({done}), its whole "
                         f"--max-minutes {config.max_minutes:g}: give --max-minutes above "
                         f"{state.wall_before / 60:.3g} to go on")


def _train_run(config: TrainConfig, checkpointer: Checkpointer, latest: dict | None, device: str) -> TrainResult:
    """The body of :func:`train`, once the run folder is set up: the env, the model, the run's
    clock and counters, the algorithm's own run, the final evaluation and the model file."""
    from atlatl_marl.learn.model_file import export_model
    from atlatl_marl.learn.run_loop import RunState, log, versions

    # the env's stream starts afresh on resume: seed it away from the games already played
    env_seed = config.seed + (latest["step"] if latest else 0)
    env = make_training_env(config, env_seed)
    tensorboard = os.path.join(config.out, TENSORBOARD_DIR) if config.tensorboard else None
    model = build_model(config, env, device, tensorboard)
    started = time.perf_counter()  # a warm start is part of the run's wall time and --max-minutes
    state = RunState(next_eval=config.eval_every, next_checkpoint=config.checkpoint_every)
    if latest is not None:
        state.resume_from(checkpointer.restore(model, check=RunState.checked_saved))
    state.start_clock(started, config.max_minutes)
    if latest is not None:
        refuse_a_resume_with_nothing_to_do(config, state, int(model.num_timesteps))
    log(f"atlatl train: {describe_run(config)}; writing {config.out}")
    note = search_note(config)
    if note:
        log(f"note: {note}")

    def evaluation(trained) -> dict:
        return evaluate(config, trained, config.eval_games, config.seed + EVAL_SEED_OFFSET)

    run = Run(config=config, model=model, env=env, state=state, checkpointer=checkpointer, latest=latest,
              evaluate=evaluation, log=log, tensorboard=tensorboard, env_kwargs=env_kwargs(config), started=started)
    own = algorithm(config.algo).run(run) or {}
    wall = state.wall_seconds()
    final_eval = None
    if config.eval_games:
        last = state.evaluations[-1] if state.evaluations else None
        if last is not None and last["step"] == int(model.num_timesteps):
            final_eval = last  # taken at the last rollout end, one gradient step before the end
        else:
            final_eval = evaluation(model)
            state.evaluations.append(final_eval)

    model_path = os.path.join(config.out, MODEL_FILE)
    export_model(model_path, config, model)
    metadata = {
        "model_file": MODEL_FILE, "preset": config.preset, "algo": config.algo, "obs": config.obs, "size": config.size,
        "mixed_sizes": list(config.sizes) if config.sizes else None,
        "scenario": config.scenario, "net": config.net, "steps": int(model.num_timesteps),
        "seed": config.seed, "learner": config.learner, "opponent": config.opponent,
        "reward": config.reward, "interface": config.interface, "frame_stack": config.frame_stack,
        "hyperparameters": config.hyperparameters(), "device": device, "threads": int(config.threads),
        "wall_seconds": round(wall, 2),
        "steps_per_second": round(int(model.num_timesteps) / wall, 1) if wall > 0 else None,
        "vec_env": type(getattr(env, "venv", env)).__name__,
        "gradient_updates": int(getattr(model, "_n_updates", 0)),
        "resumes": state.resumes, "stopped_at_time_limit": state.stopped_at_time_limit,
        **own,
        "evaluations": state.evaluations, "final_evaluation": final_eval,
        "versions": versions(), "trained_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    write_metadata(config.out, metadata)
    env.close()
    return TrainResult(config.out, model_path, metadata)


__all__ = ["DEMONSTRATION_SEED_OFFSET", "EVAL_SEED_OFFSET", "NothingToTrain", "TrainResult", "build_model", "check_run_length",
           "current_policy", "describe_run", "env_kwargs", "evaluate", "make_training_env", "resolve_device",
           "search_note", "train"]
