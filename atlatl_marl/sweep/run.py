"""Running a sweep: training and evaluation cells, on local processes or Ray, then the outputs.

Every finished cell is one file written atomically (:func:`atlatl_marl.files.atomic_write`), so
a sweep killed at any point and run again picks up where it stopped, never repeating or losing
a cell (see :mod:`atlatl_marl.sweep`). A cell found in the folder is reused only when it was
made with this sweep's settings (a training cell's ``run.json``; an evaluation cell's games,
seed, player and, for a trained model, the digest of the model file it played); any other is
refused, or recomputed with ``force``. One sweep at a time works in a folder (a lock on
``OUT/.sweep.lock``), and local worker processes end when the sweep's process dies.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from dataclasses import asdict, fields

import numpy as np

from atlatl_marl.errors import UsageError
from atlatl_marl.files import atomic_write, file_digest, shown
from atlatl_marl.learn.checkpoints import METADATA_FILE, MODEL_FILE, RUN_FILE
from atlatl_marl.learn.config import upgraded_settings
from atlatl_marl.learn.dqn import run_buffer
from atlatl_marl.settings import SettingError, field_default
from atlatl_marl.sweep.backends import folder_lock, run_tasks
from atlatl_marl.sweep.config import (SUMMARY_FILE, TRAINED, SweepConfig, eval_cells, eval_seed, model_dir, scores_path,
                                      train_cells, train_config)
from atlatl_marl.sweep.report import write_outputs


#: The lock file that keeps a second sweep out of a folder while one runs there.
LOCK_FILE = ".sweep.lock"


def run_train_cell(config: SweepConfig, model: str, level: int) -> dict:
    """Train (or resume, or skip when done) one model; returns its metadata."""
    from atlatl_marl.learn.train import train

    out = model_dir(config, model, level)
    meta_path = os.path.join(out, METADATA_FILE)
    if os.path.exists(os.path.join(out, MODEL_FILE)) and os.path.exists(meta_path):
        with open(meta_path) as f:
            return json.load(f)
    resume = config.resume_training and os.path.exists(os.path.join(out, RUN_FILE))
    if not resume and os.path.exists(out):
        # an unfinished run of a killed sweep starts again from scratch, so that the model (and
        # every file after it) is the one an unbroken sweep would have trained
        shutil.rmtree(out)
    return train(train_config(config, model, level), resume=resume).metadata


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
    meta = {"model": model, "level": level, "red": "pass-agg", **expected_eval_meta(config, model, level),
            "seconds": seconds}
    scores = result.scores.astype(np.float64)
    atomic_write(path, lambda f: np.savez_compressed(f, scores=scores, meta=np.array(json.dumps(meta))))
    return _cell_summary(path)


def _cell_summary(path: str) -> dict:
    with np.load(path) as data:
        scores = data["scores"]
        meta = json.loads(str(data["meta"]))
    n = len(scores)
    meta.update(mean=float(scores.mean()), std=float(scores.std(ddof=1)) if n > 1 else 0.0, n=n)
    meta["sem"] = meta["std"] / math.sqrt(n) if n > 1 else 0.0
    return meta


# --- which cells may be reused ---------------------------------------------------------------------

def expected_eval_meta(config: SweepConfig, model: str, level: int) -> dict:
    """What an evaluation cell of this sweep records about how it was made."""
    meta = {"games": int(config.games_for(model)), "seed": eval_seed(config, level)}
    if model in TRAINED:
        meta["blue"] = model
        model_file = os.path.join(model_dir(config, model, level), MODEL_FILE)
        meta["model_sha256"] = file_digest(model_file) if os.path.exists(model_file) else None
    else:
        meta["blue"] = "pass-agg" if model == "rule-based" else config.random_policy
    return meta


def _differences(saved: dict, expected: dict) -> list[str]:
    return [f"{key}={shown(saved.get(key))} (this sweep: {shown(value)})" for key, value in expected.items()
            if saved.get(key) != value]


def _field(config, name: str):
    return next(f for f in fields(config) if f.name == name)


def stale_train_cell(config: SweepConfig, model: str, level: int) -> list[str]:
    """How the training cell in the folder differs from this sweep's (empty: none there, or the same)."""
    path = os.path.join(model_dir(config, model, level), RUN_FILE)
    if not os.path.exists(path):
        return []
    try:
        with open(path) as f:
            saved = json.load(f)
    except (OSError, ValueError):
        return [f"{RUN_FILE} unreadable"]
    wanted = train_config(config, model, level)
    expected = {name: value for name, value in wanted.saved().items()
                if name != "out" and not _field(wanted, name).metadata.get("invocation")}
    expected = json.loads(json.dumps(expected))  # tuples as the saved lists
    if not isinstance(saved, dict):
        saved = {}
    try:  # a cell of an earlier version, in this version's terms
        saved = upgraded_settings(saved)
    except SettingError as exc:
        return [str(exc)]
    # a setting added after the cell was trained was then at its default
    saved = {**{name: field_default(type(wanted), name) for name in expected if name not in saved}, **saved}
    if isinstance(saved.get("buffer_size"), int) and isinstance(saved.get("steps"), int):
        saved["buffer_size"] = run_buffer(saved["buffer_size"], saved["steps"])  # as TrainConfig caps it (older cells did not)
    return _differences(saved, expected)


