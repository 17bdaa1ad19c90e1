"""Running a sweep: training and evaluation cells, on local processes or Ray, then the outputs.

Every finished cell is one file written atomically (:func:`atlatl_marl.files.atomic_write`), so
a sweep killed at any point and run again picks up where it stopped, never repeating or losing
a cell (see :mod:`atlatl_marl.sweep`).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict

import numpy as np

from atlatl_marl.errors import UsageError
from atlatl_marl.files import atomic_write
from atlatl_marl.learn.checkpoints import METADATA_FILE, MODEL_FILE, RUN_FILE
from atlatl_marl.sweep.config import (TRAIN_SEED_OFFSET, TRAINED, SweepConfig, eval_cells, eval_seed, model_dir,
                                      scores_path, train_cells)
from atlatl_marl.sweep.report import write_outputs


def run_train_cell(config: SweepConfig, model: str, level: int) -> dict:
    """Train (or resume, or skip when done) one model; returns its metadata."""
    from atlatl_marl.learn.config import TrainConfig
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
        import shutil

        shutil.rmtree(out)
    settings = config.train_settings()
    tc = TrainConfig(**settings, out=out, obs=TRAINED[model], size=level,
                     seed=config.seed + 1000 * level + TRAIN_SEED_OFFSET[model],
                     checkpoint_every=max(1000, settings["steps"] // 5), eval_every=0, eval_games=0,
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


def _run_cell(args):
    kind, config_dict, model, level = args
    config = SweepConfig(**config_dict)
    if kind == "train":
        return kind, model, level, run_train_cell(config, model, level)
    return kind, model, level, run_eval_cell(config, model, level)


# --- running the cells --------------------------------------------------------------------------

def _execute(tasks, config: SweepConfig):
    """Run cell tasks with the chosen backend; yields results as they finish."""
    if not tasks:
        return
    if config.backend == "ray":
        try:
            import ray
        except ImportError:
            raise UsageError("backend ray needs Ray: pip install 'ray[default]'") from None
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
    os.makedirs(os.path.join(config.out, "scores"), exist_ok=True)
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
