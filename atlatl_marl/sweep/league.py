"""A league: every ordered pair of policies (each as blue against each as red), ranked.

Each cell is exactly ``atlatl pit --blue A --red B`` with the league's games and seed (the same
games, the same scores: :func:`atlatl_marl.play.batched.pit_specs`), saved as one file written
atomically in ``OUT/cells/``, so a league killed at any point and run again picks up where it
stopped. A cell is reused only when it was made with this league's settings (the two specs, the
scenario, games, seed and, for a trained model, the digest of its file); any other is refused,
or computed again with ``force``. Adding a policy to a league computes only the new pairs.

The outputs in ``OUT``: ``matrix.csv`` and ``matrix.json`` (blue's mean score and its standard
error for every pair, with wins, draws and losses), ``ranking.csv`` and ``league.md`` (each
policy's mean margin over the field with its SEM, and Bradley-Terry ratings on the Elo scale
from the games' outcomes with bootstrap 95% intervals), and ``heatmap.png``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from atlatl_marl.errors import UsageError
from atlatl_marl.files import atomic_write, atomic_write_json, atomic_write_text, file_digest, shown
from atlatl_marl.sweep.backends import BACKENDS, folder_lock, run_tasks
from policies import canonical_spec
from policies.registry import echo

LOCK_FILE = ".league.lock"
CELLS_DIR = "cells"
#: The most policies one league takes (cells grow as the square).
MAX_POLICIES = 32
#: Bootstrap samples of the ratings' intervals, and the virtual draws between every two policies
#: that keep a policy that always wins (or always loses) at a finite rating.
BOOTSTRAP_SAMPLES = 500
PRIOR_DRAWS = 1.0
ELO_PER_NAT = 400.0 / math.log(10.0)


@dataclass(frozen=True)
class LeagueConfig:
    """One league: its policies (specs), where its games come from, how many, its seed."""

    policies: tuple[str, ...]
    out: str
    games: int = 1000
    seed: int = 0
    size: int | None = None
    scenario: str | None = None
    workers: int = 1
    backend: str = "local"
    ray_address: str | None = None

    def __post_init__(self):
        from atlatl_marl.play.pit import MAX_GAMES

        if len(self.policies) < 2:
            raise ValueError("a league needs at least two policies")
        if len(self.policies) > MAX_POLICIES:
            raise ValueError(f"a league takes at most {MAX_POLICIES} policies, got {len(self.policies)}")
        canonical = tuple(canonical_spec(spec) for spec in self.policies)  # ValueError for a bad spec
        for k, spec in enumerate(canonical):
            if spec in canonical[:k]:
                first = self.policies[canonical.index(spec)]
                raise ValueError(f"a policy is listed twice: {echo(first)} and {echo(self.policies[k])} are both {spec}")
        object.__setattr__(self, "policies", canonical)  # the one name of each policy, in every table
        if not 1 <= self.games <= MAX_GAMES:
            raise ValueError(f"games must be in 1..{MAX_GAMES:,}, got {self.games}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if (self.size is None) == (self.scenario is None):
            raise ValueError("give a board size or a scenario file, one of them")

    def source(self):
        from atlatl_marl.engine.source import ScenarioSource

        return ScenarioSource.of(size=self.size, scenario=self.scenario)


def split_policies(text: str) -> list[str]:
    """``A,B:k=v,k2=v2,C`` as the specs A, ``B:k=v,k2=v2`` and C: a comma-separated part that
    holds ``=`` but no ``:`` continues the options of the spec before it."""
    specs: list[str] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        if specs and "=" in part and ":" not in part.split("=", 1)[0] and ":" in specs[-1]:
            specs[-1] += "," + part
        else:
            specs.append(part)
    return specs


def cell_file(blue: str, red: str) -> str:
    """The file name of a pair's cell: readable, and unique through a digest of the two specs."""
    def slug(spec):
        return re.sub(r"[^A-Za-z0-9.=-]+", "_", spec)[:40]

    digest = hashlib.sha256(json.dumps([blue, red]).encode()).hexdigest()[:10]
    return f"{slug(blue)}__{slug(red)}__{digest}.npz"


