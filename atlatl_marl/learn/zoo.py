"""The committed models, by name and in a list: what a user plays on their second day.

``docs/results/best.json`` names the best committed model of each level (its student) with its
score against Pass-Agg; ``model:best-L5`` plays the one it names for L = 5. ``MODELS.sha256``
lists every committed model file; :func:`committed_models` describes each from the files beside
it: its board sizes, observation and side (``model.json``), its scores against Pass-Agg on
stated games (the ``eval*.json`` files), and the ``atlatl train`` command that makes it again
(rebuilt from its ``run.json``: the options whose values differ from what its preset gives).
The files are read from the repository checkout this package runs from; an install without
``docs/`` has no named models and says so in one line.
"""

from __future__ import annotations

import glob
import os
import re
from dataclasses import fields

from atlatl_marl.errors import UsageError
from atlatl_marl.files import read_json_file

#: The repository checkout this package runs from (its ``docs/`` holds the committed models).
REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
RESULTS_DIR = os.path.join("docs", "results")
BEST_FILE = os.path.join(RESULTS_DIR, "best.json")
MANIFEST_FILE = os.path.join(RESULTS_DIR, "MODELS.sha256")
#: ``best-L5``: the best committed model of a level.
NAME = re.compile(r"best-L(\d{1,2})\Z")
#: The largest committed JSON file read here (best.json, a model's model.json and evaluations).
MAX_JSON_BYTES = 8 * 1024 * 1024


def _read(relative: str, kind: str):
    return read_json_file(os.path.join(REPO_ROOT, relative), MAX_JSON_BYTES, kind, UsageError)


def best_models() -> dict:
    """``{"best-L3": entry, ...}``: best.json's student of each level (its ``model`` path from
    the repository root, ``score``, ``sem``, ``games``, ``seed``, ``train``)."""
    if not os.path.isfile(os.path.join(REPO_ROOT, BEST_FILE)):
        raise UsageError(f"named models are read from {BEST_FILE} of a repository checkout, and this install "
                         "has none: give model:PATH")
    levels = _read(BEST_FILE, "best-models file").get("levels", {})
    return {f"best-L{level}": entry["student"] for level, entry in sorted(levels.items(), key=lambda kv: int(kv[0]))}


def resolve_model_name(argument: str) -> str:
    """The file ``model:ARGUMENT`` plays: ARGUMENT itself, or for a name such as ``best-L5``
    (that is no file) the model best.json names; one line for a name it does not know."""
    if NAME.match(argument) is None or os.path.exists(argument):
        return argument
    named = best_models()
    if argument not in named:
        raise UsageError(f"model:{argument}: {BEST_FILE} names no model for that level; named: "
                         f"{', '.join(named)} (atlatl models lists them)")
    return os.path.join(REPO_ROOT, named[argument]["model"])


def training_command(folder: str) -> str | None:
    """The ``atlatl train`` command that makes the run in ``folder`` (from the repository root)
    again: its board and observation, then every option whose value differs from what its
    preset gives. None where it has no run.json this version reads."""
    from atlatl_marl.learn.checkpoints import RUN_FILE, read_run_config
    from atlatl_marl.learn.config import TrainConfig, mixed_name

    if not os.path.isfile(os.path.join(REPO_ROOT, folder, RUN_FILE)):
        return None
    try:
        config = read_run_config(os.path.join(REPO_ROOT, folder))
        base = TrainConfig(out="x", preset=config.preset, size=config.size, scenario=config.scenario,
                           sizes=config.sizes)
    except (UsageError, ValueError, TypeError):
        return None
    words = ["atlatl", "train"]
    words += ["--scenario", str(config.scenario)] if config.scenario else ["--size", str(config.size)]
    if config.sizes:
        sizes = list(config.sizes)
        words += ["--mixed-sizes", mixed_name(sizes, ",") if len(sizes) > 1 else str(sizes[0])]
    words += ["--obs", config.obs]
    if config.preset != base_preset():
        words += ["--preset", config.preset]
    for f in fields(TrainConfig):
        flags = [flag for flag in f.metadata.get("flags") or () if flag.startswith("--")]
        if f.name in ("out", "size", "scenario", "sizes", "obs", "preset") or f.metadata.get("invocation") or not flags:
            continue
        value = getattr(config, f.name)
        if value == getattr(base, f.name):
            continue
        if isinstance(value, bool):
            switch = next((x for x in flags if x.startswith("--no-") != value), None)
            if switch is not None:
                words.append(switch)
            continue
        words += [flags[0], _value_text(value)]
    return " ".join(words)


