"""The training run's configuration, declared once: :class:`TrainConfig`.

A run's settings are the core every run has (:class:`CoreSettings`, here: the board, the
observation, the network, the env, the clock, the bookkeeping) and the sections of the learning
algorithms (each declared in its own module: :mod:`.dqn`, :mod:`.ppo`, :mod:`.teacher`, and the
gradient settings they share, :class:`~atlatl_marl.learn.algorithms.ReturnSettings`).
TrainConfig takes them all in as one flat set of keyword arguments, so the command line, the
sweep and the presets name every setting the same way, but a run records only the sections its
algorithm uses (:meth:`TrainConfig.saved`, :meth:`TrainConfig.hyperparameters`). Each field
describes itself (:func:`atlatl_marl.settings.setting`); ``atlatl train`` builds its options
from them, and the sweep takes the ones marked ``sweep=True`` as its own. Nothing here imports
torch or the command line.
"""

from __future__ import annotations

import os
from dataclasses import MISSING, asdict, dataclass, fields

from atlatl_marl import observations as obs_module
from atlatl_marl.engine.hexgrid import MAX_MAP_SIDE
from atlatl_marl.engine.source import require_one_source
from atlatl_marl.learn.algorithms import MAX_BATCH, MAX_STEPS, ReturnSettings, algorithm, algorithm_names
from atlatl_marl.learn.dqn import DQN, MASKED_DQN, DQNSettings
from atlatl_marl.learn.model_file import MAX_FRAME_STACK
from atlatl_marl.learn.ppo import PPOSettings
from atlatl_marl.learn.teacher import ALGORITHMS_WITH_A_TEACHER, NO_TEACHER, TEACHER_ALGORITHM, TeacherSettings
from atlatl_marl.learn.expert_iteration import DEFAULT_GUIDED_SEARCH, EXPERT_ITERATION, ExpertIterationSettings
from atlatl_marl.settings import SettingError, check_settings, setting

VEC_ENVS = ("auto", "lockstep", "dummy")
#: ``--net``'s choices, the names of :data:`atlatl_marl.learn.nets.NETS` (kept here so that settings need no torch).
NET_NAMES = ("paper", "small", "wide")
#: Named sets of the settings that differ between ways of training; a field left at None takes
#: its preset's value. ``search`` is the teacher algorithm: its network fitted to a flat Monte-Carlo
#: search's decisions in rounds (its DQN settings serve a run that goes on with ``--steps``).
#: ``paper`` is the paper's DQN exactly (one env, an update every 4 steps,
#: epsilon over the whole run, its residual network). ``lockstep`` spends a CPU's time on
#: learning: masked DQN over 64 games stepped in one compiled call and acted in one forward
#: pass, one batch-64 update per 16 decisions, epsilon over the first fifth of the run, the small
#: network (docs/learning.md has the comparison that chose it).
PRESETS = {
    "search": dict(algo="teacher", net="small", steps=0, n_envs=64, vec_env="auto", buffer_size=300_000,
                   learning_starts=5_000, exploration_fraction=0.2, train_freq=1, gradient_steps=4, ppo_n_steps=128,
                   checkpoint_every=100_000, eval_every=50_000, teacher="flat-mc:rollouts=32",
                   teacher_labels=96_000, teacher_rounds=6, teacher_updates=800, teacher_pool=400_000, teacher_average=0,
                   value_target="search", guided_search=DEFAULT_GUIDED_SEARCH, interface="free"),
    "lockstep": dict(algo="masked-dqn", net="small", steps=200_000, n_envs=64, vec_env="auto",
                     buffer_size=300_000, learning_starts=5_000, exploration_fraction=0.2, train_freq=1,
                     gradient_steps=4, ppo_n_steps=128, checkpoint_every=100_000, eval_every=50_000, teacher="none",
                     teacher_labels=0, teacher_rounds=1, teacher_updates=0, teacher_pool=400_000, teacher_average=0,
                     value_target="search", guided_search=DEFAULT_GUIDED_SEARCH, interface="paper"),
    "paper": dict(algo="dqn", net="paper", steps=100_000, n_envs=1, vec_env="dummy", buffer_size=1_000_000,
                  learning_starts=10_000, exploration_fraction=1.0, train_freq=4, gradient_steps=1,
                  ppo_n_steps=2048, checkpoint_every=10_000, eval_every=10_000, teacher="none", teacher_labels=0,
                  teacher_rounds=1, teacher_updates=0, teacher_pool=400_000, teacher_average=0, value_target="search",
                  guided_search=DEFAULT_GUIDED_SEARCH, interface="paper"),
}
#: The sides the search preset's last settings were measured on, as one model on all of them.
SEARCH_MIXED_SIDES = (6, 12)
#: A preset's values that change with the board, as (smallest side, largest side, values): they
#: replace the preset's own on generated boards of those sides (every size of a mixed run within
#: them), each range that holds them in turn. The search preset's 6 rounds of 96,000 labels are
#: measured at L = 3; at L = 4 and 5 the best measured are 30 rounds of 480,000, 20-26 minutes a
#: run; at L = 6..12, one model on all seven sizes from 12 rounds of 70,000 labels of a cheaper
#: search, 29 minutes (docs/learning.md; smaller first rounds there fitted a few thousand labels
#: a size, overfitted, and fell apart).
#: At L = 3, 4 and 5 expert iteration (with, at L = 4 and 5, the last third of the rounds
#: averaged) is the best measured, three seeds each (at L = 3 with the value head fitted to the
#: mean of the search's value and the outcome); at L = 6..12 one run in the hour is far below
#: distillation (-85 to -265 paired; it labels at half the rate and stopped in round 8). Averaging the
#: last third of the rounds is measured on three seeds at L = 4, 5 and 6..12 (better at every
#: level), and at L = 3 (no better, so not averaged there). At L = 4 and 5 the guided search
#: plays red as Pass-Agg inside its tree (``opponent=pass-agg``, as its play-outs and the flat-mc
#: teacher already do): better on two seeds of two at L = 4 (+4.1 and +8.1 paired) and on the one
#: seed measured at L = 5 (+8.8); at L = 3 worse (-11.1, one seed).
PRESETS_BY_SIDE = {
    "search": ((3, 3, dict(algo="expert-iteration", value_target="mean")),
               (4, 5, dict(algo="expert-iteration", teacher_labels=480_000, teacher_rounds=30, teacher_average=10,
                           guided_search=DEFAULT_GUIDED_SEARCH + ",opponent=pass-agg")),
               (*SEARCH_MIXED_SIDES, dict(teacher="flat-mc:rollouts=8", teacher_labels=840_000, teacher_rounds=12,
                                          teacher_updates=2000, teacher_pool=900_000, teacher_average=4))),
}
def preset_values(preset: str, sides=None) -> dict:
    """The settings ``preset`` gives a run on generated boards of the sides ``sides`` (an
    iterable of ints; None: a scenario file), :data:`PRESETS_BY_SIDE` included."""
    values = dict(PRESETS[preset])
    sides = tuple(sides or ())
    for low, high, changes in PRESETS_BY_SIDE.get(preset, ()):
        if sides and all(low <= side <= high for side in sides):
            values.update(changes)
    return values