def stale_eval_cell(config: SweepConfig, model: str, level: int) -> list[str]:
    """How the evaluation cell in the folder differs from this sweep's (empty: none, or the same)."""
    path = scores_path(config, model, level)
    if not os.path.exists(path):
        return []
    try:
        with np.load(path) as data:
            saved = json.loads(str(data["meta"]))
    except (OSError, ValueError, KeyError):
        return ["its file is unreadable"]
    return _differences(saved if isinstance(saved, dict) else {}, expected_eval_meta(config, model, level))


def check_borrowed(config: SweepConfig) -> None:
    """UsageError unless every model ``--models-from`` lends is there, at every level, with the
    ``sweep.json`` of the sweep that trained it."""
    for model, folder in config.borrowed().items():
        if not os.path.isfile(os.path.join(folder, SUMMARY_FILE)):
            raise UsageError(f"--models-from {model}={folder}: no {SUMMARY_FILE} there (not a sweep's folder?)")
        missing = [level for level in config.levels
                   if not os.path.isfile(os.path.join(model_dir(config, model, level), MODEL_FILE))]
        if missing:
            raise UsageError(f"--models-from {model}={folder}: no trained {model} model at "
                             f"L = {', '.join(map(str, missing))} ({model_dir(config, model, missing[0])})")


def check_cells(config: SweepConfig, force: bool = False) -> None:
    """Refuse (UsageError) a folder holding cells made with other settings, or, with ``force``,
    remove them so that they are computed again."""
    kinds = [(train_cells, stale_train_cell, model_dir, "was trained", "train it again", shutil.rmtree),
             (eval_cells, stale_eval_cell, scores_path, "was made", "compute it again", os.remove)]
    for cells, stale, where, made, again, remove in kinds:
        for model, level in cells(config):
            diff = stale(config, model, level)
            if diff and not force:
                raise UsageError(f"{where(config, model, level)} {made} with other settings: {'; '.join(diff[:3])}; "
                                 f"use another --out, or --force to {again}")
            if diff:
                remove(where(config, model, level))


def _run_cell(args):
    kind, config_dict, model, level = args
    config = SweepConfig(**config_dict)
    if kind == "train":
        return kind, model, level, run_train_cell(config, model, level)
    return kind, model, level, run_eval_cell(config, model, level)


# --- running the cells --------------------------------------------------------------------------

def _execute(tasks, config: SweepConfig):
    """Run cell tasks with the chosen backend; yields results as they finish."""
    yield from run_tasks(_run_cell, tasks, config.backend, config.workers, config.ray_address)


def run_sweep(config: SweepConfig, progress: bool | None = None, force: bool = False) -> dict:
    """Run every missing cell, then rebuild the outputs; returns the summary of every cell.
    Cells made with other settings are refused, or computed again with ``force``."""
    if os.path.exists(config.out) and not os.path.isdir(config.out):
        raise SettingError(lambda n: f"{n('out', config.out)} is a file, not a folder")
    import importlib.util

    for module in ("matplotlib", "scipy"):  # the outputs need them: say so before any training
        if importlib.util.find_spec(module) is None:
            raise ModuleNotFoundError(f"No module named {module!r}", name=module)
    try:
        os.makedirs(os.path.join(config.out, "scores"), exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot make the sweep folder {config.out}: {exc.strerror or exc}") from None
    check_borrowed(config)
    with folder_lock(config.out, LOCK_FILE, "sweep"):
        check_cells(config, force)
        return _run_cells(config, progress)


def _run_cells(config: SweepConfig, progress: bool | None) -> dict:
    started = time.perf_counter()
    config_dict = asdict(config)
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    todo_train = [("train", config_dict, m, lv) for m, lv in train_cells(config)
                  if not os.path.exists(os.path.join(model_dir(config, m, lv), MODEL_FILE))]
    todo_eval = [("eval", config_dict, m, lv) for m, lv in eval_cells(config)
                 if not os.path.exists(scores_path(config, m, lv))]
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo_train) + len(todo_eval), unit="cell", desc="sweep", file=sys.stderr)
    try:
        for kind, model, level, _ in _execute(todo_train, config):
            if bar is not None:
                bar.set_postfix_str(f"trained {model} L{level}")
                bar.update(1)
        for kind, model, level, _ in _execute(todo_eval, config):
            if bar is not None:
                bar.set_postfix_str(f"evaluated {model} L{level}")
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    cells = {(m, lv): _cell_summary(scores_path(config, m, lv)) for m, lv in eval_cells(config)}
    write_outputs(config, cells, time.perf_counter() - started)
    return cells