def _guided_search(folder: str, teacher: dict) -> str | None:
    """The guided search that labelled some of a model's rounds (None: none did). A model.json
    says so since it keeps ``guided_search``; for an older one the run's settings do (a run
    saved before ``guided_from_round`` existed guided from round 3, its default)."""
    if "guided_search" in teacher:
        return teacher["guided_search"]
    from atlatl_marl.learn.checkpoints import read_run_config
    from atlatl_marl.learn.expert_iteration import guides

    try:
        config = read_run_config(os.path.join(REPO_ROOT, folder))
    except (OSError, UsageError, ValueError, TypeError):
        return None
    return config.guided_search if guides(config) else None


def base_preset() -> str:
    """The preset ``atlatl train`` takes when none is given."""
    from atlatl_marl.learn.config import TrainConfig
    from atlatl_marl.settings import field_default

    return field_default(TrainConfig, "preset")


def _value_text(value) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    if isinstance(value, (tuple, list)):
        return ",".join(map(str, value))
    return str(value)


def committed_models() -> list[dict]:
    """Every model file of the manifest: ``path``, ``names`` (best-L...), ``sizes``, ``obs``,
    ``side``, ``algo``, ``evaluations`` (each ``{file, blue, red, scenario, games, seed, mean,
    sem}``) and ``command`` (None where its run.json is not kept or not readable)."""
    manifest = os.path.join(REPO_ROOT, MANIFEST_FILE)
    if not os.path.isfile(manifest):
        raise UsageError(f"the committed models are listed in {MANIFEST_FILE} of a repository checkout, and this "
                         "install has none")
    names: dict[str, list] = {}
    for name, entry in best_models().items():
        names.setdefault(entry["model"], []).append(name)
    out = []
    with open(manifest, encoding="utf-8") as f:
        paths = [line.rstrip("\n").split("  ", 1)[1] for line in f if "  " in line]
    for path in paths:
        folder = os.path.dirname(path)
        described = os.path.join(folder, "model.json")
        meta = _read(described, "model description") if os.path.isfile(os.path.join(REPO_ROOT, described)) else {}
        sidecar = os.path.splitext(path)[0] + ".json"  # docs/models keep theirs beside the file
        if not meta and os.path.isfile(os.path.join(REPO_ROOT, sidecar)):
            meta = _read(sidecar, "model description")
        evaluations = []
        if os.path.basename(path) == "model.pt":
            files = glob.glob(os.path.join(REPO_ROOT, folder, "eval*.json"))
            for file in sorted(files, key=lambda f: [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", f)]):
                if "last-round" in os.path.basename(file):
                    continue  # the last round's own network, not this file
                e = _read(os.path.relpath(file, REPO_ROOT), "evaluation")
                if isinstance(e, dict) and {"mean", "games", "seed"} <= set(e):
                    evaluations.append({"file": os.path.relpath(file, REPO_ROOT), **{k: e.get(k) for k in (
                        "blue", "red", "scenario", "games", "seed", "mean", "sem")}})
        sizes = meta.get("mixed_sizes") or ([meta["size"]] if meta.get("size") is not None else [])
        teacher = meta.get("teacher") if isinstance(meta.get("teacher"), dict) else None
        algo = meta.get("algo")  # older teacher files say masked-dqn
        if teacher and algo == "expert-iteration":
            guided = _guided_search(folder, teacher)
            then = f", then its own az search ({guided})" if guided else ", no guided round"
            target = teacher.get("value_target") or "search"  # files from before the setting fitted search
            algo = f"expert iteration ({teacher.get('teacher')}{then}; a value head fitted to the {target} target)"
        elif teacher:
            algo = f"teacher ({teacher.get('teacher')})"
        out.append({"path": path, "names": names.get(path, []), "sizes": sizes, "obs": meta.get("obs"),
                    "side": meta.get("learner"), "algo": algo, "evaluations": evaluations,
                    "command": training_command(folder) if os.path.basename(path) == "model.pt" else None})
    return out


__all__ = ["BEST_FILE", "MANIFEST_FILE", "REPO_ROOT", "best_models", "committed_models", "resolve_model_name",
           "training_command"]