#: Most torch threads chosen by default.
MAX_DEFAULT_THREADS = 4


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


#: Most games of a run: 1024 lockstep games are already tens of GB of observations for the
#: global observation at L = 12, with a large replay buffer.
MAX_ENVS = 1024
MAX_EVAL_GAMES = 10**7
#: A run's seed, with room for the offsets added to it (evaluation games, resumed envs) below
#: the 2^32 that SB3's and numpy's legacy seeding accept.
MAX_SEED = 2**31 - 1

def mixed_name(levels, separator: str = "_") -> str:
    """``6-12`` for the levels 6..12, else the levels joined by ``separator`` (``6_8_10``, how a
    mixed model's folder names them; ``,`` for a command line, as :func:`parse_sizes` reads it)."""
    levels = sorted(levels)
    if levels == list(range(levels[0], levels[-1] + 1)):
        return f"{levels[0]}-{levels[-1]}"
    return separator.join(map(str, levels))


def parse_sizes(text: str) -> tuple:
    """``"3-12"``, ``"3,5,8"``, ``"3..5 8"``: the sorted board sizes named."""
    out = []
    try:
        for part in text.replace(",", " ").split():
            if "-" in part or ".." in part:
                a, b = part.replace("..", "-").split("-")
                if not 3 <= int(a) <= int(b) <= MAX_MAP_SIDE:  # before the range is built, which may be huge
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




def observation_names() -> tuple:
    """The observations ``--obs`` takes: the observations' registry, as it is when asked."""
    return tuple(obs_module.OBSERVATIONS)