def model_file_of(spec: str) -> str | None:
    """The model file a spec plays (``model:PATH``, ``dqn:PATH``, ``az:model=PATH,...``; a committed
    model's name resolved), None for a policy that reads none."""
    from atlatl_marl.learn.zoo import resolve_model_name
    from policies import is_model_name, parse_spec

    if not is_model_name(spec):
        return None
    try:
        entry, arguments = parse_spec(spec)
    except ValueError:
        return None
    path = arguments if entry.argument else arguments.get("model")
    if not path:
        return None
    try:
        return resolve_model_name(path)
    except UsageError:  # an unknown name: the policy says so when it is built
        return path


def _model_digest(spec: str) -> str | None:
    path = model_file_of(spec)
    return file_digest(path) if path is not None and os.path.isfile(path) else None


#: What a cell records about how it was made (:func:`expected_meta`), in this order.
CELL_META_KEYS = ("blue", "red", "scenario", "scenario_sha256", "games", "seed", "blue_model_sha256",
                  "red_model_sha256")


def expected_meta(config: LeagueConfig, blue: str, red: str) -> dict:
    """What a cell of this league records about how it was made: a scenario file by its content
    (two files of one name are two scenarios), a model by its file's."""
    scenario_digest = file_digest(config.scenario) if config.scenario and os.path.isfile(config.scenario) else None
    return dict(zip(CELL_META_KEYS, (blue, red, config.source().describe(), scenario_digest, int(config.games),
                                     int(config.seed), _model_digest(blue), _model_digest(red)), strict=True))


def _cell_path(config: LeagueConfig, blue: str, red: str) -> str:
    return os.path.join(config.out, CELLS_DIR, cell_file(blue, red))


class CellError(UsageError):
    """A league cell that cannot be used: unreadable, damaged, or not what its meta says."""


#: The largest meta a cell may hold: a few hundred bytes of specs and digests.
MAX_CELL_META_BYTES = 64 * 1024


def _cell_bytes_bound(games: int) -> int:
    """What a cell of ``games`` scores may take, on disk or inflated: 8 bytes a score and its meta."""
    return 8 * int(games) + MAX_CELL_META_BYTES + 4096


def read_cell_meta(path: str, max_games: int) -> tuple[dict, bytes]:
    """A cell's meta and its file's bytes, read as every run file is read: a regular file of at
    most what ``max_games`` scores take, its zip directory checked before anything is inflated,
    the meta strict JSON, an object with the keys of :func:`expected_meta`. CellError in one
    line otherwise."""
    import io
    import zipfile

    from atlatl_marl.files import check_zip, display_name, read_bytes, strict_loads

    name = display_name(path)
    bound = _cell_bytes_bound(max_games)
    raw = read_bytes(path, bound, CellError)
    check_zip(raw, name, bound, CellError)
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as data:
            if set(data.files) != {"scores", "meta"}:
                raise CellError(f"{name}: holds {sorted(data.files)}, not a league cell's scores and meta")
            meta_array = data["meta"]
            if meta_array.dtype.kind != "U" or meta_array.shape != () or meta_array.nbytes > 4 * MAX_CELL_META_BYTES:
                raise CellError(f"{name}: its meta is not one string")
            meta = strict_loads(str(meta_array))
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError, RecursionError) as exc:
        raise CellError(f"{name}: not a readable league cell ({type(exc).__name__})") from None
    if not isinstance(meta, dict) or not set(CELL_META_KEYS) <= set(meta):
        raise CellError(f"{name}: its meta is not an object with the keys {', '.join(CELL_META_KEYS)}")
    return meta, raw


def read_cell(path: str, max_games: int = 10**8) -> tuple[np.ndarray, dict]:
    """A cell's scores and meta, checked against each other: the scores one finite number a game,
    exactly as many as the meta's ``games``. CellError in one line otherwise."""
    meta, raw = read_cell_meta(path, max_games)
    return _checked_scores(path, meta, raw, max_games), meta


