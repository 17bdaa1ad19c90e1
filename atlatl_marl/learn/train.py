"""``atlatl train``: the paper's DQN against Pass-Agg, with checkpoints, resume and a metadata JSON.

By default this is the paper's experiment at a smaller budget: a DQN learner plays blue on the
paper's generated boards against Pass-Agg, with the paper's hyperparameters (learning rate 2e-4,
buffer 1e6, learning starts 10k, batch 64, gamma 0.93, target update 1000, epsilon 1.0 -> 0.01
over the whole run, train every 4 steps, 1 gradient step) and its hex residual network.
Options go beyond it: masked DQN, MaskablePPO, frame stacking, the small CPU network.

A run directory holds::

    run.json            the run's configuration (``--resume`` reads it back)
    model.pt            the trained policy: weights only (``dqn:DIR/model.pt`` plays it)
    model.json          how it was trained: observation, board, network, steps, versions, evaluations
    tb/                 TensorBoard logs (score, evaluation, loss, exploration)
    checkpoints/        latest.json, the latest checkpoint and the replay buffer in chunks

Checkpoints are written atomically (write, then rename, then point ``latest.json`` at them), so a
run killed at any moment, SIGKILL included, resumes from its last checkpoint with ``--resume``.
Each checkpoint adds only the transitions gathered since the one before. Resuming continues the
run (same schedule, same step count, the buffer as it was); it is not bit-identical to an
unbroken run, because the environment's and the explorer's random streams start afresh.

torch and Stable-Baselines3 are imported inside the functions, so ``atlatl pit`` starts quickly.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field, fields

from atlatl_marl.cli.help_format import DefaultsHelpFormatter
from atlatl_marl.engine.source import require_one_source

RUN_FILE = "run.json"
MODEL_FILE = "model.pt"
METADATA_FILE = "model.json"
CHECKPOINT_DIR = "checkpoints"
LATEST_FILE = "latest.json"
TENSORBOARD_DIR = "tb"
CHECKPOINT_FORMAT = "atlatl-marl-checkpoint"
ALGOS = ("dqn", "masked-dqn", "maskable-ppo")
#: Evaluation games are drawn from this seed offset plus the run's seed (never trained on).
EVAL_SEED_OFFSET = 10_000
#: Episodes over which the logged training score is averaged.
SCORE_WINDOW = 100


#: Most torch threads chosen by default.
MAX_DEFAULT_THREADS = 4


def default_threads() -> int:
    """Torch threads: half the CPUs, at least 1, at most 4. On a 2-core machine that is 1: with
    2 threads, and anything else running, the small net's training fell from 86 to 19 steps/s
    (oversubscription, SB3 issues 283 and 90)."""
    return max(1, min(MAX_DEFAULT_THREADS, (os.cpu_count() or 1) // 2))


@dataclass
class TrainConfig:
    """Everything a run depends on (saved as ``run.json``)."""

    out: str
    obs: str = "local"
    size: int | None = 3
    scenario: str | None = None
    steps: int = 100_000
    seed: int = 0
    net: str = "paper"
    algo: str = "dqn"
    learner: str = "blue"
    opponent: str = "pass-agg"
    reward: str = "paper"
    interface: str = "paper"
    frame_stack: int = 1
    n_envs: int = 1
    # the paper's DQN hyperparameters
    learning_rate: float = 2e-4
    buffer_size: int = 1_000_000
    learning_starts: int = 10_000
    batch_size: int = 64
    gamma: float = 0.93
    target_update_interval: int = 1000
    exploration_initial_eps: float = 1.0
    exploration_final_eps: float = 0.01
    exploration_fraction: float = 1.0
    train_freq: int = 4
    gradient_steps: int = 1
    net_arch: list = field(default_factory=lambda: [64, 64])
    # MaskablePPO's rollout length (its other settings are sb3-contrib's defaults)
    ppo_n_steps: int = 2048
    # bookkeeping
    checkpoint_every: int = 10_000
    eval_every: int = 10_000
    eval_games: int = 200
    eval_batch: int = 256
    device: str = "auto"
    threads: int = field(default_factory=default_threads)
    progress: bool = True
    tensorboard: bool = True

    def __post_init__(self):
        require_one_source(self.size, self.scenario)
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {ALGOS}, got {self.algo!r}")
        if self.steps < 1 or self.frame_stack < 1 or self.n_envs < 1:
            raise ValueError("steps, frame_stack and n_envs must be at least 1")

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


# --- building blocks ----------------------------------------------------------------------------

def resolve_device(device: str) -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: torch sees no CUDA device")
    return device


def env_kwargs(config: TrainConfig) -> dict:
    kw = dict(learner=config.learner, opponent=config.opponent, observation=config.obs,
              reward=config.reward, interface=config.interface)
    if config.scenario is not None:
        kw["scenario"] = config.scenario
    else:
        kw["size"] = config.size
    return kw


def make_training_env(config: TrainConfig, seed: int):
    from atlatl_marl.envs.single_agent import make_vec_env

    return make_vec_env(config.n_envs, seed=seed, stack=config.frame_stack, **env_kwargs(config))


def build_model(config: TrainConfig, env, device: str):
    """The SB3 algorithm object of a config, on ``env``."""
    from atlatl_marl.learn.nets import NETS

    policy_kwargs = dict(features_extractor_class=NETS[config.net], normalize_images=False)
    tb = os.path.join(config.out, TENSORBOARD_DIR) if config.tensorboard else None
    if config.algo == "maskable-ppo":
        from sb3_contrib import MaskablePPO

        policy_kwargs["net_arch"] = dict(pi=list(config.net_arch), vf=list(config.net_arch))
        return MaskablePPO("MlpPolicy", env, learning_rate=config.learning_rate, gamma=config.gamma,
                           n_steps=config.ppo_n_steps, batch_size=config.batch_size, seed=config.seed,
                           policy_kwargs=policy_kwargs, tensorboard_log=tb, device=device, verbose=0)
    from stable_baselines3 import DQN

    from atlatl_marl.learn.masked_dqn import MaskedDQN

    cls = MaskedDQN if config.algo == "masked-dqn" else DQN
    policy_kwargs["net_arch"] = list(config.net_arch)
    # A buffer larger than the run never fills: cap it there and allocate no more than is used.
    buffer_size = max(1, min(config.buffer_size, config.steps))
    return cls("MlpPolicy", env, learning_rate=config.learning_rate, buffer_size=buffer_size,
               learning_starts=config.learning_starts, batch_size=config.batch_size, gamma=config.gamma,
               target_update_interval=config.target_update_interval,
               exploration_initial_eps=config.exploration_initial_eps,
               exploration_final_eps=config.exploration_final_eps,
               exploration_fraction=config.exploration_fraction, train_freq=config.train_freq,
               gradient_steps=config.gradient_steps, seed=config.seed, policy_kwargs=policy_kwargs,
               tensorboard_log=tb, device=device, verbose=0)


def model_config(config: TrainConfig, model) -> dict:
    """The config stored in a model file (see :mod:`atlatl_marl.learn.model_file`)."""
    shape = [int(s) for s in model.observation_space.shape]
    return {"algo": config.algo, "observation": config.obs, "obs_shape": shape,
            "frame_stack": int(config.frame_stack), "n_actions": int(model.action_space.n),
            "net": config.net, "net_arch": [int(a) for a in config.net_arch],
            "activation": "tanh" if config.algo == "maskable-ppo" else "relu",
            "extractor_kwargs": {}, "masked": config.algo != "dqn", "interface": config.interface}


def inference_state_dict(model) -> dict:
    """The weights of the acting network under :class:`~atlatl_marl.nets.ActionValueNet`'s keys."""
    if hasattr(model, "q_net"):  # DQN: SB3's QNetwork has those keys already
        return dict(model.q_net.state_dict())
    policy = model.policy  # MaskablePPO: shared extractor, the actor's MLP, then the action head
    state = {f"features_extractor.{k}": v for k, v in policy.features_extractor.state_dict().items()}
    policy_net = policy.mlp_extractor.policy_net
    state.update({f"q_net.{k}": v for k, v in policy_net.state_dict().items()})
    head = len(policy_net)
    state.update({f"q_net.{head}.{k}": v for k, v in policy.action_net.state_dict().items()})
    return state


