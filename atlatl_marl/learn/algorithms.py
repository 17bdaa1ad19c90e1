"""The learning algorithms by name: what ``--algo`` chooses among, as the policies' registry holds
the policies.

Each algorithm is one module (:mod:`.dqn`, :mod:`.ppo`, :mod:`.teacher`) that registers an
:class:`Algorithm`: its settings section (a dataclass of :func:`atlatl_marl.settings.setting`
fields that :class:`~atlatl_marl.learn.config.TrainConfig` takes in), how it checks them, builds
its model and runs, and what the model file says of it. :func:`atlatl_marl.learn.train.train`
sets the run up (folder, env, clock, checkpoints), hands the algorithm a :class:`Run`, and writes
the model file and ``model.json``; nothing outside the algorithm's module compares its name.
A new algorithm registers itself the same way, from anywhere (``tests/test_extend_learning.py``
registers a toy one). Nothing here imports torch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable

from atlatl_marl.settings import setting

#: Bounds on the numbers of a run that reach memory or time, far above what any run here needs:
#: 10^10 steps is months of training; 65,536 is SB3's largest sensible batch.
MAX_STEPS = 10**10
MAX_BATCH = 65_536


@dataclass(kw_only=True)
class ReturnSettings:
    """The settings of the algorithms that learn from their own play by gradient steps (DQN,
    MaskablePPO): a section of its own, so that each of them takes it in."""

    TITLE = "learning from its own play"

    learning_rate: float = setting("--lr", default=2e-4, minimum=1e-12, maximum=1.0, hyperparameter=True, help="learning rate")
    batch_size: int = setting("--batch-size", default=64, minimum=1, maximum=MAX_BATCH, hyperparameter=True, help="minibatch size")
    gamma: float = setting("--gamma", default=0.93, minimum=0.0, maximum=1.0, hyperparameter=True, help="discount factor")

    @staticmethod
    def check_section(config) -> None:
        """Nothing to check beyond each field's bounds."""


@dataclass
class Run:
    """What the training run hands an algorithm's ``run``: the config, the model ``build``
    made, the env, the run's clock and counters (:class:`~atlatl_marl.learn.run_loop.RunState`),
    its checkpointer, ``latest`` (the checkpoint resumed from, None for a fresh run),
    ``evaluate(model)`` (one evaluation's dict), ``log(line)``, the run's TensorBoard folder
    (None: no logs) and the learner's env as :class:`~atlatl_marl.envs.single_agent.SingleAgentEnv`
    takes it (for algorithms that play games of their own)."""

    config: Any
    model: Any
    env: Any
    state: Any
    checkpointer: Any
    latest: dict | None
    evaluate: Callable[[Any], dict]
    log: Callable[[str], None]
    tensorboard: str | None
    env_kwargs: dict = field(default_factory=dict)  # the learner's env, as SingleAgentEnv takes it
    started: float = 0.0  # when the run's clock started (perf_counter), its warm start included


def _no_check(config) -> str | None:
    return None


@dataclass(frozen=True)
class Algorithm:
    """One learning algorithm.

    ``settings``: its settings section (a dataclass whose fields TrainConfig takes in; None: only
    the settings every run has). ``sections(config)``: the sections a run of this config uses
    (by default ``settings`` alone); only their fields go into ``run.json`` and ``model.json``.
    ``check(config)``: raise :class:`~atlatl_marl.settings.SettingError` for settings that cannot
    work together (when the config is made). ``preflight(config)``: the same for a run that
    would learn nothing (when it starts), or a one-line warning to print. ``build(config,
    env, device)``: the model. ``run(run)``: train it; returns what ``model.json`` keeps of the
    algorithm's own (None: nothing). ``describe(config)``: its part of the run's start line.
    ``summary(metadata)``: the lines ``atlatl train`` prints once it is done.
    ``activation``, ``masked``: what its model file says of the network (``tanh``/``relu``;
    whether play masks the illegal actions' values). ``in_sweeps``: ``atlatl sweep --algo``
    offers it (its cells set DQN's learning start).
    """

    name: str
    help: str
    build: Callable
    run: Callable[[Run], dict | None]
    settings: type | None = None
    sections: Callable[[Any], tuple] | None = None
    check: Callable[[Any], str | None] = _no_check
    preflight: Callable[[Any], str | None] = _no_check
    describe: Callable[[Any], str] | None = None
    summary: Callable[[dict], list] | None = None
    activation: str = "relu"
    masked: bool = True
    in_sweeps: bool = True
    extra: dict = field(default_factory=dict)

    def sections_of(self, config) -> tuple:
        if self.sections is not None:
            return tuple(self.sections(config))
        return () if self.settings is None else (self.settings,)

    def setting_names(self, config) -> set:
        """The names of the settings of this algorithm's sections that a run of ``config`` uses."""
        return {f.name for section in self.sections_of(config) for f in dataclasses.fields(section)}


#: Every algorithm by name, in the order registered (the built-ins first).
ALGORITHMS: dict[str, Algorithm] = {}


def register_algorithm(algorithm: Algorithm, replace: bool = False) -> Algorithm:
    """Add ``algorithm`` under its name (ValueError for a name taken, unless ``replace``)."""
    if algorithm.name in ALGORITHMS and not replace:
        raise ValueError(f"an algorithm {algorithm.name!r} is registered already")
    ALGORITHMS[algorithm.name] = algorithm
    return algorithm


def unregister_algorithm(name: str) -> None:
    """Take the algorithm ``name`` out again (a test's toy one)."""
    ALGORITHMS.pop(name, None)


def algorithm_names() -> tuple:
    """The names ``--algo`` takes: the registry's, as it is when asked."""
    return tuple(ALGORITHMS)


def sweep_algorithm_names() -> tuple:
    """The names ``atlatl sweep --algo`` takes."""
    return tuple(name for name, entry in ALGORITHMS.items() if entry.in_sweeps)


def algorithm(name: str) -> Algorithm:
    """The algorithm registered as ``name`` (KeyError with the names there are)."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise KeyError(f"no algorithm {name!r} (there are {', '.join(ALGORITHMS)})") from None


__all__ = ["ALGORITHMS", "MAX_BATCH", "MAX_STEPS", "Algorithm", "ReturnSettings", "Run", "algorithm", "algorithm_names",
           "register_algorithm", "sweep_algorithm_names", "unregister_algorithm"]
