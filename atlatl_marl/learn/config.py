"""The training run's configuration, declared once: :class:`TrainConfig`.

Each field says everything about itself in ``dataclasses.field(metadata=...)``, built with
:func:`setting`: its help text, its choices, its command-line flags, its bounds, and whether it
is a hyperparameter (listed in ``model.json``), whether its preset gives it, whether a sweep
passes it on. The ``atlatl train`` command builds its options from these fields, and the sweep
takes the training settings marked ``sweep=True`` as its own (see
:func:`atlatl_marl.sweep.config.with_training_settings`), so a setting is declared once, here.
Errors name the settings as the caller knows them (:class:`SettingError`: field names here,
flags on the command line). Nothing here imports torch or the command line.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import MISSING, dataclass, fields
from typing import Callable

from atlatl_marl.engine.hexgrid import MAX_MAP_SIDE
from atlatl_marl.engine.source import require_one_source
from atlatl_marl.errors import UsageError

ALGOS = ("dqn", "masked-dqn", "maskable-ppo")
VEC_ENVS = ("auto", "lockstep", "dummy")
#: MaskablePPO's passes over each rollout (sb3-contrib's default, which training keeps).
PPO_EPOCHS = 10
#: Named sets of the settings that differ between ways of training; a field left at None takes
#: its preset's value. ``paper`` is the paper's DQN exactly (one env, an update every 4 steps,
#: epsilon over the whole run, its residual network). ``lockstep`` spends a CPU's time on
#: learning: masked DQN over 64 games stepped in one compiled call and acted in one forward
#: pass, one batch-64 update per 16 decisions, epsilon over the first fifth of the run, the small
#: network (docs/learning.md has the comparison that chose it).
PRESETS = {
    "search": dict(algo="masked-dqn", net="small", steps=0, n_envs=64, vec_env="auto", buffer_size=300_000,
                   learning_starts=5_000, exploration_fraction=0.2, train_freq=1, gradient_steps=4, ppo_n_steps=128,
                   checkpoint_every=100_000, eval_every=50_000, teacher="flat-mc:rollouts=32",
                   teacher_labels=96_000, teacher_rounds=6, teacher_updates=800, teacher_pool=400_000, interface="free"),
    "lockstep": dict(algo="masked-dqn", net="small", steps=200_000, n_envs=64, vec_env="auto",
                     buffer_size=300_000, learning_starts=5_000, exploration_fraction=0.2, train_freq=1,
                     gradient_steps=4, ppo_n_steps=128, checkpoint_every=100_000, eval_every=50_000, teacher="none",
                     teacher_labels=0, teacher_rounds=1, teacher_updates=0, teacher_pool=400_000, interface="paper"),
    "paper": dict(algo="dqn", net="paper", steps=100_000, n_envs=1, vec_env="dummy", buffer_size=1_000_000,
                  learning_starts=10_000, exploration_fraction=1.0, train_freq=4, gradient_steps=1,
                  ppo_n_steps=2048, checkpoint_every=10_000, eval_every=10_000, teacher="none", teacher_labels=0,
                  teacher_rounds=1, teacher_updates=0, teacher_pool=400_000, interface="paper"),
}
#: The sides the search preset's last settings were measured on, as one model on all of them.
SEARCH_MIXED_SIDES = (6, 12)
#: A preset's values that change with the board, as (smallest side, largest side, values): they
#: replace the preset's own on generated boards of those sides (every size of a mixed run within
#: them). The search preset's 6 rounds of 96,000 labels are measured at L = 3; at L = 4 and 5 the
#: best measured are 30 rounds of 480,000, 20-26 minutes a run; at L = 6..12, one model on all
#: seven sizes from 12 rounds of 70,000 labels of a cheaper search, 29 minutes (docs/learning.md;
#: smaller first rounds there fitted a few thousand labels a size, overfitted, and fell apart).
PRESETS_BY_SIDE = {
    "search": ((4, 5, dict(teacher_labels=480_000, teacher_rounds=30)),
               (*SEARCH_MIXED_SIDES, dict(teacher="flat-mc:rollouts=8", teacher_labels=840_000, teacher_rounds=12,
                                          teacher_updates=2000, teacher_pool=900_000))),
}
def run_buffer(buffer_size: int, steps: int) -> int:
    """The replay buffer a run of ``steps`` allocates and records: no larger than the run, since a
    larger one never fills, and at least one row."""
    return max(1, min(buffer_size, steps))


#: The teacher setting that means none.
NO_TEACHER = "none"
#: Most labels a run collects, rounds it makes and labels it keeps: a pool of 2M local
#: observations is 3.5 GB of float16.
MAX_TEACHER_LABELS = 10**8
MAX_TEACHER_ROUNDS = 10_000
MAX_TEACHER_POOL = 2_000_000
#: Most torch threads chosen by default.
MAX_DEFAULT_THREADS = 4


def preset_values(preset: str, sides=None) -> dict:
    """The settings ``preset`` gives a run on generated boards of the sides ``sides`` (an
    iterable of ints; None: a scenario file), :data:`PRESETS_BY_SIDE` included."""
    values = dict(PRESETS[preset])
    sides = tuple(sides or ())
    for low, high, changes in PRESETS_BY_SIDE.get(preset, ()):
        if sides and all(low <= side <= high for side in sides):
            values.update(changes)
    return values


def _as_field(name: str, value=MISSING) -> str:
    return name if value is MISSING else f"{name}={value}"


class SettingError(UsageError):
    """A usage error about settings, in the caller's terms: ``str()`` names them as fields
    (``steps=1280``), :meth:`in_terms` as the caller's own names for them (the command line's
    ``--steps 1280``).

    ``describe(name)`` writes the message; ``name(field)`` or ``name(field, value)`` names a
    setting (with its value)."""

    def __init__(self, describe: Callable[[Callable], str]):
        self.describe = describe
        super().__init__(describe(_as_field))

    def in_terms(self, names: dict) -> str:
        """The message with each setting named by ``names`` (field -> name, e.g. its flag)."""
        def name(field: str, value=MISSING) -> str:
            shown = names.get(field, field)
            return shown if value is MISSING else (f"{shown} {value}" if shown.startswith("-") else f"{shown}={value}")

        return self.describe(name)


def default_threads() -> int:
    """Torch threads: half the CPUs, at least 1, at most 4. On a 2-core machine that is 1: with
    2 threads, and anything else running, the small net's training fell from 86 to 19 steps/s
    (oversubscription, SB3 issues 283 and 90)."""
    return max(1, min(MAX_DEFAULT_THREADS, (os.cpu_count() or 1) // 2))


def positive_minutes(text: str) -> float:
    value = float(text)
    if not value > 0 or value == float("inf"):
        raise ValueError(f"must be a positive number of minutes, got {text}")
    return value


#: Bounds on the numbers of a run that reach memory or time, far above what any run here needs:
#: 10^10 steps is months of training; 1024 lockstep games and a 10M-transition buffer are already
#: tens of GB for the global observation at L = 12; 65,536 is SB3's largest sensible batch.
MAX_STEPS = 10**10
MAX_ENVS = 1024
MAX_BUFFER = 10_000_000
MAX_BATCH = 65_536
#: Frames a run may stack: the paper stacks none; a model file may hold no more (learn/model_file.py).
MAX_FRAME_STACK = 32
#: The longest n-step window: gamma ** 20 is below a quarter at the paper's gamma.
MAX_N_STEP = 20
MAX_EVAL_GAMES = 10**7
#: A run's seed, with room for the offsets added to it (evaluation games, resumed envs) below
#: the 2^32 that SB3's and numpy's legacy seeding accept.
MAX_SEED = 2**31 - 1
#: How a warm start fits the Q-network to the demonstrations (see learn/warm_start.py).
IMITATION_TARGETS = ("ranking", "returns")
#: How learning from a teacher fits the network (see learn/teacher.py).
TEACHER_LOSSES = ("action", "values", "both", "soft")


def setting(*flags: str, default=MISSING, default_factory=MISSING, help: str | None = None,
            choices: tuple | None = None, metavar: str | None = None, parse=None, minimum: int | None = None,
            maximum: float | None = None, cli_default=MISSING, group: str | None = None, hyperparameter: bool = False,
            invocation: bool = False, preset: bool = False, sweep: bool = False, **extra):
    """A config field and its description, all of it in the field's ``metadata``.

    ``flags``: its command-line option strings (none: not on the command line). ``help``,
    ``choices``, ``metavar``: as for an option of Python's parser. ``parse``: turns the option's text into the value
    (raising ValueError with a one-line message); by default the field's type. ``minimum``,
    ``maximum``: the smallest and largest values allowed (checked by :func:`check_settings` and
    on the command line); a maximum keeps a number that reaches memory or time bounded.
    ``cli_default``: the option's default where it is not the field's. ``group``: fields of one
    group are mutually exclusive options, and take their defaults when none is given; the group
    ``"scenario"`` (fields ``size`` and ``scenario``) is the shared ``--size L | --scenario FILE``.
    A boolean field is a switch (``--no-x`` for one that defaults to True). ``hyperparameter``:
    listed among the run's hyperparameters. ``invocation``: a setting of this invocation, not of
    the run (``--resume`` takes it from the command line, not from the saved run). ``preset``:
    left out (None), the preset's value (:data:`PRESETS`, :data:`PRESETS_BY_SIDE`); the field's type is the value's after
    that. ``sweep``: ``atlatl sweep`` takes it too, and passes it on to every training cell.
    """
    if preset:
        default = None
    meta = {"flags": tuple(flags), "help": help, "choices": choices, "metavar": metavar, "parse": parse,
            "minimum": minimum, "maximum": maximum, "group": group, "hyperparameter": hyperparameter, "invocation": invocation,
            "preset": preset, "sweep": sweep, **extra}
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
    Its metadata names the source field (``"source_field"``). For a setting the other config
    renames or gives another default; one it takes as it is needs only ``sweep=True`` here."""
    source = {f.name: f for f in fields(cls)}[name]
    meta = dict(source.metadata)
    if flags:
        meta["flags"] = tuple(flags)
    default = overrides.pop("default", MISSING)
    if default is MISSING:
        default = field_default(cls, name)
    else:
        meta["preset"] = False  # a default of its own, not the preset's
    unknown = set(overrides) - set(meta) - {"cli_default"}
    if unknown:
        raise TypeError(f"unknown setting description(s) {sorted(unknown)}")
    meta.update(overrides, source_field=name, sweep=False)
    return dataclasses.field(default=default, metadata=meta)