def current_policy(config: TrainConfig, model):
    """The model's current greedy policy as a :class:`atlatl_marl.learn.model_policy.ModelPolicy` (weights copied)."""
    from atlatl_marl.learn.model_file import build_network
    from atlatl_marl.learn.model_policy import ModelPolicy

    cfg = model_config(config, model)
    net = build_network(cfg)
    net.load_state_dict(inference_state_dict(model))
    net.to(model.device).eval()
    policy = ModelPolicy(network=net, config=cfg, device=str(model.device))
    return policy


def evaluation_source(config: TrainConfig):
    from atlatl_marl.play import ScenarioSource
    from atlatl_marl.engine.scenario import load_scenario

    if config.scenario is not None:
        return ScenarioSource(scenario=load_scenario(config.scenario))
    return ScenarioSource(size=config.size)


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


def versions() -> dict:
    import gymnasium
    import numpy
    import pettingzoo
    import stable_baselines3
    import torch

    from atlatl_marl import __version__

    out = {"atlatl_marl": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
           "torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
           "gymnasium": gymnasium.__version__, "pettingzoo": pettingzoo.__version__}
    try:
        import sb3_contrib

        out["sb3_contrib"] = sb3_contrib.__version__
    except ImportError:  # pragma: no cover - optional
        pass
    return out