@dataclass(kw_only=True)
class CoreSettings:
    """The settings every run has, whatever its algorithm."""

    size: int | None = setting(default=3, group="scenario", minimum=3, help="the paper's generated L x L boards")
    sizes: tuple | None = setting("--mixed-sizes", default=None, parse=parse_sizes, metavar="SIZES",
                                  help="train one model on generated boards of all these sizes at once, e.g. 3-5 "
                                       "(an observation of one shape on every board, such as local, and the "
                                       "lockstep env; the games are split evenly among the sizes, and "
                                       "evaluations play --size)")
    scenario: str | None = setting(default=None, group="scenario", help="one Atlatl .scn scenario file")
    preset: str = setting("--preset", default="search", choices=tuple(PRESETS),
                          sweep=True,
                          help="where the settings left out come from: search (the teacher algorithm: "
                               "learn from a flat Monte-Carlo search's labels, no DQN after), lockstep "
                               "(masked DQN over 64 lockstep envs, one update per 16 steps) or paper (the "
                               "paper's DQN, unchanged); each such option lists every preset's value")
    obs: str = setting("--obs", default="local", choices=observation_names,
                       help="observation (any of the observations' registry, atlatl_marl.observations)")
    net: str = setting("--net", preset=True, choices=NET_NAMES,
                       help="network: paper (64 channels, 1 + 7 residual hex convs, 512 features), small "
                            "(32, 1 + 2, 128), wide (64, 1 + 2, 256)")
    algo: str = setting("--algo", preset=True, choices=algorithm_names,
                        help="the learning algorithm (any of the registry's, atlatl_marl.learn.algorithms): "
                             "teacher fits the network to a search's decisions and values; expert-iteration adds "
                             "a value head, and labels with the network's own guided search from round 3; dqn is the "
                             "paper's; masked-dqn masks greedy, exploration and target; maskable-ppo is sb3-contrib's")
    steps: int = setting("--steps", preset=True, minimum=0, maximum=MAX_STEPS,
                         help="learner decisions to train for (teacher: masked-DQN steps after its rounds; 0: "
                              "none, the teacher's network as it is)")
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
    net_arch: list = setting(default_factory=lambda: [64, 64], hyperparameter=True,
                             help="hidden layers of the head")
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


def upgraded_settings(data: dict) -> dict:
    """A ``run.json`` of any version as this version's settings: the settings of sections its
    algorithm does not use are dropped, and a DQN run with a teacher is the teacher algorithm
    (runs saved before the teacher was an algorithm of its own say so); an expert-iteration run
    saved before ``value_target`` existed fitted the search's values (and one without
    ``guided_search`` searched with the default of then), whatever the preset says now.
    SettingError, one line, for the one such run this version cannot go on with: a teacher
    followed by unmasked DQN."""
    data = dict(data)
    if data.get("algo") == EXPERT_ITERATION:
        data.setdefault("value_target", "search")
        data.setdefault("guided_search", DEFAULT_GUIDED_SEARCH)
    teacher = data.get("teacher")
    if data.get("algo") in (DQN, MASKED_DQN) and teacher not in (None, NO_TEACHER):
        if data["algo"] == DQN and data.get("steps"):
            raise SettingError(lambda n: f"this run learned from {n('teacher', teacher)} and then by unmasked "
                                         f"{n('algo', DQN)}; this version's teacher goes on with masked DQN "
                                         "only, so the run cannot be resumed: start it again")
        data["algo"] = TEACHER_ALGORITHM
    try:
        used = TrainConfig.settings_of(data.get("algo", MISSING), data)
    except KeyError:
        return data  # an unknown algorithm: the config names it
    sectioned = {f.name for section in SECTIONS for f in fields(section)}
    return {k: v for k, v in data.items() if k in used or k not in sectioned}


#: The algorithm sections TrainConfig takes in (a registered algorithm's own must be one of them,
#: or hold only settings of these).
SECTIONS = (ReturnSettings, DQNSettings, PPOSettings, TeacherSettings, ExpertIterationSettings)


