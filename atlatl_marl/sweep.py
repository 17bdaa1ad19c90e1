"""``atlatl sweep``: the paper's experiment (Tables 1 and 2, Figures 7 and 8, the HSD test) in one command.

For each complexity level and model, a *cell*: train what needs training (DQN blue against
Pass-Agg with the local or the global observation, one model per level as in the paper), then
evaluate every model against Pass-Agg on freshly generated games. All models of a level are
evaluated on the same boards (game ``i`` of the level's evaluation seed), never trained on.

Models:

* ``local``, ``global``: a DQN per level, trained ``--train-steps`` steps.
* ``rule-based``: Pass-Agg against Pass-Agg.
* ``random``: Atlatl's random actor against Pass-Agg (``--random-policy`` picks the other reading).
* ``local-shared`` (beyond the paper): one local-observation DQN trained once, at
  ``--shared-size``, and evaluated at every level -- the local view is 7 x 7 whatever the board.

Every finished cell is one file written atomically (a temporary file, then a rename), so a sweep
killed at any point and run again picks up where it stopped, never repeating or losing a cell.
A training cell that was cut short starts again from scratch, so a restarted sweep gives the same
files as one run straight through; ``--resume-training`` continues it from its last checkpoint
instead (quicker on big budgets, not bit-identical). The tables, figures and report are rebuilt
from the cell files at the end of every run.

Layout of ``--out DIR``::

    models/MODEL-L{level}/      training runs (model.pt, model.json, checkpoints)
    scores/MODEL-L{level}.npz   per-game scores of an evaluation cell, with its metadata
    table1.md/.csv, table2.md/.csv, hsd.md/.csv, fig7.png, fig8.png, report.md, sweep.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from atlatl_marl.cli.help_format import DefaultsHelpFormatter

MODELS = ("local", "global", "rule-based", "random", "local-shared")
DEFAULT_MODELS = ("local", "global", "rule-based", "random")
TRAINED = {"local": "local", "global": "global", "local-shared": "local"}
#: The paper's Table 1 (means) and Table 2 (standard errors), 100,000 games a cell.
PAPER_TABLE1 = {
    "local": [181.4, 227.7, 225.3, 88.4, -154.0, -394.6, -491.4, -620.2, -860.2, -908.6],
    "global": [31.5, -203.9, -488.6, -653.8, -808.8, -885.5, -1039.0, -1116.0, -1229.9, -1307.1],
    "rule-based": [50.0, 97.4, 124.3, 124.5, 133.2, 130.6, 133.1, 134.9, 141.9, 128.7],
    "random": [-339.5, -465.7, -628.8, -724.2, -865.4, -948.0, -1078.6, -1158.4, -1284.7, -1364.6],
}
PAPER_TABLE2 = {
    "local": [0.9, 1.2, 1.7, 2.0, 2.2, 2.1, 2.2, 1.8, 1.3, 1.3],
    "global": [1.0, 1.0, 0.8, 0.8, 0.7, 0.8, 0.9, 0.9, 1.0, 1.0],
    "rule-based": [1.0, 1.3, 1.7, 1.9, 2.3, 2.6, 3.0, 3.3, 3.7, 3.9],
    "random": [0.5, 0.6, 0.6, 0.6, 0.7, 0.7, 0.7, 0.8, 0.8, 0.8],
}
PAPER_LEVELS = list(range(3, 13))
EVAL_SEED_BASE = 500_000
#: Each trained model of a level gets its own training seed.
TRAIN_SEED_OFFSET = {"local": 0, "global": 7, "local-shared": 13}  # evaluation games never overlap the training runs' seeds
HSD_ALPHA = 0.05


@dataclass
class SweepConfig:
    out: str
    levels: tuple = tuple(PAPER_LEVELS)
    models: tuple = DEFAULT_MODELS
    train_steps: int = 20_000
    eval_games: int = 1000
    net: str = "small"
    algo: str = "dqn"
    seed: int = 0
    workers: int = 1
    random_policy: str = "random"
    shared_size: int = 5
    backend: str = "local"
    ray_address: str | None = None
    eval_batch: int = 256
    learning_starts: int | None = None
    resume_training: bool = False  # continue unfinished training cells from their checkpoints
    trained_eval_games: int | None = None  # games a cell for trained models (default: eval_games)

    def games_for(self, model: str) -> int:
        if model in TRAINED and self.trained_eval_games is not None:
            return self.trained_eval_games
        return self.eval_games

    def learning_starts_for(self) -> int:
        # the paper's 10k random steps, scaled down with the budget (never more than a tenth of it)
        if self.learning_starts is not None:
            return self.learning_starts
        return min(10_000, max(100, self.train_steps // 10))


# --- atomic files -------------------------------------------------------------------------------

def _atomic_write_bytes(path: str, data: bytes) -> None:
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_write_text(path: str, text: str) -> None:
    _atomic_write_bytes(path, text.encode("utf-8"))


def _atomic_save_npz(path: str, **arrays) -> None:
    import io

    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    _atomic_write_bytes(path, buffer.getvalue())


# --- cells ----------------------------------------------------------------------------------------

def model_dir(config: SweepConfig, model: str, level: int) -> str:
    if model == "local-shared":
        return os.path.join(config.out, "models", f"local-shared-L{config.shared_size}")
    return os.path.join(config.out, "models", f"{model}-L{level}")


def scores_path(config: SweepConfig, model: str, level: int) -> str:
    return os.path.join(config.out, "scores", f"{model}-L{level}.npz")


def eval_seed(config: SweepConfig, level: int) -> int:
    return config.seed + EVAL_SEED_BASE + level


def train_cells(config: SweepConfig) -> list[tuple[str, int]]:
    cells = []
    for model in config.models:
        if model == "local-shared":
            cells.append((model, config.shared_size))
        elif model in TRAINED:
            cells.extend((model, level) for level in config.levels)
    return cells


def eval_cells(config: SweepConfig) -> list[tuple[str, int]]:
    return [(model, level) for level in config.levels for model in config.models]


def run_train_cell(config: SweepConfig, model: str, level: int) -> dict:
    """Train (or resume, or skip when done) one model; returns its metadata."""
    from atlatl_marl.learn.train import MODEL_FILE, METADATA_FILE, RUN_FILE, TrainConfig, train

    out = model_dir(config, model, level)
    meta_path = os.path.join(out, METADATA_FILE)
    if os.path.exists(os.path.join(out, MODEL_FILE)) and os.path.exists(meta_path):
        with open(meta_path) as f:
            return json.load(f)
    resume = config.resume_training and os.path.exists(os.path.join(out, RUN_FILE))
    if not resume and os.path.exists(out):
        # an unfinished run of a killed sweep starts again from scratch, so that the model (and
        # every file after it) is the one an unbroken sweep would have trained
        import shutil

        shutil.rmtree(out)
    tc = TrainConfig(out=out, obs=TRAINED[model], size=level, steps=config.train_steps,
                     seed=config.seed + 1000 * level + TRAIN_SEED_OFFSET[model], net=config.net,
                     algo=config.algo, learning_starts=config.learning_starts_for(),
                     buffer_size=min(1_000_000, config.train_steps),
                     checkpoint_every=max(1000, config.train_steps // 5), eval_every=0, eval_games=0,
                     threads=1, progress=False, tensorboard=False)
    return train(tc, resume=resume).metadata


def run_eval_cell(config: SweepConfig, model: str, level: int) -> dict:
    """Evaluate one (model, level) cell against Pass-Agg, or read it back when it exists."""
    path = scores_path(config, model, level)
    if os.path.exists(path):
        return _cell_summary(path)
    from atlatl_marl.play import ScenarioSource, pit

    source = ScenarioSource(size=level)
    seed = eval_seed(config, level)
    started = time.perf_counter()
    if model in TRAINED:
        import torch

        from atlatl_marl.learn.train import MODEL_FILE
        from atlatl_marl.play.batched import pit_batched

        torch.set_num_threads(1)
        blue = "dqn:" + os.path.join(model_dir(config, model, level), MODEL_FILE)
        result = pit_batched(blue, "pass-agg", source, config.games_for(model), seed=seed,
                             batch=config.eval_batch, progress=False)
    else:
        blue = "pass-agg" if model == "rule-based" else config.random_policy
        result = pit(blue, "pass-agg", source, config.games_for(model), seed=seed, workers=1, progress=False)
    seconds = time.perf_counter() - started
    os.makedirs(os.path.dirname(path), exist_ok=True)
    meta = {"model": model, "level": level, "blue": blue if model not in TRAINED else model, "red": "pass-agg",
            "games": int(config.games_for(model)), "seed": seed, "seconds": seconds}
    _atomic_save_npz(path, scores=result.scores.astype(np.float64), meta=np.array(json.dumps(meta)))
    return _cell_summary(path)


def _cell_summary(path: str) -> dict:
    with np.load(path) as data:
        scores = data["scores"]
        meta = json.loads(str(data["meta"]))
    n = len(scores)
    meta.update(mean=float(scores.mean()), std=float(scores.std(ddof=1)) if n > 1 else 0.0, n=n)
    meta["sem"] = meta["std"] / math.sqrt(n) if n > 1 else 0.0
    return meta


def _run_cell(args):
    kind, config_dict, model, level = args
    config = SweepConfig(**config_dict)
    if kind == "train":
        return kind, model, level, run_train_cell(config, model, level)
    return kind, model, level, run_eval_cell(config, model, level)


# --- running the cells --------------------------------------------------------------------------

def _execute(tasks, config: SweepConfig, progress_label: str):
    """Run cell tasks with the chosen backend; yields results as they finish."""
    if not tasks:
        return
    if config.backend == "ray":
        try:
            import ray
        except ImportError:
            raise RuntimeError("--backend ray needs Ray: pip install 'ray[default]'") from None
        if not ray.is_initialized():
            ray.init(address=config.ray_address, ignore_reinit_error=True, log_to_driver=False)
        remote = ray.remote(num_cpus=1)(_run_cell)
        pending = [remote.remote(t) for t in tasks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    elif config.workers <= 1:
        for t in tasks:
            yield _run_cell(t)
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(config.workers, maxtasksperchild=1) as pool:
            yield from pool.imap_unordered(_run_cell, tasks)


def run_sweep(config: SweepConfig, progress: bool | None = None) -> dict:
    """Run every missing cell, then rebuild the outputs; returns the summary of every cell."""
    for model in config.models:
        if model not in MODELS:
            raise ValueError(f"unknown model {model!r}; choose from {', '.join(MODELS)}")
    for level in config.levels:
        if level < 3:
            raise ValueError(f"levels start at 3, got {level}")
    os.makedirs(os.path.join(config.out, "scores"), exist_ok=True)
    started = time.perf_counter()
    config_dict = asdict(config)
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    todo_train = [("train", config_dict, m, lv) for m, lv in train_cells(config)
                  if not os.path.exists(os.path.join(model_dir(config, m, lv), "model.pt"))]
    todo_eval = [("eval", config_dict, m, lv) for m, lv in eval_cells(config)
                 if not os.path.exists(scores_path(config, m, lv))]
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo_train) + len(todo_eval), unit="cell", desc="sweep", file=sys.stderr)
    try:
        for kind, model, level, _ in _execute(todo_train, config, "train"):
            if bar is not None:
                bar.set_postfix_str(f"trained {model} L{level}")
                bar.update(1)
        for kind, model, level, _ in _execute(todo_eval, config, "eval"):
            if bar is not None:
                bar.set_postfix_str(f"evaluated {model} L{level}")
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    cells = {(m, lv): _cell_summary(scores_path(config, m, lv)) for m, lv in eval_cells(config)}
    write_outputs(config, cells, time.perf_counter() - started)
    return cells


# --- outputs --------------------------------------------------------------------------------------

def _paper(table: dict, model: str, level: int):
    row = table.get(model)
    if row is None or level not in PAPER_LEVELS:
        return None
    return row[PAPER_LEVELS.index(level)]


def _table(config, cells, key: str, paper: dict, title: str) -> tuple[str, str]:
    levels = list(config.levels)
    md = [f"**{title}**", "", "| model | " + " | ".join(str(lv) for lv in levels) + " |",
          "|---|" + "---|" * len(levels)]
    csv = ["model,source," + ",".join(str(lv) for lv in levels)]
    for model in config.models:
        ours = [cells[(model, lv)][key] for lv in levels]
        md.append(f"| {model} (ours) | " + " | ".join(f"{v:.1f}" for v in ours) + " |")
        csv.append(f"{model},ours," + ",".join(f"{v:.4f}" for v in ours))
        theirs = [_paper(paper, model, lv) for lv in levels]
        if any(v is not None for v in theirs):
            md.append(f"| {model} (paper) | " + " | ".join("-" if v is None else f"{v:.1f}" for v in theirs) + " |")
            csv.append(f"{model},paper," + ",".join("" if v is None else str(v) for v in theirs))
    return "\n".join(md) + "\n", "\n".join(csv) + "\n"


def hsd_tests(config, cells) -> list[dict]:
    """Tukey-Kramer HSD between every pair of models at every level (scipy's ``tukey_hsd``)."""
    from scipy.stats import tukey_hsd

    rows = []
    for level in config.levels:
        samples = []
        for model in config.models:
            with np.load(scores_path(config, model, level)) as data:
                samples.append(data["scores"])
        if len(samples) < 2:
            continue
        result = tukey_hsd(*samples)
        for i, a in enumerate(config.models):
            for j, b in enumerate(config.models):
                if j <= i:
                    continue
                p = float(result.pvalue[i, j])
                rows.append({"level": level, "a": a, "b": b, "mean_diff": float(samples[i].mean() - samples[j].mean()),
                             "p_value": p, "significant": p < HSD_ALPHA})
    return rows


def crossover_level(config, cells, model: str = "local", baseline: str = "rule-based"):
    """First level at which ``baseline`` scores above ``model`` (None if it never does)."""
    if model not in config.models or baseline not in config.models:
        return None
    for level in config.levels:
        if cells[(baseline, level)]["mean"] > cells[(model, level)]["mean"]:
            return level
    return None


def _figures(config, cells) -> None:
    """Figure 7 (mean score vs level) and Figure 8 (normalised to Random: (x - mean) / sd)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = list(config.levels)
    for name, normalise in (("fig7.png", False), ("fig8.png", True)):
        fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
        if normalise and "random" not in config.models:
            ax.text(0.5, 0.5, "Figure 8 normalises to the random model:\nadd random to --models",
                    ha="center", va="center", transform=ax.transAxes)
            ax.set_axis_off()
        else:
            for model in config.models:
                means = np.array([cells[(model, lv)]["mean"] for lv in levels])
                sems = np.array([cells[(model, lv)]["sem"] for lv in levels])
                if normalise:
                    ref_mean = np.array([cells[("random", lv)]["mean"] for lv in levels])
                    ref_sd = np.array([cells[("random", lv)]["std"] for lv in levels])
                    means, sems = (means - ref_mean) / ref_sd, sems / ref_sd
                ax.errorbar(levels, means, yerr=sems, marker="o", capsize=3, label=model)
            ax.set_xlabel("complexity level (board side L)")
            ax.set_ylabel("(mean - mean Random) / sd Random" if normalise else "mean score")
            ax.set_title("Figure 8: normalised to Random" if normalise else "Figure 7: mean score vs complexity")
            ax.axhline(0, color="grey", lw=0.8)
            ax.legend()
        fig.tight_layout()
        tmp = os.path.join(config.out, name + ".tmp.png")
        fig.savefig(tmp)
        plt.close(fig)
        os.replace(tmp, os.path.join(config.out, name))


def write_outputs(config: SweepConfig, cells: dict, wall: float) -> None:
    out = config.out
    t1_md, t1_csv = _table(config, cells, "mean", PAPER_TABLE1, "Table 1: mean score against Pass-Agg")
    t2_md, t2_csv = _table(config, cells, "sem", PAPER_TABLE2, "Table 2: standard error of the mean")
    for name, text in (("table1.md", t1_md), ("table1.csv", t1_csv), ("table2.md", t2_md), ("table2.csv", t2_csv)):
        _atomic_write_text(os.path.join(out, name), text)
    hsd = hsd_tests(config, cells)
    hsd_md = ["| level | model a | model b | mean a - b | p | significant at 0.05 |", "|---|---|---|---|---|---|"]
    hsd_md += [f"| {r['level']} | {r['a']} | {r['b']} | {r['mean_diff']:+.1f} | {r['p_value']:.2g} | "
               f"{'yes' if r['significant'] else 'no'} |" for r in hsd]
    _atomic_write_text(os.path.join(out, "hsd.md"), "\n".join(hsd_md) + "\n")
    _atomic_write_text(os.path.join(out, "hsd.csv"), "level,a,b,mean_diff,p_value,significant\n" + "".join(
        f"{r['level']},{r['a']},{r['b']},{r['mean_diff']:.4f},{r['p_value']:.6g},{int(r['significant'])}\n" for r in hsd))
    _figures(config, cells)
    crossover = crossover_level(config, cells)
    summary = {"config": asdict(config), "cells": {f"{m}-L{lv}": c for (m, lv), c in cells.items()},
               "crossover_rule_based_over_local": crossover, "wall_seconds_this_run": wall}
    _atomic_write_text(os.path.join(out, "sweep.json"), json.dumps(summary, indent=1, default=str))
    _atomic_write_text(os.path.join(out, "report.md"), _report(config, cells, hsd, crossover, wall, t1_md, t2_md))


def _training_seconds(config: SweepConfig) -> float:
    from atlatl_marl.learn.train import METADATA_FILE

    total = 0.0
    for model, level in train_cells(config):
        path = os.path.join(model_dir(config, model, level), METADATA_FILE)
        if os.path.exists(path):
            with open(path) as f:
                total += float(json.load(f).get("wall_seconds") or 0.0)
    return total


def _report(config, cells, hsd, crossover, wall, t1_md, t2_md) -> str:
    import platform

    from atlatl_marl import __version__

    models = ",".join(config.models)
    levels = ",".join(str(lv) for lv in config.levels)
    lines = [
        "# The paper's experiment, regenerated", "",
        "## What was run", "",
        "```", f"atlatl sweep --out {config.out} --levels {levels} --models {models} "
               f"--train-steps {config.train_steps} --eval-games {config.eval_games} --net {config.net} --algo {config.algo} "
               f"--seed {config.seed} --workers {config.workers}"
               + (f" --trained-eval-games {config.trained_eval_games}" if config.trained_eval_games is not None else "")
               + (f" --shared-size {config.shared_size}" if "local-shared" in config.models else ""), "```", "",
        f"- evaluation: {config.eval_games} games a cell against Pass-Agg (red)"
        + (f", {config.trained_eval_games} for trained models" if config.trained_eval_games is not None else "")
        + f"; boards of level L drawn from "
        f"seed {config.seed + EVAL_SEED_BASE} + L (the same boards for every model)",
        f"- trained models: DQN ({config.algo}), {config.net} network, {config.train_steps} steps each, "
        f"learning starts {config.learning_starts_for()}, the paper's other hyperparameters",
        f"- random model: `{config.random_policy}`",
        f"- atlatl-marl {__version__}, Python {platform.python_version()}, numpy {np.__version__}",
        f"- compute in the cells: training {_training_seconds(config):.0f} s (sum of the trained models' wall "
        f"times), evaluation {sum(c.get('seconds', 0.0) for c in cells.values()):.0f} s (sum over cells); "
        f"wall time of this invocation: {wall:.0f} s (cells already on disk are not re-run)", "",
        "## Results", "", t1_md, t2_md,
        "![Figure 7](fig7.png)", "", "![Figure 8](fig8.png)", "",
    ]
    if "local" in config.models and "global" in config.models:
        wins = [lv for lv in config.levels if cells[("local", lv)]["mean"] > cells[("global", lv)]["mean"]]
        significant_wins = [r["level"] for r in hsd if r["a"] == "local" and r["b"] == "global"
                            and r["significant"] and r["mean_diff"] > 0]
        lines.append(f"- Local's mean is above Global's at levels {wins or 'none'} of {list(config.levels)}; "
                     f"significantly (HSD, alpha {HSD_ALPHA}) at {significant_wins or 'none'}.")
    if crossover is not None or ("local" in config.models and "rule-based" in config.models):
        lines.append(f"- Rule-Based first overtakes Local at level {crossover}." if crossover is not None
                     else "- Rule-Based never overtakes Local in these levels.")
    significant = sum(r["significant"] for r in hsd)
    lines.append(f"- Tukey-Kramer HSD (alpha {HSD_ALPHA}): {significant} of {len(hsd)} model pairs differ "
                 "significantly (details in hsd.md).")
    return "\n".join(lines) + "\n"


# --- command line -------------------------------------------------------------------------------

def _levels(text: str) -> tuple:
    out = []
    for part in text.replace(",", " ").split():
        if "-" in part or ".." in part:
            a, b = part.replace("..", "-").split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    if not out or min(out) < 3:
        raise argparse.ArgumentTypeError("levels are board sides L >= 3, e.g. 3-12 or 3,5,8")
    return tuple(sorted(set(out)))


def _models(text: str) -> tuple:
    names = tuple(m.strip() for m in text.split(",") if m.strip())
    bad = [m for m in names if m not in MODELS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown model(s) {bad}; choose from {', '.join(MODELS)}")
    return names


def add_parser(subparsers) -> None:
    d = SweepConfig(out="")
    p = subparsers.add_parser(
        "sweep", help="regenerate the paper's tables, figures and HSD test",
        description="Train what needs training and evaluate every model against Pass-Agg at every level; "
                    "writes tables (Markdown, CSV, the paper's numbers beside ours), figures, the HSD "
                    "test and a report to --out. Re-running continues a killed sweep.",
        formatter_class=DefaultsHelpFormatter)
    p.add_argument("--out", default="runs/sweep", help="output folder")
    p.add_argument("--levels", type=_levels, default=d.levels, help="levels, e.g. 3-12 or 3,5,8")
    p.add_argument("--models", type=_models, default=d.models, help=f"comma list of {', '.join(MODELS)}")
    p.add_argument("--train-steps", type=int, default=d.train_steps, help="DQN steps per trained model")
    p.add_argument("--eval-games", type=int, default=d.eval_games, help="games per evaluation cell")
    p.add_argument("--trained-eval-games", type=int, default=None,
                   help="games per cell for the trained models (default: --eval-games)")
    p.add_argument("--net", choices=("paper", "small"), default=d.net, help="network of trained models")
    p.add_argument("--algo", choices=("dqn", "masked-dqn"), default=d.algo, help="learning algorithm")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the whole sweep")
    p.add_argument("--workers", type=int, default=d.workers, help="cells run at once (local processes)")
    p.add_argument("--random-policy", choices=("random", "random-uniform"), default=d.random_policy,
                   help="which random actor the random model is")
    p.add_argument("--shared-size", type=int, default=d.shared_size, help="training level of local-shared")
    p.add_argument("--backend", choices=("local", "ray"), default=d.backend,
                   help="local processes, or Ray tasks (optional extra)")
    p.add_argument("--ray-address", default=None, help="ray.init(address=...) for a cluster (default: local)")
    p.add_argument("--resume-training", action="store_true",
                   help="continue cut-short training cells from their checkpoints (not bit-identical)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_sweep_command)


def run_sweep_command(args) -> int:
    from atlatl_marl.cli import CommandError

    if args.eval_games < 2 or args.train_steps < 1:
        raise CommandError("--eval-games must be at least 2 and --train-steps at least 1")
    config = SweepConfig(out=args.out, levels=args.levels, models=args.models, train_steps=args.train_steps,
                         eval_games=args.eval_games, net=args.net, algo=args.algo, seed=args.seed,
                         workers=args.workers, random_policy=args.random_policy, shared_size=args.shared_size,
                         backend=args.backend, ray_address=args.ray_address,
                         resume_training=args.resume_training, trained_eval_games=args.trained_eval_games)
    try:
        cells = run_sweep(config, progress=False if args.no_progress else None)
    except (ValueError, RuntimeError) as exc:
        raise CommandError(str(exc)) from None
    print(open(os.path.join(config.out, "table1.md")).read())
    crossover = crossover_level(config, cells)
    if crossover is not None:
        print(f"Rule-Based first overtakes Local at level {crossover}")
    print(f"outputs in {config.out}: table1/2 (.md, .csv), hsd.md, fig7.png, fig8.png, report.md")
    return 0