def _write_json(path: str, data) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2, sort_keys=True)
        f.write("\n")
    os.replace(tmp, path)


# --- checkpoints ----------------------------------------------------------------------------------

REPLAY_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts",
                 "next_action_masks")


class Checkpointer:
    """Atomic checkpoints of the learner, the optimiser, the counters and the replay buffer.

    The buffer is saved in chunks: each checkpoint writes only the rows added since the last
    one, and names the chunks it depends on, so a chunk written after it is ignored on resume.
    Everything is read back with ``torch.load(weights_only=True)`` and ``np.load(allow_pickle=False)``.
    """

    def __init__(self, out: str):
        self.dir = os.path.join(out, CHECKPOINT_DIR)
        os.makedirs(self.dir, exist_ok=True)
        self.chunks: list[dict] = []  # {"file", "start", "stop"} rows of the buffer
        self.rows_saved = 0

    def latest(self) -> dict | None:
        path = os.path.join(self.dir, LATEST_FILE)
        if not os.path.exists(path):
            return None
        with open(path) as f:
            return json.load(f)

    def save(self, model, extra: dict) -> str:
        import numpy as np
        import torch

        buffer = getattr(model, "replay_buffer", None)
        if buffer is not None:
            rows = int(model.num_timesteps) // model.n_envs
            start = max(self.rows_saved, rows - buffer.buffer_size)
            if rows > start:
                index = np.arange(start, rows) % buffer.buffer_size
                name = f"replay-{start:010d}-{rows:010d}.npz"
                arrays = {a: getattr(buffer, a)[index] for a in REPLAY_ARRAYS if hasattr(buffer, a)}
                tmp = os.path.join(self.dir, name + ".tmp.npz")
                np.savez_compressed(tmp, **arrays)
                os.replace(tmp, os.path.join(self.dir, name))
                self.chunks.append({"file": name, "start": start, "stop": rows})
                self.rows_saved = rows
            # chunks wholly overwritten since are no longer needed
            self.chunks = [c for c in self.chunks if c["stop"] > rows - buffer.buffer_size]
        step = int(model.num_timesteps)
        name = f"step-{step:010d}.pt"
        payload = {
            "format": CHECKPOINT_FORMAT, "num_timesteps": step,
            "n_calls": int(getattr(model, "_n_calls", 0)), "n_updates": int(getattr(model, "_n_updates", 0)),
            "episode_num": int(getattr(model, "_episode_num", 0)),
            "policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict(),
            "extra": json.dumps(extra),
        }
        tmp = os.path.join(self.dir, name + ".tmp")
        torch.save(payload, tmp)
        os.replace(tmp, os.path.join(self.dir, name))
        _write_json(os.path.join(self.dir, LATEST_FILE),
                    {"checkpoint": name, "step": step, "chunks": self.chunks, "rows": self.rows_saved})
        self._prune(keep={name, *(c["file"] for c in self.chunks)})
        return name

    def _prune(self, keep: set) -> None:
        for entry in os.listdir(self.dir):
            if entry != LATEST_FILE and entry not in keep:
                try:
                    os.remove(os.path.join(self.dir, entry))
                except FileNotFoundError:  # pragma: no cover - raced with nothing we start
                    pass

    def restore(self, model) -> dict:
        """Load the latest checkpoint into ``model``; returns the extra state saved with it."""
        import numpy as np
        import torch

        latest = self.latest()
        if latest is None:
            raise FileNotFoundError(f"no checkpoint in {self.dir}")
        payload = torch.load(os.path.join(self.dir, latest["checkpoint"]), map_location=model.device,
                             weights_only=True)
        if payload.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{latest['checkpoint']} is not a checkpoint of this tool")
        model.policy.load_state_dict(payload["policy"])
        model.policy.optimizer.load_state_dict(payload["optimizer"])
        model.num_timesteps = int(payload["num_timesteps"])
        if hasattr(model, "_n_calls"):
            model._n_calls = int(payload["n_calls"])
        model._n_updates = int(payload["n_updates"])
        model._episode_num = int(payload["episode_num"])
        buffer = getattr(model, "replay_buffer", None)
        if buffer is not None:
            for chunk in latest["chunks"]:
                with np.load(os.path.join(self.dir, chunk["file"]), allow_pickle=False) as data:
                    index = np.arange(chunk["start"], chunk["stop"]) % buffer.buffer_size
                    for a in REPLAY_ARRAYS:
                        if a in data.files and hasattr(buffer, a):
                            getattr(buffer, a)[index] = data[a]
            rows = int(latest["rows"])
            buffer.pos = rows % buffer.buffer_size
            buffer.full = rows >= buffer.buffer_size
            self.chunks = list(latest["chunks"])
            self.rows_saved = rows
        return json.loads(payload["extra"])