def check_settings(config) -> None:
    """SettingError unless every field of ``config`` is within its declared choices and bounds
    (None is a setting left out, to be filled elsewhere)."""
    for f in fields(config):
        value = getattr(config, f.name)
        if value is None:
            continue
        choices, minimum, maximum = (f.metadata.get(k) for k in ("choices", "minimum", "maximum"))
        name = f.name
        if choices is not None and value not in choices:
            raise SettingError(lambda n: f"{n(name)} must be one of {', '.join(map(str, choices))}, got {value!r}")
        if minimum is not None and value < minimum:
            raise SettingError(lambda n: f"{n(name)} must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise SettingError(lambda n: f"{n(name)} must be at most {maximum}, got {value}")


def parse_sizes(text: str) -> tuple:
    """``"3-12"``, ``"3,5,8"``, ``"3..5 8"``: the sorted board sizes named."""
    out = []
    try:
        for part in text.replace(",", " ").split():
            if "-" in part or ".." in part:
                a, b = part.replace("..", "-").split("-")
                if not 3 <= int(a) <= int(b) <= MAX_MAP_SIDE:  # before the range is built (3-10**8 was 5 GB)
                    raise ValueError(part)
                out.extend(range(int(a), int(b) + 1))
            else:
                out.append(int(part))
    except ValueError:
        out = []
    return check_sizes(out)


def check_sizes(sizes) -> tuple:
    """``sizes`` (integers) sorted and without repeats; ValueError unless each is a board side
    the generator draws (3 to MAX_MAP_SIDE)."""
    try:  # each read as the command line reads it, so 3.0 or 3.7 is refused, not rounded
        out = sorted({int(str(size)) for size in sizes})
    except (TypeError, ValueError):
        out = []
    if not out or out[0] < 3 or out[-1] > MAX_MAP_SIDE:
        raise ValueError(f"board sizes are sides L from 3 to {MAX_MAP_SIDE}, e.g. 3-12 or 3,5,8")
    return tuple(out)


@dataclass(kw_only=True)
class TrainConfig:
    """Everything a run depends on (saved as ``run.json``). The fields are in the order the
    command line lists them."""

    size: int | None = setting(default=3, group="scenario", minimum=3, help="the paper's generated L x L boards")
    sizes: tuple | None = setting("--mixed-sizes", default=None, parse=parse_sizes, metavar="SIZES",
                                  help="train one model on generated boards of all these sizes at once, e.g. 3-5 "
                                       "(the local observation and the lockstep env; the games are split evenly "
                                       "among the sizes, and evaluations play --size)")
    scenario: str | None = setting(default=None, group="scenario", help="one Atlatl .scn scenario file")
    preset: str = setting("--preset", default="search", choices=tuple(PRESETS),
                          sweep=True,
                          help="where the settings left out come from: search (learn from a flat "
                               "Monte-Carlo search's labels, expert iteration, no DQN after), lockstep "
                               "(masked DQN over 64 lockstep envs, one update per 16 steps) or paper (the "
                               "paper's DQN, unchanged); each such option lists every preset's value")
    obs: str = setting("--obs", default="local", choices=("local", "global"), help="observation")
    net: str = setting("--net", preset=True, choices=("paper", "small"), help="network")
    algo: str = setting("--algo", preset=True, choices=ALGOS,
                        help="dqn is the paper's; masked-dqn masks greedy, exploration and target")
    steps: int = setting("--steps", preset=True, minimum=0, maximum=MAX_STEPS,
                         help="learner decisions to train for (after the teacher, if any; 0: none, the teacher's "
                              "network as it is)")
    seed: int = setting("--seed", default=0, minimum=0, maximum=MAX_SEED, help="seed of the run")
    learner: str = setting("--learner", default="blue", choices=("blue", "red"), help="learner's faction")
    opponent: str = setting("--opponent", default="pass-agg", help="opponent policy name")
    reward: str = setting("--reward", default="paper", choices=("paper", "atlatl", "raw"),
                          help="paper's engineered reward, Atlatl's variant, or the raw score delta")
    interface: str = setting("--interface", preset=True, choices=("paper", "free"),
                             help="paper: each unit once per phase in unit order (a skip is final for the "
                                  "phase); free: every rules decision (a skipped unit is asked again after "
                                  "another acts, as the searches plan)")
    frame_stack: int = setting("--frame-stack", default=1, metavar="K", minimum=1, maximum=MAX_FRAME_STACK,
                               help="stack the last K observations (SuperSuit) on the channel axis")
    n_envs: int = setting("--envs", preset=True, minimum=1, maximum=MAX_ENVS, hyperparameter=True,
                          help="games stepped together")
    vec_env: str = setting("--vec-env", preset=True, choices=VEC_ENVS,
                           help="lockstep: all games in one compiled call (a built-in opponent, no "
                           "frame stacking); dummy: SB3's DummyVecEnv of single-agent envs; "
                           "auto: lockstep where it can")
    learning_rate: float = setting("--lr", default=2e-4, minimum=1e-12, maximum=1.0, hyperparameter=True, help="learning rate")
    buffer_size: int = setting("--buffer", preset=True, minimum=1, maximum=MAX_BUFFER, hyperparameter=True,
                               help="replay buffer size (capped at --steps)")
    learning_starts: int = setting("--learning-starts", preset=True, minimum=0, hyperparameter=True,
                                   help="random steps before the first update")
    batch_size: int = setting("--batch-size", default=64, minimum=1, maximum=MAX_BATCH, hyperparameter=True, help="minibatch size")
    gamma: float = setting("--gamma", default=0.93, minimum=0.0, maximum=1.0, hyperparameter=True, help="discount factor")
    n_step: int = setting("--n-step", sweep=True, default=1, metavar="N", minimum=1, maximum=MAX_N_STEP, hyperparameter=True,
                          help="DQN's TD target sums N rewards of the game before the target network's "
                               "value, discounted by gamma ** N (n-step returns; 1: the one-step target)")
    target_update_interval: int = setting("--target-update", default=1000, minimum=1, hyperparameter=True,
                                          help="steps between target network updates")
    exploration_initial_eps: float = setting("--initial-eps", sweep=True, default=1.0, minimum=0.0, maximum=1.0, hyperparameter=True,
                                             help="initial epsilon")
    exploration_fraction: float = setting("--exploration-fraction", preset=True, minimum=0.0, maximum=1.0, hyperparameter=True,
                                          help="share of the run over which epsilon decays")
    exploration_final_eps: float = setting("--final-eps", default=0.01, minimum=0.0, maximum=1.0, hyperparameter=True, help="final epsilon")
    demonstrations: int = setting("--demonstrations", sweep=True, default=0, minimum=0, maximum=MAX_BUFFER, hyperparameter=True,
                                  help="Pass-Agg decisions the DQN's Q-network first learns to imitate (0: none; "
                                       "see learn/warm_start.py)")
    imitation_updates: int = setting("--imitation-updates", default=2000, minimum=1, maximum=MAX_STEPS,
                                     hyperparameter=True, help="supervised minibatches of the warm start")
    imitation: str = setting("--imitation", sweep=True, default="ranking", choices=IMITATION_TARGETS, hyperparameter=True,
                             help="how the warm start fits the Q-network: rank Pass-Agg's action first, or fit "
                                  "its Q-value to the return that followed, with a margin over the others")
    imitation_weight: float = setting("--imitation-weight", sweep=True, default=0.0, minimum=0.0, maximum=1000.0,
                                      hyperparameter=True,
                                      help="keep the warm start's margin loss on Pass-Agg's decisions in every "
                                           "masked-DQN update, with this weight (DQfD's lambda; 0: off)")
    imitation_decay_steps: int = setting("--imitation-decay-steps", sweep=True, default=0, minimum=0, maximum=MAX_STEPS,
                                         hyperparameter=True,
                                         help="lower the kept loss's weight linearly to zero over this many "
                                              "steps (0: keep it fixed)")
    teacher: str = setting("--teacher", preset=True, sweep=True, metavar="SPEC", hyperparameter=True,
                           help="first learn from this policy's decisions, rounds of collect-label-fit "
                                "(expert iteration): any policy spec, e.g. flat-mc:rollouts=32, pass-agg, "
                                "model:PATH; none: no teacher (see learn/teacher.py)")
    teacher_labels: int = setting("--teacher-labels", preset=True, sweep=True, minimum=0, maximum=MAX_TEACHER_LABELS,
                                  hyperparameter=True, help="decisions the teacher labels over all rounds")
    teacher_rounds: int = setting("--teacher-rounds", preset=True, sweep=True, minimum=1, maximum=MAX_TEACHER_ROUNDS,
                                  hyperparameter=True,
                                  help="collect-label-fit rounds; the teacher plays the first, the learner the others")
    teacher_updates: int = setting("--teacher-updates", preset=True, sweep=True, minimum=0, maximum=MAX_STEPS, hyperparameter=True,
                                   help="minibatches fitted to the labels in each round")
    teacher_loss: str = setting("--teacher-loss", sweep=True, default="soft", choices=TEACHER_LOSSES, hyperparameter=True,
                                help="fit the teacher's action (cross-entropy), its per-action values where it has "
                                     "them (flat-mc: regression of centred values), both, or soft: cross-entropy "
                                     "onto the softmax of its values, so near-ties count as ties")
    teacher_temperature: float = setting("--teacher-temperature", sweep=True, default=0.3, minimum=0.001, maximum=1000.0, metavar="T",
                                         hyperparameter=True,
                                         help="soft loss: the softmax's temperature, in units of the spread of "
                                              "the teacher's centred values")
    teacher_pool: int = setting("--teacher-pool", preset=True, sweep=True, minimum=1, maximum=MAX_TEACHER_POOL,
                                hyperparameter=True, help="labels kept to fit on (the newest)")
    teacher_average: int = setting("--teacher-average", sweep=True, default=0, minimum=0, maximum=MAX_TEACHER_ROUNDS,
                                   metavar="ROUNDS", hyperparameter=True,
                                   help="end with the mean of the network's weights after each of the last ROUNDS "
                                        "rounds (0: the last round's own); collection plays the network itself")
    teacher_workers: int = setting("--teacher-workers", default_factory=lambda: max(1, (os.cpu_count() or 1) - 1),
                                   minimum=0, maximum=256, invocation=True,
                                   help="processes that collect labels while the network fits (0: in this "
                                        "process, in turn); the labels do not depend on it")
    train_freq: int = setting("--train-freq", preset=True, minimum=1, hyperparameter=True,
                              help="env steps (of all games together) between updates")
    gradient_steps: int = setting("--gradient-steps", preset=True, minimum=1, maximum=MAX_BATCH, hyperparameter=True,
                                  help="gradient steps per update")
    net_arch: list = setting(default_factory=lambda: [64, 64], hyperparameter=True,
                             help="hidden layers of the head")
    # MaskablePPO's rollout length per env (its other settings are sb3-contrib's defaults)
    ppo_n_steps: int = setting("--ppo-n-steps", preset=True, minimum=1, maximum=MAX_STEPS, hyperparameter=True,
                               help="MaskablePPO's rollout length per env")
    # bookkeeping
    checkpoint_every: int = setting("--checkpoint-every", preset=True, minimum=0,
                                    help="steps (0: never)")
    eval_every: int = setting("--eval-every", preset=True, minimum=0, help="steps (0: never)")
    eval_games: int = setting("--eval-games", default=200, minimum=0, maximum=MAX_EVAL_GAMES, help="games per evaluation")
    eval_batch: int = setting(sweep=True, default=256, minimum=1, maximum=MAX_BATCH, help="evaluation games played in lockstep")
    max_minutes: float | None = setting("--max-minutes", default=None, parse=positive_minutes,
                                        help="stop training after this much wall time (the model is saved "
                                             "as it is then; --steps still sets the schedule)")
    device: str = setting("--device", default="auto", choices=("auto", "cpu", "cuda"), help="torch device")
    threads: int = setting("--threads", default_factory=default_threads, minimum=1, invocation=True,
                           help="torch threads")
    out: str = setting("--out", metavar="DIR", cli_default=None,
                       help="run directory (default runs/ALGO-OBS-NET-L-seedS)")
    tensorboard: bool = setting("--no-tensorboard", default=True, help="write no TensorBoard logs")
    progress: bool = setting("--no-progress", default=True, invocation=True, help="no progress bar")

    def __post_init__(self):
        if self.preset not in PRESETS:
            raise SettingError(lambda n: f"{n('preset')} must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        for name, value in preset_values(self.preset, self.board_sides()).items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        require_one_source(self.size, self.scenario)
        if self.sizes is not None:
            try:  # a saved list, sorted and checked
                self.sizes = check_sizes(self.sizes)
            except ValueError as e:
                reason = str(e)  # the lambda outlives the except clause, which unbinds e
                raise SettingError(lambda n: f"{n('sizes')}: {reason}") from None
            if self.scenario is not None or self.obs != "local" or self.vec_env == "dummy" or len(self.sizes) < 2:
                raise SettingError(lambda n: f"{n('sizes')} takes two or more generated sizes, with the local "
                                             f"observation and the lockstep env (no {n('scenario')}, "
                                             f"{n('obs', 'global')} or {n('vec_env', 'dummy')})")
            if self.n_envs < len(self.sizes):
                raise SettingError(lambda n: f"{n('sizes', ','.join(map(str, self.sizes)))} needs at least "
                                             f"{len(self.sizes)} games ({n('n_envs')})")
        if self.imitation_weight and (not self.demonstrations or self.algo != "masked-dqn"):
            raise SettingError(lambda n: f"{n('imitation_weight')} keeps a masked-DQN warm start's loss: it needs "
                                         f"{n('demonstrations')} and {n('algo', 'masked-dqn')}")
        if self.n_step > 1 and self.algo == "maskable-ppo":
            raise SettingError(lambda n: f"{n('n_step')} sets DQN's TD target: use {n('algo', 'masked-dqn')} or dqn")
        if self.imitation_decay_steps and not self.imitation_weight:
            raise SettingError(lambda n: f"{n('imitation_decay_steps')} lowers the kept warm-start loss: it needs "
                                         f"{n('imitation_weight')}")
        if self.steps == 0 and not self.has_teacher:
            raise SettingError(lambda n: f"{n('steps', 0)} trains nothing without a {n('teacher')}")
        if self.has_teacher and (self.algo == "maskable-ppo" or self.frame_stack != 1 or not self.teacher_labels):
            raise SettingError(lambda n: f"{n('teacher')} fits a DQN's Q-network to labels: it needs "
                                         f"{n('algo', 'masked-dqn')} or dqn, {n('frame_stack', 1)} and "
                                         f"{n('teacher_labels')} above 0")
        check_settings(self)
        if self.teacher_average > (self.teacher_rounds if self.has_teacher else 0):
            raise SettingError(lambda n: f"{n('teacher_average')} averages the teacher's last rounds: it needs a "
                                         f"{n('teacher')} and at most {n('teacher_rounds')} rounds")
        self.buffer_size = run_buffer(self.buffer_size, self.steps)

    def board_sides(self) -> tuple | None:
        """The generated boards' sides (None: a scenario file; before the checks of
        ``__post_init__``, also sizes they refuse)."""
        if self.scenario is not None:
            return None
        try:
            return tuple(int(side) for side in (self.sizes if self.sizes is not None else (self.size,)))
        except (TypeError, ValueError):
            return None

    @property
    def has_teacher(self) -> bool:
        return self.teacher != NO_TEACHER

    @property
    def updates_planned(self) -> int:
        """About the gradient updates a run of this config makes (DQN: none before
        ``learning_starts``; SB3 may make one update more)."""
        if self.algo == "maskable-ppo":  # each rollout: PPO_EPOCHS passes over it in minibatches
            rollout = self.ppo_n_steps * self.n_envs
            return self.steps // rollout * PPO_EPOCHS * -(-rollout // self.batch_size)
        per_update = self.train_freq * self.n_envs
        return max(0, self.steps - self.learning_starts) // per_update * self.gradient_steps

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        """The config of saved settings (``run.json``); SettingError for a setting this version
        does not know (a newer tool's run, or a damaged file), rather than dropping it."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SettingError(lambda n: f"unknown setting(s) {', '.join(map(n, unknown))} (saved by another "
                                         "version of this tool, or damaged)")
        return cls(**data)

    def hyperparameters(self) -> dict:
        """The learning algorithm's settings (``model.json``'s ``hyperparameters``)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.metadata.get("hyperparameter")}