@dataclass(kw_only=True)
class TrainConfig(ExpertIterationSettings, TeacherSettings, PPOSettings, DQNSettings, ReturnSettings, CoreSettings):
    """Everything a run depends on (``run.json`` holds the core and its algorithm's sections).
    The fields are in the order the command line lists them."""

    def __post_init__(self):
        chosen = self.algo is not None
        if not chosen and self.teacher not in (None, NO_TEACHER):
            self.algo = TEACHER_ALGORITHM  # a teacher given: the algorithm that learns from one
        if self.preset not in PRESETS:
            raise SettingError(lambda n: f"{n('preset')} must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        preset = preset_values(self.preset, self.board_sides())
        from_preset = {name for name in preset if getattr(self, name) is None}
        for name in from_preset:
            setattr(self, name, preset[name])
        if not chosen and self.teacher == NO_TEACHER and self.algo in ALGORITHMS_WITH_A_TEACHER:
            self.algo = MASKED_DQN  # the search preset told to do without its teacher: masked DQN alone
        if "teacher_average" in from_preset:
            self.teacher_average = self._preset_average(preset)
        require_one_source(self.size, self.scenario)
        if self.sizes is not None:
            self._check_sizes()
        check_settings(self)
        for section in SECTIONS:
            section.check_section(self)
        algorithm(self.algo).check(self)

    def _preset_average(self, preset: dict) -> int:
        """The preset's ``teacher_average`` as the same share of this run's rounds (a third of
        30 rounds, 10, is 4 of 12), and 0 for a run without the teacher's rounds."""
        if self.algo not in ALGORITHMS_WITH_A_TEACHER or self.teacher == NO_TEACHER or not self.teacher_rounds:
            return 0
        share = preset["teacher_average"] / preset["teacher_rounds"]
        return min(self.teacher_rounds, round(share * self.teacher_rounds))

    def _check_sizes(self) -> None:
        try:  # a saved list, sorted and checked
            self.sizes = check_sizes(self.sizes)
        except ValueError as e:
            reason = str(e)  # the lambda outlives the except clause, which unbinds e
            raise SettingError(lambda n: f"{n('sizes')}: {reason}") from None
        if self.scenario is not None or self.vec_env == "dummy" or len(self.sizes) < 2:
            raise SettingError(lambda n: f"{n('sizes')} takes two or more generated sizes, with the lockstep env "
                                         f"(no {n('scenario')} or {n('vec_env', 'dummy')})")
        if self.obs in obs_module.OBSERVATIONS and len({self._shape_on(s) for s in (self.sizes[0], self.sizes[-1])}) > 1:
            raise SettingError(lambda n: f"{n('sizes')} takes an observation of one shape on every board, such as "
                                         f"the local observation (not {n('obs', self.obs)})")
        if self.n_envs < len(self.sizes):
            raise SettingError(lambda n: f"{n('sizes', ','.join(map(str, self.sizes)))} needs at least "
                                         f"{len(self.sizes)} games ({n('n_envs')})")

    def _shape_on(self, size: int) -> tuple:
        """The observation's shape on a generated board of side ``size``."""
        import numpy as np

        from atlatl_marl.engine.source import ScenarioSource

        game = ScenarioSource.of(size=size).game_for(np.random.default_rng(0))
        return tuple(obs_module.OBSERVATIONS[self.obs][1](game))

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

    @staticmethod
    def settings_of(algo: str, data=None) -> set:
        """The names of the settings a run of ``algo`` records (the core's and its sections'),
        for the saved settings ``data`` (a dict; None: the algorithm's default sections)."""
        chosen = algorithm(algo)
        probe = _Saved(data or {})
        return {f.name for f in fields(CoreSettings)} | chosen.setting_names(probe)

    @property
    def updates_planned(self) -> int:
        """About the gradient updates a run of this config makes (the algorithm's own reckoning;
        0 for an algorithm that makes none)."""
        planned = algorithm(self.algo).extra.get("updates_planned")
        return planned(self) if planned else 0

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        """The config of saved settings (``run.json``, of this version or an earlier one);
        SettingError for a setting this version does not know (a newer tool's run, or a damaged
        file), rather than dropping it."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SettingError(lambda n: f"unknown setting(s) {', '.join(map(n, unknown))} (saved by another "
                                         "version of this tool, or damaged)")
        return cls(**upgraded_settings(data))

    def saved(self) -> dict:
        """``run.json``: the core settings and those of the sections the algorithm uses."""
        used = self.settings_of(self.algo, asdict(self))
        return {name: value for name, value in asdict(self).items() if name in used}

    def hyperparameters(self) -> dict:
        """The hyperparameters among the settings a run records (``model.json``'s)."""
        used = self.settings_of(self.algo, asdict(self))
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.metadata.get("hyperparameter") and f.name in used}


class _Saved:
    """Saved settings read as a config's attributes, for an algorithm's ``sections``."""

    def __init__(self, data: dict):
        self.__dict__.update(data)

    def __getattr__(self, name):
        return None


def option_groups() -> dict:
    """``{field: title}``: the command line's group of each algorithm section's settings, titled
    with the algorithms that use them (the core's options stand first, in no group)."""
    from atlatl_marl.learn.algorithms import ALGORITHMS

    probe = _Saved({"steps": 0})
    titles = {}
    for section in SECTIONS:
        users = [a.name for a in ALGORITHMS.values() if section in a.sections_of(probe)]
        title = f"{getattr(section, 'TITLE', section.__name__)} settings (--algo {', '.join(users)})"
        titles.update({f.name: title for f in fields(section)})
    return titles