def _checked_scores(path: str, meta: dict, raw: bytes, max_games: int) -> np.ndarray:
    """The scores of the cell ``raw`` (read by :func:`read_cell_meta`), checked against ``meta``."""
    import io

    from atlatl_marl.files import display_name

    name = display_name(path)
    games = meta.get("games")
    if isinstance(games, bool) or not isinstance(games, int) or not 1 <= games <= max_games:
        raise CellError(f"{name}: its meta's games is not a count of games")
    with np.load(io.BytesIO(raw), allow_pickle=False) as data:
        scores = data["scores"]
    if scores.ndim != 1 or scores.dtype.kind not in "fiu" or len(scores) != games:
        raise CellError(f"{name}: holds {scores.shape} scores of {scores.dtype}, where its meta says {games} games")
    scores = scores.astype(np.float64)
    if not np.all(np.isfinite(scores)):
        raise CellError(f"{name}: a score is not a finite number")
    return scores


def play_cell(task) -> tuple[str, str, float]:
    """Play one pair's games (a worker's task) and save them; returns (blue, red, seconds)."""
    config_dict, blue, red = task
    config = LeagueConfig(**{**config_dict, "policies": tuple(config_dict["policies"])})
    from atlatl_marl.play.batched import pit_specs

    meta = expected_meta(config, blue, red)
    result = pit_specs(blue, red, config.source(), config.games, seed=config.seed, workers=1, progress=False)
    meta["seconds"] = result.seconds
    meta["decisions"] = int(result.decisions)
    scores = np.asarray(result.scores, dtype=np.float64)
    path = _cell_path(config, blue, red)
    atomic_write(path, lambda f: np.savez_compressed(f, scores=scores, meta=np.array(json.dumps(meta))))
    return blue, red, result.seconds


def stale_cell(config: LeagueConfig, blue: str, red: str) -> list[str]:
    """How the pair's cell in the folder differs from this league's (empty: none there, or the
    same); its meta is compared before its scores are read, and the scores then checked."""
    path = _cell_path(config, blue, red)
    if not os.path.lexists(path):
        return []
    try:
        saved, raw = read_cell_meta(path, config.games)
        expected = expected_meta(config, blue, red)
        diff = [f"{k}={shown(saved.get(k))} (this league: {shown(v)})" for k, v in expected.items() if saved.get(k) != v]
        if not diff:
            _checked_scores(path, saved, raw, config.games)  # the file read once
    except CellError as exc:
        return [f"it is damaged ({str(exc).splitlines()[0]})"]
    return diff


def pairs(config: LeagueConfig) -> list[tuple[str, str]]:
    return [(b, r) for b in config.policies for r in config.policies]


def run_league(config: LeagueConfig, force: bool = False, progress: bool | None = None) -> dict:
    """Play every missing cell, then write the outputs; returns the league's summary."""
    from policies import make_policy

    for spec in config.policies:  # a bad spec or model fails here, before any game
        try:
            make_policy(spec)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if os.path.exists(config.out) and not os.path.isdir(config.out):
        raise UsageError(f"--out {config.out} is a file, not a folder")
    try:
        os.makedirs(os.path.join(config.out, CELLS_DIR), exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot make the league folder {config.out}: {exc.strerror or exc}") from None
    with folder_lock(config.out, LOCK_FILE, "league"):
        for blue, red in pairs(config):
            diff = stale_cell(config, blue, red)
            if diff and not force:
                raise UsageError(f"the cell {blue} vs {red} in {config.out} was made with other settings: "
                                 f"{'; '.join(diff[:3])}; use another --out, or --force to play it again")
            if diff:
                try:
                    os.remove(_cell_path(config, blue, red))
                except OSError as exc:
                    raise UsageError(f"cannot replace the cell {blue} vs {red} in {config.out}: "
                                     f"{exc.strerror or exc}") from None
        todo = [(b, r) for b, r in pairs(config) if not os.path.lexists(_cell_path(config, b, r))]
        started = time.perf_counter()
        try:
            _play_cells(config, todo, progress)
        except OSError as exc:  # a cell that cannot be written: a full or read-only folder
            raise UsageError(f"cannot write the league's cells in {config.out}: {exc.strerror or exc}") from None
        summary = summarize(config)
        summary["seconds_this_run"] = time.perf_counter() - started
        write_outputs(config, summary)
        return summary


def _play_cells(config: LeagueConfig, todo, progress: bool | None) -> None:
    if not todo:
        return
    config_dict = {**asdict(config), "policies": list(config.policies)}
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="cell", desc="league", file=sys.stderr)
    try:
        tasks = [(config_dict, b, r) for b, r in todo]
        for k, (blue, red, seconds) in enumerate(run_tasks(play_cell, tasks, config.backend, config.workers,
                                                           config.ray_address), 1):
            line = f"league: {k}/{len(todo)} {blue} (blue) vs {red} (red): {config.games} games in {seconds:.1f} s"
            if bar is not None:
                bar.write(line, file=sys.stderr)
                bar.update(1)
            else:
                print(line, file=sys.stderr, flush=True)
    finally:
        if bar is not None:
            bar.close()


