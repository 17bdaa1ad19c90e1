"""The training run's configuration, declared once: :class:`TrainConfig`.

Each field says everything about itself in ``dataclasses.field(metadata=...)``, built with
:func:`setting`: its help text, its choices, its command-line flags, its bounds, and whether it
is a hyperparameter (listed in ``model.json``). The ``atlatl train`` command builds its options
from these fields, and the sweep derives its training settings from them (:func:`derived`), so
a setting is never declared twice. Nothing here imports torch or the command line.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import MISSING, dataclass, fields

from atlatl_marl.engine.source import require_one_source
from atlatl_marl.errors import UsageError

ALGOS = ("dqn", "masked-dqn", "maskable-ppo")
#: Most torch threads chosen by default.
MAX_DEFAULT_THREADS = 4


def default_threads() -> int:
    """Torch threads: half the CPUs, at least 1, at most 4. On a 2-core machine that is 1: with
    2 threads, and anything else running, the small net's training fell from 86 to 19 steps/s
    (oversubscription, SB3 issues 283 and 90)."""
    return max(1, min(MAX_DEFAULT_THREADS, (os.cpu_count() or 1) // 2))


def setting(*flags: str, default=MISSING, default_factory=MISSING, help: str | None = None,
            choices: tuple | None = None, metavar: str | None = None, parse=None, minimum: int | None = None,
            cli_default=MISSING, group: str | None = None, hyperparameter: bool = False,
            invocation: bool = False, **extra):
    """A config field and its description, all of it in the field's ``metadata``.

    ``flags``: its command-line option strings (none: not on the command line). ``help``,
    ``choices``, ``metavar``: as for an option of Python's parser. ``parse``: turns the option's text into the value
    (raising ValueError with a one-line message); by default the field's type. ``minimum``: the
    smallest value allowed (checked by :func:`check_settings` and on the command line).
    ``cli_default``: the option's default where it is not the field's. ``group``: fields of one
    group are mutually exclusive options, and take their defaults when none is given; the group
    ``"scenario"`` (fields ``size`` and ``scenario``) is the shared ``--size L | --scenario FILE``.
    A boolean field is a switch (``--no-x`` for one that defaults to True). ``hyperparameter``:
    listed among the run's hyperparameters. ``invocation``: a setting of this invocation, not of
    the run (``--resume`` takes it from the command line, not from the saved run).
    """
    meta = {"flags": tuple(flags), "help": help, "choices": choices, "metavar": metavar, "parse": parse,
            "minimum": minimum, "group": group, "hyperparameter": hyperparameter, "invocation": invocation,
            **extra}
    if cli_default is not MISSING:
        meta["cli_default"] = cli_default
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


def field_default(cls, name: str):
    """The default value of ``cls``'s field ``name`` (MISSING when it has none)."""
    f = {f.name: f for f in fields(cls)}[name]
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return MISSING


def derived(cls, name: str, *flags: str, **overrides):
    """A field of another config that is ``cls``'s field ``name``: the same description
    (flags, choices, bounds, help, default), with ``overrides`` and ``flags`` replacing parts.
    Its metadata names the source field (``"source_field"``)."""
    source = {f.name: f for f in fields(cls)}[name]
    meta = dict(source.metadata)
    if flags:
        meta["flags"] = tuple(flags)
    default = overrides.pop("default", MISSING)
    if default is MISSING:
        default = field_default(cls, name)
    unknown = set(overrides) - set(meta) - {"cli_default"}
    if unknown:
        raise TypeError(f"unknown setting description(s) {sorted(unknown)}")
    meta.update(overrides, source_field=name)
    return dataclasses.field(default=default, metadata=meta)


def check_settings(config) -> None:
    """UsageError unless every field of ``config`` is within its declared choices and bounds."""
    for f in fields(config):
        value = getattr(config, f.name)
        choices, minimum = f.metadata.get("choices"), f.metadata.get("minimum")
        if choices is not None and value not in choices:
            raise UsageError(f"{f.name} must be one of {', '.join(map(str, choices))}, got {value!r}")
        if minimum is not None and value is not None and value < minimum:
            raise UsageError(f"{f.name} must be at least {minimum}, got {value}")