# --- the callback ---------------------------------------------------------------------------------

#: Steps between returns of freed memory to the system (see :func:`release_free_memory`).
MALLOC_TRIM_EVERY = 250


def release_free_memory() -> None:
    """Hand memory that torch has freed back to the operating system (glibc only).

    Training allocates and frees multi-megabyte activations at every gradient step; glibc keeps
    the freed blocks in its heap, and a run's resident memory grew without bound (4.3 GB after
    8,000 steps of the small net at L = 7, 14 GB later on). ``malloc_trim`` releases them.
    """
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: nothing to do
        pass


def make_callback(config: TrainConfig, checkpointer: Checkpointer, state: dict):
    """One SB3 callback: progress bar, score logging, periodic evaluation and checkpoints.

    Evaluation and checkpoints happen at the end of a rollout, when the counters, the buffer and
    the networks agree with each other.
    """
    from collections import deque

    import numpy as np
    from stable_baselines3.common.callbacks import BaseCallback

    class TrainingCallback(BaseCallback):
        def _on_training_start(self) -> None:
            self.scores = deque(maxlen=SCORE_WINDOW)
            self.bar = None
            if config.progress:
                from tqdm import tqdm

                self.bar = tqdm(total=config.steps, initial=self.model.num_timesteps, unit="step",
                                desc="train", file=sys.stderr, dynamic_ncols=True)
            self.last_seen = self.model.num_timesteps
            self.next_trim = self.model.num_timesteps + MALLOC_TRIM_EVERY

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"]):
                if done and "final_score" in info:
                    self.scores.append(float(info["final_score"]))
            if self.scores:
                self.logger.record("atlatl/score", float(np.mean(self.scores)))
            if self.bar is not None:
                now = self.model.num_timesteps
                self.bar.update(now - self.last_seen)
                self.last_seen = now
                if now % 500 == 0 and self.scores:
                    post = {"score": f"{np.mean(self.scores):+.1f}"}
                    if hasattr(self.model, "exploration_rate"):
                        post["eps"] = f"{self.model.exploration_rate:.2f}"
                    if state["evaluations"]:
                        post["eval"] = f"{state['evaluations'][-1]['mean']:+.1f}"
                    self.bar.set_postfix(post, refresh=False)
            return True

        def _on_rollout_end(self) -> None:
            now = self.model.num_timesteps
            if now >= self.next_trim:
                self.next_trim = now + MALLOC_TRIM_EVERY
                release_free_memory()
            if config.eval_every and config.eval_games and now >= state["next_eval"]:
                result = evaluate(config, self.model, config.eval_games, config.seed + EVAL_SEED_OFFSET)
                state["evaluations"].append(result)
                state["next_eval"] = now + config.eval_every
                self.logger.record("eval/mean_score", result["mean"])
                self.logger.record("eval/sem", result["sem"])
            if config.checkpoint_every and now >= state["next_checkpoint"]:
                state["next_checkpoint"] = now + config.checkpoint_every
                state["wall_seconds"] = state["wall_before"] + time.perf_counter() - state["started"]
                checkpointer.save(self.model, {k: v for k, v in state.items() if k not in ("started",)})

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()

    return TrainingCallback()