# -- the ranking --------------------------------------------------------------------------------

def _stats(scores: np.ndarray) -> dict:
    n = len(scores)
    std = float(scores.std(ddof=1)) if n > 1 else 0.0
    return {"games": n, "mean": float(scores.mean()), "sem": std / math.sqrt(n) if n > 1 else 0.0, "std": std,
            "blue_wins": int((scores > 0).sum()), "draws": int((scores == 0).sum()),
            "red_wins": int((scores < 0).sum())}


def field_margins(policies, cells) -> list[tuple[float, float]]:
    """Each policy's mean margin over the field: its score (from its own side) averaged over both
    sides of every pairing with another policy, then over the others; and that mean's SEM."""
    n = len(policies)
    out = []
    for i, p in enumerate(policies):
        margins, variances = [], []
        for j, q in enumerate(policies):
            if i == j:
                continue
            as_blue, as_red = cells[(p, q)], cells[(q, p)]
            margins.append((as_blue["mean"] - as_red["mean"]) / 2)
            variances.append((as_blue["sem"] ** 2 + as_red["sem"] ** 2) / 4)
        out.append((float(np.mean(margins)), math.sqrt(sum(variances)) / (n - 1)))
    return out


def bradley_terry(wins: np.ndarray, prior: float = PRIOR_DRAWS, iterations: int = 10_000) -> np.ndarray:
    """Bradley-Terry strengths (log scale, mean 0) from ``wins[i, j]``: games ``i`` won against
    ``j`` (a draw counts half to each). Each pair also gets ``prior`` virtual draws, so that a
    policy that wins every game still has a finite rating. Fitted by Hunter's MM iteration."""
    n = wins.shape[0]
    w = wins + prior / 2 * (1 - np.eye(n))
    games = w + w.T
    total_wins = w.sum(axis=1)
    strength = np.ones(n)
    for _ in range(iterations):
        denominator = (games / (strength[:, None] + strength[None, :])).sum(axis=1)
        new = total_wins / denominator
        new /= np.exp(np.log(new).mean())
        if np.max(np.abs(new - strength) / strength) < 1e-10:
            strength = new
            break
        strength = new
    log = np.log(strength)
    return log - log.mean()


def _win_matrix(policies, outcomes) -> np.ndarray:
    """Games won (draws half) by each policy against each other, both sides together."""
    n = len(policies)
    wins = np.zeros((n, n))
    for (i, j), (blue_wins, draws, red_wins) in outcomes.items():
        if i == j:
            continue
        wins[i, j] += blue_wins + draws / 2
        wins[j, i] += red_wins + draws / 2
    return wins


def outcome_counts(policies, cells) -> dict:
    """``{(blue index, red index): (blue wins, draws, red wins)}`` of the cells, by ``policies``' order."""
    index = {p: k for k, p in enumerate(policies)}
    return {(index[b], index[r]): (c["blue_wins"], c["draws"], c["red_wins"]) for (b, r), c in cells.items()}


def ratings(policies, cells, seed: int = 0, samples: int = BOOTSTRAP_SAMPLES):
    """Elo-scale Bradley-Terry ratings (mean 0) and bootstrap 95% intervals: the games of each
    cell resampled (win / draw / loss counts drawn anew from the cell's frequencies)."""
    outcomes = outcome_counts(policies, cells)
    rating = bradley_terry(_win_matrix(policies, outcomes)) * ELO_PER_NAT
    rng = np.random.default_rng(seed)
    draws = np.empty((samples, len(policies)))
    for s in range(samples):
        resampled = {}
        for key, counts in outcomes.items():
            total = sum(counts)
            resampled[key] = tuple(rng.multinomial(total, np.asarray(counts) / total)) if total else counts
        draws[s] = bradley_terry(_win_matrix(policies, resampled), iterations=2000) * ELO_PER_NAT
    low, high = np.percentile(draws, [2.5, 97.5], axis=0)
    return rating, low, high


