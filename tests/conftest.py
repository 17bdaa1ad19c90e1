"""Shared helpers: build small hand-made scenarios for table-driven rule tests."""

from __future__ import annotations

import os

import pytest

from atlatl_marl.kernel_cache import use_source_keyed_cache

use_source_keyed_cache()  # as the atlatl command does, before any kernel is defined

from atlatl_marl.engine import rules  # noqa: E402
from atlatl_marl.engine.scenario import Scenario, UnitSpec  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
#: Sample Atlatl files: the project's copy under tests/data, or a shared/ folder beside the repo.
SCENARIO_DIRS = [os.path.join(HERE, "data", "scenarios"), os.path.join(REPO, "..", "shared", "scenarios")]

TERRAIN_CODES = {".": rules.CLEAR, "~": rules.WATER, "^": rules.ROUGH, ",": rules.MARSH,
                 "#": rules.URBAN, "x": rules.UNUSED}
TYPE_CODES = {"inf": rules.INFANTRY, "mech": rules.MECHINF, "arm": rules.ARMOR, "art": rules.ARTILLERY}


def make_scenario(rows, units, max_phases=10, city_score=24.0, loss_penalty=-1.0,
                  initial_city_owner=rules.NEUTRAL) -> Scenario:
    """``rows``: strings of terrain codes, one character per column; ``units``: tuples
    ``(type code, "blue"|"red", col, row[, strength])`` in unit order."""
    height, width = len(rows), len(rows[0])
    terrain = tuple(TERRAIN_CODES[ch] for line in rows for ch in line)
    specs = []
    for u in units:
        code, faction, col, row = u[:4]
        strength = u[4] if len(u) > 4 else 100.0
        specs.append(UnitSpec(TYPE_CODES[code], rules.FACTIONS.index(faction), float(strength),
                              row * width + col, f"{faction}{len(specs)}"))
    return Scenario(width, height, terrain, tuple(specs), max_phases, city_score, loss_penalty,
                    initial_city_owner, name="test")


def child_pids(pid: int) -> list[int]:
    """Live processes whose parent is ``pid`` (from /proc; zombies left out)."""
    out = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(name))
    return out


def load_script(folder: str, name: str):
    """The module of ``REPO/folder/name.py``: benchmarks and examples are scripts, not a package."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, os.path.join(REPO, folder, name + ".py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def hex_of(scenario: Scenario, col: int, row: int) -> int:
    return row * scenario.width + col


def sample_dir() -> str | None:
    for d in SCENARIO_DIRS:
        if os.path.isdir(d) and any(f.endswith(".scn") for f in os.listdir(d)):
            return d
    return None


@pytest.fixture
def samples() -> str:
    d = sample_dir()
    if d is None:
        pytest.skip("no sample .scn folder")
    return d


@pytest.fixture(scope="module")
def browser():
    """A headless Chromium (tests/browser.py), skipped where none is installed."""
    from browser import Browser, chromium_binary

    binary = chromium_binary()
    if binary is None:
        pytest.skip("chromium is not installed (Debian: apt-get install -y chromium; or set ATLATL_CHROMIUM)")
    b = Browser(binary)
    yield b
    b.close()
