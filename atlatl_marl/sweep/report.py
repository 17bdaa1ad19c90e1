"""The sweep's outputs: Tables 1 and 2 beside the paper's, the HSD test, Figures 7 and 8, the report.

Everything here is rebuilt from the cell files; every file is written atomically
(:mod:`atlatl_marl.files`). matplotlib and scipy are imported inside the functions.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, fields

import numpy as np

from atlatl_marl.files import atomic_write, atomic_write_json, atomic_write_text
from atlatl_marl.learn.checkpoints import METADATA_FILE
from atlatl_marl.sweep.config import (EVAL_SEED_BASE, PAPER_LEVELS, SUMMARY_FILE, TRAINED, SweepConfig, mixed_level,
                                      mixed_name, model_dir, scores_path, train_cells, train_config)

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
HSD_ALPHA = 0.05


def command_line(config: SweepConfig) -> str:
    """The ``atlatl sweep`` command of ``config``: every option it sets, from the fields' flags."""
    words = ["atlatl", "sweep"]
    for f in fields(config):
        flags, value = f.metadata.get("flags"), getattr(config, f.name)
        if not flags or value is None or value is False:
            continue
        words.append(flags[0])
        if value is not True:
            words.append(",".join(map(str, value)) if isinstance(value, tuple) else str(value))
    return " ".join(words)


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
        atomic_write(os.path.join(config.out, name), lambda f: fig.savefig(f, format="png"))
        plt.close(fig)


def write_outputs(config: SweepConfig, cells: dict, wall: float) -> None:
    out = config.out
    t1_md, t1_csv = _table(config, cells, "mean", PAPER_TABLE1, "Table 1: mean score against Pass-Agg")
    t2_md, t2_csv = _table(config, cells, "sem", PAPER_TABLE2, "Table 2: standard error of the mean")
    for name, text in (("table1.md", t1_md), ("table1.csv", t1_csv), ("table2.md", t2_md), ("table2.csv", t2_csv)):
        atomic_write_text(os.path.join(out, name), text)
    hsd = hsd_tests(config, cells)
    hsd_md = ["| level | model a | model b | mean a - b | p | significant at 0.05 |", "|---|---|---|---|---|---|"]
    hsd_md += [f"| {r['level']} | {r['a']} | {r['b']} | {r['mean_diff']:+.1f} | {r['p_value']:.2g} | "
               f"{'yes' if r['significant'] else 'no'} |" for r in hsd]
    atomic_write_text(os.path.join(out, "hsd.md"), "\n".join(hsd_md) + "\n")
    atomic_write_text(os.path.join(out, "hsd.csv"), "level,a,b,mean_diff,p_value,significant\n" + "".join(
        f"{r['level']},{r['a']},{r['b']},{r['mean_diff']:.4f},{r['p_value']:.6g},{int(r['significant'])}\n" for r in hsd))
    _figures(config, cells)
    crossover = crossover_level(config, cells)
    summary = {"config": asdict(config), "cells": {f"{m}-L{lv}": c for (m, lv), c in cells.items()},
               "crossover_rule_based_over_local": crossover, "wall_seconds_this_run": wall}
    atomic_write_json(os.path.join(out, SUMMARY_FILE), summary, indent=1)
    atomic_write_text(os.path.join(out, "report.md"), _report(config, cells, hsd, crossover, wall, t1_md, t2_md))


def _trained_metadata(config: SweepConfig, cells=None) -> list[dict]:
    """The ``model.json`` of every model the sweep trained (or of ``cells``) found in its folder."""
    found = []
    for model, level in train_cells(config) if cells is None else cells:
        path = os.path.join(model_dir(config, model, level), METADATA_FILE)
        if os.path.exists(path):
            with open(path) as f:
                found.append(json.load(f))
    return found


def _teacher_rounds(config: SweepConfig) -> str:
    """```flat-mc:rollouts=32`, 96,000 labels in 6 rounds a model at L = 3; ...``: the teacher,
    its labels and rounds by level (a preset may give them by board side)."""
    by_setting: dict[tuple, list[int]] = {}
    for level in config.levels:
        if config.is_mixed("local", level):
            continue
        trained = train_config(config, "local", level)
        by_setting.setdefault((trained.teacher, trained.teacher_labels, trained.teacher_rounds), []).append(level)
    parts = [f"`{teacher}`, {labels:,} labels in {rounds} rounds a model"
             + (f" at L = {', '.join(map(str, levels))}" if len(by_setting) > 1 or config.local_mixed else "")
             for (teacher, labels, rounds), levels in by_setting.items()]
    if config.local_mixed:
        mixed = train_config(config, "local", mixed_level(config))
        parts.append(f"`{mixed.teacher}`, {mixed.teacher_labels:,} labels in {mixed.teacher_rounds} rounds for "
                     f"the one local model of L = {mixed_name(config.local_mixed)}")
    return "; ".join(parts)