def openspiel_ratings(policies, cells) -> dict | None:
    """OpenSpiel's Elo and alpha-rank of the same games (their wins, draws and losses, both sides
    together: :mod:`atlatl_marl.openspiel.ratings`), or None without the openspiel extra."""
    try:
        from atlatl_marl.openspiel.ratings import openspiel_ratings as rate
    except ImportError:
        return None
    return rate(len(policies), outcome_counts(policies, cells))


def summarize(config: LeagueConfig) -> dict:
    policies = list(config.policies)
    cells = {}
    for blue, red in pairs(config):
        scores, meta = read_cell(_cell_path(config, blue, red), config.games)
        cells[(blue, red)] = {**_stats(scores), "seconds": meta.get("seconds")}
    margins = field_margins(policies, cells)
    rating, low, high = ratings(policies, cells, seed=config.seed)
    ranking = sorted(({"policy": p, "margin": m, "margin_sem": s, "rating": float(r), "rating_low": float(lo),
                       "rating_high": float(hi)}
                      for p, (m, s), r, lo, hi in zip(policies, margins, rating, low, high)),
                     key=lambda row: -row["margin"])
    extra = openspiel_ratings(policies, cells)
    if extra is not None:
        for row in ranking:
            k = policies.index(row["policy"])
            row["openspiel_elo"], row["alpharank"] = extra["elo"][k], extra["alpharank"][k]
    return {"config": {**asdict(config), "policies": policies, "source": config.source().describe()},
            "policies": policies,
            "mean": [[cells[(b, r)]["mean"] for r in policies] for b in policies],
            "sem": [[cells[(b, r)]["sem"] for r in policies] for b in policies],
            "cells": [{"blue": b, "red": r, **cells[(b, r)]} for b, r in pairs(config)],
            "ranking": ranking}


# -- the outputs --------------------------------------------------------------------------------

def write_outputs(config: LeagueConfig, summary: dict) -> None:
    out = config.out
    atomic_write_json(os.path.join(out, "matrix.json"), summary)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["blue", "red", "games", "mean", "sem", "std", "blue_wins", "draws", "red_wins", "seconds"])
    for c in summary["cells"]:
        writer.writerow([c["blue"], c["red"], c["games"], f"{c['mean']:.4f}", f"{c['sem']:.4f}", f"{c['std']:.4f}",
                         c["blue_wins"], c["draws"], c["red_wins"],
                         "" if c["seconds"] is None else f"{c['seconds']:.2f}"])
    atomic_write_text(os.path.join(out, "matrix.csv"), buffer.getvalue())
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    extra = bool(summary["ranking"]) and "openspiel_elo" in summary["ranking"][0]
    writer.writerow(["rank", "policy", "margin", "margin_sem", "rating", "rating_low", "rating_high"]
                    + (["openspiel_elo", "alpharank"] if extra else []))
    for k, row in enumerate(summary["ranking"], 1):
        writer.writerow([k, row["policy"], f"{row['margin']:.3f}", f"{row['margin_sem']:.3f}", f"{row['rating']:.1f}",
                         f"{row['rating_low']:.1f}", f"{row['rating_high']:.1f}"]
                        + ([f"{row['openspiel_elo']:.1f}", f"{row['alpharank']:.4f}"] if extra else []))
    atomic_write_text(os.path.join(out, "ranking.csv"), buffer.getvalue())
    atomic_write_text(os.path.join(out, "league.md"), report(summary))
    draw_heatmap(summary, os.path.join(out, "heatmap.png"))


