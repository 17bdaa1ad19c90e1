"""The sweep's configuration (:class:`SweepConfig`), declared once, and the cells it implies.

Its fields are described as :class:`atlatl_marl.learn.config.TrainConfig`'s are (help, choices,
flags, bounds in the field's metadata, see :func:`atlatl_marl.settings.setting`), and the
settings it passes on to training are TrainConfig's own fields: those TrainConfig marks
``sweep=True`` join SweepConfig as they are (:func:`with_training_settings`), and the few the
sweep renames or gives its own default (``--train-steps``, ``--net small``, ...) are derived
here (:func:`atlatl_marl.settings.derived`). A new training option is declared only in
TrainConfig.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

from atlatl_marl.errors import UsageError
from atlatl_marl.learn.algorithms import sweep_algorithm_names
from atlatl_marl.learn.config import PRESETS, TrainConfig, mixed_name, parse_sizes
from atlatl_marl.play.pit import MAX_WORKERS
from atlatl_marl.settings import check_settings, derived, setting


def with_training_settings(cls):
    """Add to the config class ``cls`` (before ``@dataclass``) every TrainConfig field marked
    ``sweep=True`` that ``cls`` does not declare itself, as a field derived from it, after
    ``cls``'s own fields."""
    hints = {name: hint for klass in reversed(TrainConfig.__mro__) for name, hint in
             klass.__dict__.get("__annotations__", {}).items()}
    annotations = cls.__dict__.get("__annotations__", {})
    for f in fields(TrainConfig):
        if f.metadata.get("sweep") and f.name not in annotations:
            annotations[f.name] = hints[f.name]
            setattr(cls, f.name, derived(TrainConfig, f.name))
    cls.__annotations__ = annotations
    return cls

MODELS = ("local", "global", "rule-based", "random", "local-shared")
DEFAULT_MODELS = ("local", "global", "rule-based", "random")
#: The observation each trained model learns with.
TRAINED = {"local": "local", "global": "global", "local-shared": "local"}
#: The trained models another sweep's folder can lend (``--models-from``): one model per level.
BORROWABLE = ("local", "global")
#: The file of a sweep's folder that records its settings and every cell's summary.
SUMMARY_FILE = "sweep.json"
PAPER_LEVELS = list(range(3, 13))
EVAL_SEED_BASE = 500_000
#: Each trained model of a level gets its own training seed.
TRAIN_SEED_OFFSET = {"local": 0, "global": 7, "local-shared": 13}  # evaluation games never overlap the training runs' seeds


def parse_models_from(text: str) -> tuple:
    """``"global=runs/sweep-old"``: ``("global=runs/sweep-old",)``, each a trained model and the
    sweep folder its models come from."""
    pairs = tuple(p.strip() for p in text.split(",") if p.strip())
    for pair in pairs:
        model, _, folder = pair.partition("=")
        if model not in BORROWABLE or not folder:
            raise ValueError(f"expected MODEL=DIR with MODEL one of {', '.join(BORROWABLE)}, got {pair!r}")
    if not pairs:
        raise ValueError("expected MODEL=DIR")
    return pairs


def parse_models(text: str) -> tuple:
    """``"local,rule-based"``: the models named, in that order."""
    names = tuple(m.strip() for m in text.split(",") if m.strip())
    bad = [m for m in names if m not in MODELS]
    if bad or not names:
        raise ValueError(f"unknown model(s) {bad}; choose from {', '.join(MODELS)}")
    return names