def _training_description(config: SweepConfig, trained_metadata: list[dict]) -> str:
    """How the sweep's models were trained, in one line: the settings it resolves to (its
    preset's included) and the steps the models reached (``trained_metadata``: their
    ``model.json``)."""
    from atlatl_marl.learn.config import TrainConfig

    trained = TrainConfig(**config.train_settings(), out="unused", size=min(config.levels))
    here = [model for model in config.models if model in TRAINED and model not in config.borrowed()]
    line = (f"- trained models ({', '.join(here)}): " if config.borrowed() else "- trained models: ")
    line += f"{trained.algo} ({trained.preset} preset), {trained.net} network, "
    if trained.has_teacher:
        line += f"learned from a teacher first with the {trained.teacher_loss} loss ({_teacher_rounds(config)}), "
        if trained.teacher_average:
            line += f"each model the mean of its last {trained.teacher_average} rounds' weights, "
    line += f"{config.train_steps:,} {'DQN steps after' if trained.has_teacher else 'steps each'}"
    if config.max_minutes:
        line += f" or {config.max_minutes:g} minutes, whichever came first"
    if config.train_steps:
        line += f", learning starts {trained.learning_starts:,}"
    if trained.demonstrations:
        options = [f"`--imitation {trained.imitation}`", f"`--imitation-weight {trained.imitation_weight:g}`"]
        if trained.imitation_decay_steps:
            options.append(f"`--imitation-decay-steps {trained.imitation_decay_steps:,}`")
        line += f", warm-started from {trained.demonstrations:,} of Pass-Agg's decisions ({', '.join(options)})"
    if trained.exploration_initial_eps != 1.0:
        line += f", first epsilon {trained.exploration_initial_eps:g}"
    if trained.n_step > 1:
        line += f", {trained.n_step}-step returns"
    line += ("; the paper's other hyperparameters" if trained.preset == "paper"
             else "; the preset's other settings (docs/learning.md)")
    steps = [int(meta["steps"]) for meta in trained_metadata if "steps" in meta]
    if steps:
        line += f"; steps reached: {min(steps):,} to {max(steps):,}"
    if config.local_mixed:
        line += (f"\n- local at L = {mixed_name(config.local_mixed, ', ')}: one model trained on all these sizes at once "
                 f"(`atlatl train --size {mixed_level(config)} --mixed-sizes {mixed_name(config.local_mixed, ',')}`), "
                 "evaluated at each; one model per level elsewhere")
    return line


def _borrowed_description(config: SweepConfig) -> list[str]:
    """A line for each model ``--models-from`` lends: where it comes from and how that sweep
    trained it (from its ``sweep.json``)."""
    lines = []
    for model, folder in config.borrowed().items():
        cells = [(model, level) for level in config.levels]
        meta = _trained_metadata(config, cells)
        seconds = sum(float(m.get("wall_seconds") or 0.0) for m in meta)
        line = f"- {model}: the models of the sweep in `{folder}`, evaluated here, not trained ({seconds:.0f} s of training there)"
        try:
            with open(os.path.join(folder, SUMMARY_FILE)) as f:
                saved = json.load(f)["config"]
            known = {f.name for f in fields(SweepConfig)}
            earlier = SweepConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in saved.items() if k in known})
            how = _training_description(earlier, meta).split("\n")[0].split(": ", 1)[1]
            line += f"; that sweep ran `{command_line(earlier)}` and trained them as: {how}"
        except (OSError, ValueError, KeyError, TypeError, IndexError):
            line += "; its sweep.json does not read as a sweep's settings"
        lines.append(line)
    return lines


def _report(config, cells, hsd, crossover, wall, t1_md, t2_md) -> str:
    import platform

    from atlatl_marl import __version__

    trained = _trained_metadata(config)
    training_seconds = sum(float(meta.get("wall_seconds") or 0.0) for meta in trained)
    lines = [
        "# The paper's experiment, regenerated", "",
        "## What was run", "",
        "```", command_line(config), "```", "",
        f"- evaluation: {config.eval_games} games a cell against Pass-Agg (red)"
        + (f", {config.trained_eval_games} for trained models" if config.trained_eval_games is not None else "")
        + f"; boards of level L drawn from "
        f"seed {config.seed + EVAL_SEED_BASE} + L (the same boards for every model)",
        _training_description(config, trained),
        *_borrowed_description(config),
        f"- random model: `{config.random_policy}`",
        f"- atlatl-marl {__version__}, Python {platform.python_version()}, numpy {np.__version__}",
        f"- compute in the cells: training {training_seconds:.0f} s (sum of the trained models' wall "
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