def report(summary: dict) -> str:
    policies, config = summary["policies"], summary["config"]
    short = {p: f"P{k + 1}" for k, p in enumerate(policies)}
    lines = [f"# League on {config['source']}: {config['games']} games a pair, seed {config['seed']}", "",
             "Each cell is blue's mean score +- its standard error: the row's policy as blue against the "
             "column's as red, the games of `atlatl pit` with this seed.", ""]
    lines.append("| blue \\ red | " + " | ".join(short[p] for p in policies) + " |")
    lines.append("|---|" + "---|" * len(policies))
    for b, row, sems in zip(policies, summary["mean"], summary["sem"]):
        lines.append(f"| {short[b]} | " + " | ".join(f"{m:+.1f} +- {s:.1f}" for m, s in zip(row, sems)) + " |")
    lines += ["", "| | policy |", "|---|---|"] + [f"| {short[p]} | `{p}` |" for p in policies]
    lines += ["", "## Ranking", "",
              "Margin: the policy's score from its own side, averaged over both sides of each pairing and "
              "then over the other policies (+- SEM). Rating: Bradley-Terry on the Elo scale (mean 0) from "
              f"the games' wins, draws (half) and losses, both sides together, with {PRIOR_DRAWS:g} virtual draw "
              f"a pair; 95% interval from {BOOTSTRAP_SAMPLES} bootstrap resamples of the games.", "",
              "| rank | policy | margin over the field | rating | 95% interval |", "|---|---|---|---|---|"]
    for k, row in enumerate(summary["ranking"], 1):
        lines.append(f"| {k} | `{row['policy']}` | {row['margin']:+.1f} +- {row['margin_sem']:.1f} | "
                     f"{row['rating']:+.0f} | {row['rating_low']:+.0f} .. {row['rating_high']:+.0f} |")
    if summary["ranking"] and "openspiel_elo" in summary["ranking"][0]:
        lines += ["", "## OpenSpiel's ratings", "",
                  "The same games' wins, draws and losses (blue's final score above, at or below 0; both sides "
                  "together) rated by OpenSpiel: its Elo (Hunter's MM, 0.01 virtual game a pair, shifted to mean "
                  "0) and alpha-rank's mass (m = 50, alpha = 100, on the meta-game of win shares, draws half).", "",
                  "| rank | policy | OpenSpiel Elo | alpha-rank |", "|---|---|---|---|"]
        for k, row in enumerate(summary["ranking"], 1):
            lines.append(f"| {k} | `{row['policy']}` | {row['openspiel_elo']:+.0f} | {row['alpharank']:.4f} |")
    return "\n".join(lines) + "\n"


def short_label(spec: str, limit: int = 30) -> str:
    """A spec short enough for a picture's axis: a model by its folder (or file) name."""
    name, sep, path = spec.partition(":")
    if sep and name in ("model", "dqn"):
        parts = os.path.normpath(path).split(os.sep)
        spec = f"{name}:{parts[-2] if len(parts) > 1 and parts[-1] == 'model.pt' else parts[-1]}"
    return spec if len(spec) <= limit else spec[:limit - 2] + ".."


def draw_heatmap(summary: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = summary["policies"]
    mean = np.asarray(summary["mean"])
    sem = np.asarray(summary["sem"])
    n = len(policies)
    fig, ax = plt.subplots(figsize=(2.2 + 1.25 * n, 1.6 + 0.9 * n))
    limit = float(np.max(np.abs(mean))) or 1.0
    image = ax.imshow(mean, cmap="RdBu", vmin=-limit, vmax=limit)
    labels = [short_label(p) for p in policies]
    ax.set_xticks(range(n), labels, rotation=35, ha="right", fontsize=8)
    ax.set_yticks(range(n), labels, fontsize=8)
    ax.set_xlabel("red")
    ax.set_ylabel("blue")
    for i in range(n):
        for j in range(n):
            dark = abs(mean[i, j]) > 0.6 * limit
            ax.text(j, i, f"{mean[i, j]:+.0f}\n±{sem[i, j]:.0f}", ha="center", va="center", fontsize=7,
                    color="white" if dark else "black")
    bar = fig.colorbar(image, ax=ax, shrink=0.8)
    bar.set_label("blue's mean score (blue wins above 0)")
    config = summary["config"]
    ax.set_title(f"League on {config['source']}: {config['games']} games a pair, seed {config['seed']}", fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    atomic_write(path, lambda f: f.write(buffer.getvalue()))
