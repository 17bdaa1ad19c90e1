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