@dataclass(kw_only=True)
class TrainConfig:
    """Everything a run depends on (saved as ``run.json``). The fields are in the order the
    command line lists them."""

    size: int | None = setting(default=3, group="scenario", minimum=3, help="the paper's generated L x L boards")
    scenario: str | None = setting(default=None, group="scenario", help="one Atlatl .scn scenario file")
    obs: str = setting("--obs", default="local", choices=("local", "global"), help="observation")
    net: str = setting("--net", default="paper", choices=("paper", "small"), help="network")
    algo: str = setting("--algo", default="dqn", choices=ALGOS,
                        help="dqn is the paper's; masked-dqn masks greedy, exploration and target")
    steps: int = setting("--steps", default=100_000, minimum=1, help="learner decisions to train for")
    seed: int = setting("--seed", default=0, help="seed of the run")
    learner: str = setting("--learner", default="blue", choices=("blue", "red"), help="learner's faction")
    opponent: str = setting("--opponent", default="pass-agg", help="opponent policy name")
    reward: str = setting("--reward", default="paper", choices=("paper", "atlatl", "raw"),
                          help="paper's engineered reward, Atlatl's variant, or the raw score delta")
    interface: str = setting("--interface", default="paper", choices=("paper", "free"),
                             help="paper: each unit once per phase in unit order; free: every rules decision")
    frame_stack: int = setting("--frame-stack", default=1, metavar="K", minimum=1,
                               help="stack the last K observations (SuperSuit) on the channel axis")
    n_envs: int = setting("--envs", default=1, minimum=1, hyperparameter=True, help="envs stepped in lockstep")
    # the paper's DQN hyperparameters
    learning_rate: float = setting("--lr", default=2e-4, hyperparameter=True, help="learning rate")
    buffer_size: int = setting("--buffer", default=1_000_000, hyperparameter=True,
                               help="replay buffer size (capped at --steps, which it could never exceed)")
    learning_starts: int = setting("--learning-starts", default=10_000, hyperparameter=True, help="random steps first")
    batch_size: int = setting("--batch-size", default=64, hyperparameter=True, help="minibatch size")
    gamma: float = setting("--gamma", default=0.93, hyperparameter=True, help="discount factor")
    target_update_interval: int = setting("--target-update", default=1000, hyperparameter=True,
                                          help="steps between target network updates")
    exploration_initial_eps: float = setting(default=1.0, hyperparameter=True, help="initial epsilon")
    exploration_fraction: float = setting("--exploration-fraction", default=1.0, hyperparameter=True,
                                          help="share of the run over which epsilon decays")
    exploration_final_eps: float = setting("--final-eps", default=0.01, hyperparameter=True, help="final epsilon")
    train_freq: int = setting("--train-freq", default=4, hyperparameter=True, help="steps between updates")
    gradient_steps: int = setting(default=1, hyperparameter=True, help="gradient steps per update")
    net_arch: list = setting(default_factory=lambda: [64, 64], hyperparameter=True,
                             help="hidden layers of the head")
    # MaskablePPO's rollout length (its other settings are sb3-contrib's defaults)
    ppo_n_steps: int = setting(default=2048, hyperparameter=True, help="MaskablePPO's rollout length")
    # bookkeeping
    checkpoint_every: int = setting("--checkpoint-every", default=10_000, minimum=0, help="steps (0: never)")
    eval_every: int = setting("--eval-every", default=10_000, minimum=0, help="steps (0: never)")
    eval_games: int = setting("--eval-games", default=200, minimum=0, help="games per evaluation")
    eval_batch: int = setting(default=256, minimum=1, help="evaluation games played in lockstep")
    device: str = setting("--device", default="auto", choices=("auto", "cpu", "cuda"), help="torch device")
    threads: int = setting("--threads", default_factory=default_threads, minimum=1, invocation=True,
                           help="torch threads")
    out: str = setting("--out", metavar="DIR", cli_default=None,
                       help="run directory (default runs/ALGO-OBS-NET-L-seedS)")
    tensorboard: bool = setting("--no-tensorboard", default=True, help="write no TensorBoard logs")
    progress: bool = setting("--no-progress", default=True, invocation=True, help="no progress bar")

    def __post_init__(self):
        require_one_source(self.size, self.scenario)
        check_settings(self)

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})

    def hyperparameters(self) -> dict:
        """The learning algorithm's settings (``model.json``'s ``hyperparameters``)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.metadata.get("hyperparameter")}