@dataclass(kw_only=True)
@with_training_settings
class SweepConfig:
    """Everything a sweep depends on (saved in ``sweep.json``). The fields are in the order the
    command line lists them; the training settings TrainConfig marks ``sweep=True`` follow."""

    out: str = setting("--out", cli_default="runs/sweep", help="output folder")
    levels: tuple = setting("--levels", default=tuple(PAPER_LEVELS), parse=parse_sizes,
                            help="levels, e.g. 3-12 or 3,5,8")
    models: tuple = setting("--models", default=DEFAULT_MODELS, parse=parse_models,
                            help=f"comma list of {', '.join(MODELS)}")
    preset: str = derived(TrainConfig, "preset", default="lockstep",
                          help="where the training settings left out come from (see atlatl train --help)")
    train_steps: int = derived(TrainConfig, "steps", "--train-steps", default=20_000,
                               help="DQN steps per trained model")
    eval_games: int = setting("--eval-games", default=1000, minimum=2, help="games per evaluation cell")
    trained_eval_games: int | None = setting("--trained-eval-games", default=None, minimum=2,
                                             help="games per cell for the trained models (default: --eval-games)")
    net: str = derived(TrainConfig, "net", default="small", help="network of trained models")
    algo: str | None = derived(TrainConfig, "algo", choices=sweep_algorithm_names,
                               help="learning algorithm (any of the registry's that a sweep runs; default: the preset's "
                                    "own, the same at every level: teacher for the search preset)")
    max_minutes: float | None = derived(TrainConfig, "max_minutes", "--train-minutes",
                                        help="stop each model's training after this much wall time (the model "
                                             "is kept as it is then; --train-steps still sets the schedule)")
    seed: int = setting("--seed", default=0, minimum=0, maximum=2**30, help="seed of the whole sweep")
    workers: int = setting("--workers", default=1, minimum=1, maximum=MAX_WORKERS,
                           help=f"cells run at once (local processes or Ray tasks), at most {MAX_WORKERS}")
    random_policy: str = setting("--random-policy", default="random", choices=("random", "random-uniform"),
                                 help="which random actor the random model is")
    shared_size: int = setting("--shared-size", default=5, minimum=3, help="training level of local-shared")
    local_mixed: tuple | None = setting("--local-mixed", default=None, parse=parse_sizes, metavar="LEVELS",
                                        help="levels at which local is one model trained on all of them at once "
                                             "(mixed sizes, e.g. 6-12) rather than one model per level")
    models_from: tuple | None = setting("--models-from", default=None, parse=parse_models_from, metavar="MODEL=DIR",
                                        help="take a trained model's models from an earlier sweep's folder, e.g. "
                                             "global=runs/sweep-old: evaluated here, not trained (its sweep.json "
                                             "says how they were trained)")
    backend: str = setting("--backend", default="local", choices=("local", "ray"),
                           help="local processes, or Ray tasks (optional extra)")
    ray_address: str | None = setting("--ray-address", default=None,
                                      help="ray.init(address=...) for a cluster (default: local)")
    resume_training: bool = setting("--resume-training", default=False,
                                    help="continue cut-short training cells from their checkpoints (not bit-identical)")
    # training settings the sweep decides itself
    #: None: the paper's 10k random steps scaled down with the budget (see learning_starts_for)
    learning_starts: int | None = derived(TrainConfig, "learning_starts", flags=(), default=None)
    #: None: TrainConfig's default (all cores but one); an invocation setting, so not in the cell check
    teacher_workers: int | None = derived(TrainConfig, "teacher_workers", default=None,
                                          help="processes of each training cell that collect the teacher's labels "
                                               "while its network fits (default: all cores but one; the labels do "
                                               "not depend on it)")

    def __post_init__(self):
        self.levels, self.models = tuple(self.levels), tuple(self.models)
        bad = [m for m in self.models if m not in MODELS]
        if bad or not self.models:
            raise UsageError(f"unknown model(s) {bad}; choose from {', '.join(MODELS)}")
        if not self.levels or min(self.levels) < 3:
            raise UsageError(f"levels start at 3, got {list(self.levels)}")
        if self.local_mixed is not None:
            self.local_mixed = tuple(self.local_mixed)
            outside = sorted(set(self.local_mixed) - set(self.levels))
            if "local" not in self.models or len(self.local_mixed) < 2 or outside:
                raise UsageError(f"--local-mixed needs the local model and two or more of the levels "
                                 f"{list(self.levels)}, got {list(self.local_mixed)}")
        if self.models_from is not None:
            self.models_from = tuple(self.models_from)
            for model in self.borrowed():
                if model not in self.models:
                    raise UsageError(f"--models-from names {model}, which is not among --models {','.join(self.models)}")
            if "local" in self.borrowed() and self.local_mixed:
                raise UsageError("--local-mixed trains local here; it cannot also come from --models-from")
        check_settings(self)

    def is_mixed(self, model: str, level: int) -> bool:
        """Whether ``model`` at ``level`` is the one mixed-size local model (``--local-mixed``)."""
        return model == "local" and bool(self.local_mixed) and level in self.local_mixed

    def borrowed(self) -> dict:
        """``{model: folder}``: the models another sweep trained (``--models-from``)."""
        return dict(pair.partition("=")[::2] for pair in self.models_from or ())

    def games_for(self, model: str) -> int:
        if model in TRAINED and self.trained_eval_games is not None:
            return self.trained_eval_games
        return self.eval_games

    def learning_starts_for(self) -> int:
        # the paper's 10k random steps, scaled down with the budget (never more than a tenth of it)
        if self.learning_starts is not None:
            return self.learning_starts
        return min(10_000, max(100, self.train_steps // 10))

    def train_settings(self) -> dict:
        """The training settings this sweep sets, as TrainConfig keyword arguments (the fields
        derived from TrainConfig's; those left at None are not set)."""
        settings = {f.metadata["source_field"]: getattr(self, f.name) for f in fields(self)
                    if "source_field" in f.metadata and getattr(self, f.name) is not None}
        settings["learning_starts"] = self.learning_starts_for()
        # the preset's own algorithm and averaging at every level: where it picks expert iteration
        # for a size (the search preset at L = 3 and 5), the sweep keeps the teacher, which it runs
        for name in ("algo", "teacher_average"):
            settings.setdefault(name, PRESETS[self.preset][name])
        return settings


# --- cells ----------------------------------------------------------------------------------------

def mixed_level(config: SweepConfig) -> int:
    """The level that stands for the one mixed-size local model among the cells (the middle one:
    the size its training run is given, as ``atlatl train --size 9 --mixed-sizes 6-12``)."""
    levels = sorted(config.local_mixed)
    return levels[len(levels) // 2]


def model_dir(config: SweepConfig, model: str, level: int) -> str:
    borrowed = config.borrowed()
    if model in borrowed:
        return os.path.join(borrowed[model], "models", f"{model}-L{level}")
    if model == "local-shared":
        return os.path.join(config.out, "models", f"local-shared-L{config.shared_size}")
    if config.is_mixed(model, level):
        return os.path.join(config.out, "models", f"local-L{mixed_name(config.local_mixed)}")
    return os.path.join(config.out, "models", f"{model}-L{level}")


def scores_path(config: SweepConfig, model: str, level: int) -> str:
    return os.path.join(config.out, "scores", f"{model}-L{level}.npz")


def eval_seed(config: SweepConfig, level: int) -> int:
    return config.seed + EVAL_SEED_BASE + level


def train_cells(config: SweepConfig) -> list[tuple[str, int]]:
    """The (model, level) of every model this sweep trains; the mixed-size local model is one
    cell, at :func:`mixed_level`."""
    cells = []
    for model in config.models:
        if model in config.borrowed():
            continue
        if model == "local-shared":
            cells.append((model, config.shared_size))
        elif model == "local" and config.local_mixed:
            cells.extend((model, level) for level in config.levels if level not in config.local_mixed)
            cells.append((model, mixed_level(config)))
        elif model in TRAINED:
            cells.extend((model, level) for level in config.levels)
    return cells


def train_config(config: SweepConfig, model: str, level: int) -> TrainConfig:
    """The :class:`~atlatl_marl.learn.config.TrainConfig` of one training cell."""
    settings = config.train_settings()
    sizes = None
    if config.is_mixed(model, level):
        sizes, level = tuple(config.local_mixed), mixed_level(config)
    return TrainConfig(**settings, out=model_dir(config, model, level), obs=TRAINED[model], size=level, sizes=sizes,
                       seed=config.seed + 1000 * level + TRAIN_SEED_OFFSET[model],
                       checkpoint_every=max(1000, settings["steps"] // 5), eval_every=0, eval_games=0,
                       threads=1, progress=False, tensorboard=False)


def eval_cells(config: SweepConfig) -> list[tuple[str, int]]:
    return [(model, level) for level in config.levels for model in config.models]