# --- the run --------------------------------------------------------------------------------------

@dataclass
class TrainResult:
    out: str
    model_path: str
    metadata: dict


def train(config: TrainConfig, resume: bool = False) -> TrainResult:
    """Train (or resume) the run ``config.out``; writes the model file and its metadata."""
    import torch

    from policies import make_policy

    make_policy(config.opponent)  # fail fast on a bad name
    torch.set_num_threads(int(config.threads))
    device = resolve_device(config.device)
    os.makedirs(config.out, exist_ok=True)
    run_path = os.path.join(config.out, RUN_FILE)
    checkpointer = Checkpointer(config.out)
    latest = checkpointer.latest() if resume else None
    if not resume:
        _write_json(run_path, asdict(config))
    # the env's stream starts afresh on resume: seed it away from the games already played
    env_seed = config.seed + (latest["step"] if latest else 0)
    env = make_training_env(config, env_seed)
    model = build_model(config, env, device)
    state = {"evaluations": [], "next_eval": config.eval_every, "next_checkpoint": config.checkpoint_every,
             "wall_before": 0.0, "resumes": 0}
    if latest is not None:
        saved = checkpointer.restore(model)
        state.update({k: v for k, v in saved.items() if k in state})
        state["wall_before"] = float(saved.get("wall_seconds", 0.0))
        state["resumes"] = int(saved.get("resumes", 0)) + 1
    state["started"] = time.perf_counter()
    remaining = config.steps - int(model.num_timesteps)
    if remaining > 0:
        tb_name = config.algo.upper().replace("-", "_")
        model.learn(total_timesteps=remaining, callback=make_callback(config, checkpointer, state),
                    reset_num_timesteps=latest is None, tb_log_name=tb_name)
    wall = state["wall_before"] + time.perf_counter() - state["started"]
    final_eval = None
    if config.eval_games:
        last = state["evaluations"][-1] if state["evaluations"] else None
        if last is not None and last["step"] == int(model.num_timesteps):
            final_eval = last  # taken at the last rollout end, one gradient step before the end
        else:
            final_eval = evaluate(config, model, config.eval_games, config.seed + EVAL_SEED_OFFSET)
            state["evaluations"].append(final_eval)

    from atlatl_marl.learn.model_file import save_model

    model_path = os.path.join(config.out, MODEL_FILE)
    save_model(model_path, inference_state_dict(model), model_config(config, model))
    hyper = {k: getattr(config, k) for k in (
        "learning_rate", "buffer_size", "learning_starts", "batch_size", "gamma", "target_update_interval",
        "exploration_initial_eps", "exploration_final_eps", "exploration_fraction", "train_freq",
        "gradient_steps", "net_arch", "n_envs", "ppo_n_steps")}
    metadata = {
        "model_file": MODEL_FILE, "algo": config.algo, "obs": config.obs, "size": config.size,
        "scenario": config.scenario, "net": config.net, "steps": int(model.num_timesteps),
        "seed": config.seed, "learner": config.learner, "opponent": config.opponent,
        "reward": config.reward, "interface": config.interface, "frame_stack": config.frame_stack,
        "hyperparameters": hyper, "device": device, "threads": int(config.threads),
        "wall_seconds": round(wall, 2), "steps_per_second": round(config.steps / wall, 1) if wall > 0 else None,
        "resumes": state["resumes"], "evaluations": state["evaluations"], "final_evaluation": final_eval,
        "versions": versions(), "trained_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    _write_json(os.path.join(config.out, METADATA_FILE), metadata)
    env.close()
    return TrainResult(config.out, model_path, metadata)


# --- the command line ---------------------------------------------------------------------------

def _default_out(args) -> str:
    where = f"L{args.size}" if args.scenario is None else os.path.splitext(os.path.basename(args.scenario))[0]
    return os.path.join("runs", f"{args.algo}-{args.obs}-{args.net}-{where}-seed{args.seed}")


def add_parser(subparsers) -> None:
    defaults = TrainConfig(out="")
    p = subparsers.add_parser(
        "train", help="train a DQN (the paper's) or MaskablePPO learner against a policy",
        description="Train a learner on the single-agent wrapper against an opponent policy "
                    "(Pass-Agg by default) with the paper's DQN hyperparameters. Writes DIR/model.pt "
                    "(play it with --blue dqn:DIR/model.pt), DIR/model.json, TensorBoard logs and "
                    "checkpoints; --resume continues a killed run from its last checkpoint.",
        formatter_class=DefaultsHelpFormatter)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--size", "-L", type=int, default=None, metavar="L",
                       help="the paper's generated L x L boards (default 3)")
    where.add_argument("--scenario", metavar="FILE", help="one Atlatl .scn scenario file")
    p.add_argument("--obs", choices=("local", "global"), default=defaults.obs, help="observation")
    p.add_argument("--net", choices=("paper", "small"), default=defaults.net, help="network")
    p.add_argument("--algo", choices=ALGOS, default=defaults.algo,
                   help="dqn is the paper's; masked-dqn masks greedy, exploration and target")
    p.add_argument("--steps", type=int, default=defaults.steps, help="learner decisions to train for")
    p.add_argument("--seed", type=int, default=defaults.seed, help="seed of the run")
    p.add_argument("--learner", choices=("blue", "red"), default=defaults.learner, help="learner's faction")
    p.add_argument("--opponent", default=defaults.opponent, help="opponent policy name")
    p.add_argument("--reward", choices=("paper", "atlatl", "raw"), default=defaults.reward,
                   help="paper's engineered reward, Atlatl's variant, or the raw score delta")
    p.add_argument("--interface", choices=("paper", "free"), default=defaults.interface,
                   help="paper: each unit once per phase in unit order; free: every rules decision")
    p.add_argument("--frame-stack", type=int, default=defaults.frame_stack, metavar="K",
                   help="stack the last K observations (SuperSuit) on the channel axis")
    p.add_argument("--envs", type=int, default=defaults.n_envs, help="envs stepped in lockstep")
    p.add_argument("--lr", type=float, default=defaults.learning_rate, help="learning rate")
    p.add_argument("--buffer", type=int, default=defaults.buffer_size,
                   help="replay buffer size (capped at --steps, which it could never exceed)")
    p.add_argument("--learning-starts", type=int, default=defaults.learning_starts, help="random steps first")
    p.add_argument("--batch-size", type=int, default=defaults.batch_size, help="minibatch size")
    p.add_argument("--gamma", type=float, default=defaults.gamma, help="discount factor")
    p.add_argument("--target-update", type=int, default=defaults.target_update_interval,
                   help="steps between target network updates")
    p.add_argument("--exploration-fraction", type=float, default=defaults.exploration_fraction,
                   help="share of the run over which epsilon decays")
    p.add_argument("--final-eps", type=float, default=defaults.exploration_final_eps, help="final epsilon")
    p.add_argument("--train-freq", type=int, default=defaults.train_freq, help="steps between updates")
    p.add_argument("--checkpoint-every", type=int, default=defaults.checkpoint_every, help="steps (0: never)")
    p.add_argument("--eval-every", type=int, default=defaults.eval_every, help="steps (0: never)")
    p.add_argument("--eval-games", type=int, default=defaults.eval_games, help="games per evaluation")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default=defaults.device, help="torch device")
    p.add_argument("--threads", type=int, default=defaults.threads, help="torch threads")
    p.add_argument("--out", metavar="DIR", help="run directory (default runs/ALGO-OBS-NET-L-seedS)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--no-tensorboard", action="store_true", help="write no TensorBoard logs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_train)


def run_train(args) -> int:
    from atlatl_marl.cli import CommandError

    if args.resume:
        if not args.out:
            raise CommandError("--resume needs --out DIR of the run to continue")
        run_path = os.path.join(args.out, RUN_FILE)
        if not os.path.exists(run_path):
            raise CommandError(f"{args.out} holds no {RUN_FILE}: nothing to resume")
        with open(run_path) as f:
            config = TrainConfig.from_dict(json.load(f))
        config.threads, config.progress = args.threads, not args.no_progress
        if not Checkpointer(config.out).latest():
            print(f"atlatl train: no checkpoint in {args.out} yet; starting the run again", file=sys.stderr)
    else:
        if args.size is None and args.scenario is None:
            args.size = 3
        out = args.out or _default_out(args)
        if os.path.exists(os.path.join(out, RUN_FILE)):
            raise CommandError(f"{out} already holds a run: use --resume, or another --out")
        try:
            config = TrainConfig(
                out=out, obs=args.obs, size=args.size, scenario=args.scenario, steps=args.steps,
                seed=args.seed, net=args.net, algo=args.algo, learner=args.learner, opponent=args.opponent,
                reward=args.reward, interface=args.interface, frame_stack=args.frame_stack,
                n_envs=args.envs, learning_rate=args.lr, buffer_size=args.buffer,
                learning_starts=args.learning_starts, batch_size=args.batch_size, gamma=args.gamma,
                target_update_interval=args.target_update, exploration_fraction=args.exploration_fraction,
                exploration_final_eps=args.final_eps, train_freq=args.train_freq,
                checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
                eval_games=args.eval_games, device=args.device, threads=args.threads,
                progress=not args.no_progress, tensorboard=not args.no_tensorboard)
        except ValueError as exc:
            raise CommandError(str(exc)) from None
    try:
        result = train(config, resume=args.resume)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    meta = result.metadata
    print(f"trained {meta['algo']} ({meta['net']} net, {meta['obs']} obs) for {meta['steps']} steps "
          f"in {meta['wall_seconds']:.0f} s ({meta['steps_per_second']} steps/s)")
    if meta["final_evaluation"]:
        ev = meta["final_evaluation"]
        print(f"  evaluation: mean score {ev['mean']:+.2f} +- {ev['sem']:.2f} over {ev['games']} games "
              f"against {meta['opponent']}")
    print(f"  model: {result.model_path}  (play it: atlatl pit --blue dqn:{result.model_path} ...)")
    return 0
