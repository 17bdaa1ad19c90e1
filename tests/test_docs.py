"""The docs cite only what is in the tree, and the committed model files are those of the manifest."""

from __future__ import annotations

import glob
import os
import re

import pytest

from atlatl_marl.files import file_digest
from conftest import REPO

#: The Markdown files of the project (its README, the docs, their result pages).
DOCS = sorted({os.path.join(REPO, "README.md"), *glob.glob(os.path.join(REPO, "docs", "**", "*.md"), recursive=True)})
#: ``[text](target)`` and ``![alt](target)`` links.
LINK = re.compile(r"\]\(([^)\s]+)\)")
#: A path of the tree named in a command or in the text: ``docs/...`` or ``examples/...``.
CITED_PATH = re.compile(r"(?<![\w/.-])((?:docs|examples|benchmarks|tests)/[\w./-]*\w)")
#: The manifest of the committed model files: ``sha256  path`` a line, paths from the repository root.
MANIFEST = os.path.join(REPO, "docs", "results", "MODELS.sha256")


def _targets(path: str):
    text = open(path, encoding="utf-8").read()
    text_without_code_blocks_urls = re.sub(r"https?://\S+", "", text)
    for target in LINK.findall(text):
        if re.match(r"^[a-z]+:", target) or target.startswith("#"):
            continue  # a web address, a mail address, or an anchor of the page itself
        yield os.path.normpath(os.path.join(os.path.dirname(path), target.split("#")[0]))
    for cited in CITED_PATH.findall(text_without_code_blocks_urls):
        if any(ch in cited for ch in "*?"):
            continue
        yield os.path.normpath(os.path.join(REPO, cited))


@pytest.mark.parametrize("doc", DOCS, ids=[os.path.relpath(d, REPO) for d in DOCS])
def test_every_file_a_doc_cites_is_in_the_tree(doc):
    missing = sorted({os.path.relpath(t, REPO) for t in _targets(doc) if not os.path.exists(t)})
    assert not missing, f"{os.path.relpath(doc, REPO)} cites files that are not in the tree: {missing}"


def test_the_committed_models_are_those_of_the_manifest():
    """Every model file under docs/ is listed in docs/results/MODELS.sha256 with its checksum,
    and every listed file is there (check one by hand: ``sha256sum -c docs/results/MODELS.sha256``
    from the repository root)."""
    listed = {}
    for line in open(MANIFEST, encoding="utf-8"):
        digest, path = line.rstrip("\n").split("  ", 1)
        listed[path] = digest
    present = {os.path.relpath(p, REPO) for p in glob.glob(os.path.join(REPO, "docs", "**", "*.pt"), recursive=True)}
    assert set(listed) == present, (sorted(set(listed) - present), sorted(present - set(listed)))
    wrong = [path for path, digest in listed.items() if file_digest(os.path.join(REPO, path)) != digest]
    assert not wrong, f"files that differ from their checksums: {wrong}"


#: The committed file of the best model and the strongest player at each level.
BEST = os.path.join(REPO, "docs", "results", "best.json")


def _best_levels():
    import json

    with open(BEST, encoding="utf-8") as f:
        return json.load(f)["levels"]


def test_best_json_figures_are_those_of_the_evaluation_files_it_names():
    """Each score in docs/results/best.json is the evaluation file's own mean, SEM, games and
    seed; each student's model is a committed file, and its minutes are its run's wall time."""
    import json

    for level, entry in _best_levels().items():
        for role in ("student", "strongest", "pass_agg"):
            figure = entry[role]
            with open(os.path.join(REPO, figure["eval"]), encoding="utf-8") as f:
                measured = json.load(f)
            if "row" in figure:  # a benchmark's file (benchmarks/bench_guided.py): one row of its table
                measured = {**measured["rows"][figure["row"]], "scenario": f"L={measured['size']}",
                            "seed": measured["seed"]}
            assert measured["scenario"] == f"L={level}" and measured["red"] == "pass-agg", (level, role)
            assert (figure["games"], figure["seed"]) == (measured["games"], measured["seed"]), (level, role)
            assert figure["score"] == round(measured["mean"], 1) and figure["sem"] == round(measured["sem"], 1)
        if "optimum" in entry:  # the solved ceiling: the exact expectation over the same games
            with open(os.path.join(REPO, entry["optimum"]["eval"]), encoding="utf-8") as f:
                solved = json.load(f)
            assert (solved["size"], solved["seed"], solved["games"]) == (int(level), entry["student"]["seed"],
                                                                         entry["student"]["games"])
            assert entry["optimum"]["score"] == round(solved["optimum"]["mean"], 1)
            assert entry["optimum"]["score"] >= entry["student"]["score"]
        assert entry["pass_agg"]["seed"] == entry["student"]["seed"]
        assert entry["pass_agg"]["games"] == entry["student"]["games"]
        model = entry["student"]["model"]
        assert os.path.isfile(os.path.join(REPO, model)), model
        with open(os.path.join(REPO, os.path.dirname(model), "model.json"), encoding="utf-8") as f:
            wall = json.load(f)["wall_seconds"]
        assert entry["student"]["train_minutes"] == round(wall / 60, 1)
        with open(os.path.join(REPO, entry["strongest"]["eval"]), encoding="utf-8") as f:
            measured = json.load(f)
        if "row" in entry["strongest"]:
            measured = measured["rows"][entry["strongest"]["row"]]
        assert measured["blue"] == entry["strongest"]["spec"]


def test_the_readme_results_table_is_best_json():
    """Every row of the README's results table is best.json's figures for that level, with the
    paper's Local from the sweep report's copy of the paper's Table 1."""
    from atlatl_marl.sweep.report import PAPER_TABLE1

    with open(os.path.join(REPO, "README.md"), encoding="utf-8") as f:
        readme = f.read()
    section = readme.split("## Results", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| (\d+) \| ([+-][\d.]+) \| ([+-][\d.]+) \| ([+-][\d.]+) \| `([^`]+)` ([+-][\d.]+) "
                      r"\(([\d,]+)\) \| \[`([^`]+)`\]", section, re.M)
    levels = _best_levels()
    assert sorted(int(r[0]) for r in rows) == sorted(int(level) for level in levels)
    for level, student, pass_agg, paper, spec, strongest, games, folder in rows:
        entry = levels[level]
        assert float(student) == entry["student"]["score"] and float(pass_agg) == entry["pass_agg"]["score"]
        assert float(paper) == PAPER_TABLE1["local"][int(level) - 3]
        assert (spec, float(strongest)) == (entry["strongest"]["spec"], entry["strongest"]["score"])
        assert int(games.replace(",", "")) == entry["strongest"]["games"]
        assert entry["student"]["model"] == f"docs/results/{folder}/model.pt"
    ceilings = re.findall(r"^\| (\d+) \| \*\*ceiling\*\*: .*?\(`([^`]+)`\), ([+-][\d.]+) on the same games", section, re.M)
    assert ceilings == [(level, entry["optimum"]["spec"], f"{entry['optimum']['score']:+.1f}")
                        for level, entry in levels.items() if "optimum" in entry]
    commands = re.findall(r"^\| ([\d.]+) \| `(atlatl train [^`]+)` \| ([\d.]+)", section, re.M)
    assert commands, "the table of training commands"
    for level, command, minutes in commands:
        entry = levels[level.split(".")[0]]["student"]
        assert (command, float(minutes)) == (entry["train"], entry["train_minutes"])
