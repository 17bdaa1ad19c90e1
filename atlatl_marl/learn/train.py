"""Training: the paper's DQN (or masked DQN, or MaskablePPO) against a policy, with SB3.

By default this is the paper's experiment at a smaller budget: a DQN learner plays blue on the
paper's generated boards against Pass-Agg, with the paper's hyperparameters (learning rate 2e-4,
buffer 1e6, learning starts 10k, batch 64, gamma 0.93, target update 1000, epsilon 1.0 -> 0.01
over the whole run, train every 4 steps, 1 gradient step) and its hex residual network.
Options go beyond it: masked DQN, MaskablePPO, frame stacking, the small CPU network.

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

from atlatl_marl.errors import UsageError
from atlatl_marl.learn.checkpoints import (MODEL_FILE, RUN_FILE, TENSORBOARD_DIR, Checkpointer, holding_run_folder,
                                           write_metadata, write_run_config)
from atlatl_marl.learn.config import PPO_EPOCHS, SEARCH_MIXED_SIDES, SettingError, TrainConfig

#: Evaluation games are drawn from this seed offset plus the run's seed (never trained on).
EVAL_SEED_OFFSET = 10_000
#: Demonstration games are drawn from this seed offset plus the run's seed.
DEMONSTRATION_SEED_OFFSET = 20_000
#: The TensorBoard run of the teacher's rounds (its x axis: labels collected), beside SB3's.
TEACHER_LOG = "TEACHER"
#: With --imitation-weight, each update's demonstration batch is the replay batch's size over this.
DEMONSTRATION_BATCH_SHARE = 4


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


#: Fewer gradient updates than this, and a run is warned that it will barely learn.
FEW_UPDATES = 1000


def check_run_length(config: TrainConfig) -> str | None:
    """UsageError for a run that would make no gradient update at all; a one-line warning for
    one that makes very few (None when there is nothing to say)."""
    if config.steps == 0:  # a teacher's run, with no DQN after it
        return None
    updates = config.updates_planned
    if updates == 0:
        if config.algo == "maskable-ppo":
            raise SettingError(lambda n: f"{n('steps', config.steps)} is less than one rollout "
                                         f"({n('ppo_n_steps', config.ppo_n_steps)} steps x "
                                         f"{n('n_envs', config.n_envs)} envs): MaskablePPO would never update")
        raise SettingError(lambda n: f"{n('steps', config.steps)} leaves no gradient update: learning starts after "
                                     f"{n('learning_starts', config.learning_starts)} steps and updates come every "
                                     f"{config.train_freq * config.n_envs}")
    if updates < FEW_UPDATES:
        return f"warning: this run makes only {updates} gradient updates; the model will barely learn (raise steps)"
    return None


def build_model(config: TrainConfig, env, device: str):
    """The SB3 algorithm object of a config, on ``env``."""
    from atlatl_marl.learn.nets import NETS

    policy_kwargs = dict(features_extractor_class=NETS[config.net], normalize_images=False)
    tb = os.path.join(config.out, TENSORBOARD_DIR) if config.tensorboard else None
    if config.algo == "maskable-ppo":
        from sb3_contrib import MaskablePPO

        policy_kwargs["net_arch"] = dict(pi=list(config.net_arch), vf=list(config.net_arch))
        return MaskablePPO("MlpPolicy", env, learning_rate=config.learning_rate, gamma=config.gamma,
                           n_steps=config.ppo_n_steps, n_epochs=PPO_EPOCHS, batch_size=config.batch_size,
                           seed=config.seed, policy_kwargs=policy_kwargs, tensorboard_log=tb, device=device,
                           verbose=0)
    from stable_baselines3 import DQN

    from atlatl_marl.learn.masked_dqn import MaskedDQN

    cls = MaskedDQN if config.algo == "masked-dqn" else DQN
    policy_kwargs["net_arch"] = list(config.net_arch)
    return cls("MlpPolicy", env, learning_rate=config.learning_rate, buffer_size=config.buffer_size,
               learning_starts=config.learning_starts, batch_size=config.batch_size, gamma=config.gamma,
               target_update_interval=config.target_update_interval,
               exploration_initial_eps=config.exploration_initial_eps,
               exploration_final_eps=config.exploration_final_eps,
               exploration_fraction=config.exploration_fraction, train_freq=config.train_freq,
               gradient_steps=config.gradient_steps, seed=config.seed, policy_kwargs=policy_kwargs,
               n_steps=config.n_step, tensorboard_log=tb, device=device, verbose=0)


def warm_start_model(config: TrainConfig, model) -> dict:
    """Fit a DQN's Q-network to Pass-Agg's decisions (:mod:`atlatl_marl.learn.warm_start`)."""
    from atlatl_marl.learn.warm_start import collect_demonstrations, imitate

    if config.algo == "maskable-ppo":
        raise SettingError(lambda n: f"{n('demonstrations')} warm-starts DQN's Q-network: use "
                                     f"{n('algo', 'masked-dqn')} or dqn")
    started = time.perf_counter()
    demos = collect_demonstrations(config, config.demonstrations, config.seed + DEMONSTRATION_SEED_OFFSET)
    agreement = imitate(model, *demos, updates=config.imitation_updates, seed=config.seed, target=config.imitation)
    keep_demonstrations(config, model, demos)
    return {"demonstrations": config.demonstrations, "updates": config.imitation_updates, "target": config.imitation,
            "agreement": round(agreement, 4), "seconds": round(time.perf_counter() - started, 2)}


def keep_demonstrations(config: TrainConfig, model, demos=None) -> None:
    """With ``--imitation-weight``, hand the demonstrations to masked DQN's updates (collected
    again, the same ones, when a run resumes)."""
    from atlatl_marl.learn.warm_start import margin

    if not config.imitation_weight:
        return
    if demos is None:
        from atlatl_marl.learn.warm_start import collect_demonstrations

        demos = collect_demonstrations(config, config.demonstrations, config.seed + DEMONSTRATION_SEED_OFFSET)
    observations, actions, masks, returns = demos
    model.keep_demonstrations(observations, actions, masks, weight=config.imitation_weight, margin=margin(returns),
                              batch_size=max(1, config.batch_size // DEMONSTRATION_BATCH_SHARE),
                              decay_steps=config.imitation_decay_steps)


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

def describe_run(config: TrainConfig) -> str:
    """One line of what a run will do."""
    where = f"scenario {config.scenario}" if config.scenario else (
        f"L = {','.join(map(str, config.sizes))}" if config.sizes else f"L = {config.size}")
    parts = [f"{config.learner} {config.obs} learner against {config.opponent}, {where}, preset {config.preset}"]
    if config.has_teacher:
        parts.append(f"teacher {config.teacher}: {config.teacher_labels:,} labels in {config.teacher_rounds} rounds"
                     + (f", the last {config.teacher_average} averaged" if config.teacher_average else ""))
    if config.steps:
        parts.append(f"{config.algo} {config.steps:,} steps")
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


def _train_run(config: TrainConfig, checkpointer: Checkpointer, latest: dict | None, device: str) -> TrainResult:
    """The body of :func:`train`, once the run folder is set up: the env, the model, the warm
    start, the run's :class:`~atlatl_marl.learn.run_loop.RunState`, SB3's loop, the model file."""
    from atlatl_marl.learn.model_file import export_model
    from atlatl_marl.learn.run_loop import RunState, TrainingCallback, log, versions

    # the env's stream starts afresh on resume: seed it away from the games already played
    env_seed = config.seed + (latest["step"] if latest else 0)
    env = make_training_env(config, env_seed)
    model = build_model(config, env, device)
    started = time.perf_counter()  # the warm start is part of the run's wall time and --max-minutes
    log(f"atlatl train: {describe_run(config)}; writing {config.out}")
    note = search_note(config)
    if note:
        log(f"note: {note}")
    warm_start = warm_start_model(config, model) if latest is None and config.demonstrations else None
    if latest is not None:
        keep_demonstrations(config, model)
    state = RunState(next_eval=config.eval_every, next_checkpoint=config.checkpoint_every)
    if latest is not None:
        state.resume_from(checkpointer.restore(model))
    state.start_clock(started if warm_start else time.perf_counter(), config.max_minutes)

    def evaluation(trained) -> dict:
        return evaluate(config, trained, config.eval_games, config.seed + EVAL_SEED_OFFSET)

    teacher = None
    if config.has_teacher and state.teacher_round < config.teacher_rounds and not state.out_of_time():
        from atlatl_marl.learn.teacher import learn_from_teacher

        writer = None
        if config.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            writer = SummaryWriter(os.path.join(config.out, TENSORBOARD_DIR, TEACHER_LOG))

        def record(labels: int, scalars: dict) -> None:
            for name, value in scalars.items():
                writer.add_scalar(name, value, labels)
            writer.flush()

        try:
            teacher = learn_from_teacher(config, model, state, env_kwargs(config),
                                         (lambda: evaluation(model)) if config.eval_games else None,
                                         lambda: checkpointer.save(model, state.saved()), log,
                                         record if writer is not None else None)
        finally:
            if writer is not None:
                writer.close()
    remaining = config.steps - int(model.num_timesteps)
    if remaining > 0 and state.out_of_time():
        state.stopped_at_time_limit = True  # the time was used up before DQN's first step
    elif remaining > 0:
        tb_name = config.algo.upper().replace("-", "_")
        model.learn(total_timesteps=remaining, callback=TrainingCallback(config, checkpointer, state, evaluation),
                    reset_num_timesteps=latest is None, tb_log_name=tb_name)
    wall = state.wall_seconds()
    final_eval = None
    if config.eval_games:
        last = state.evaluations[-1] if state.evaluations else None
        if last is not None and last["step"] == int(model.num_timesteps):
            final_eval = last  # taken at the last rollout end, one gradient step before the end
        else:
            final_eval = evaluate(config, model, config.eval_games, config.seed + EVAL_SEED_OFFSET)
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
        "warm_start": warm_start, "teacher": teacher,
        "evaluations": state.evaluations, "final_evaluation": final_eval,
        "versions": versions(), "trained_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    write_metadata(config.out, metadata)
    env.close()
    return TrainResult(config.out, model_path, metadata)
