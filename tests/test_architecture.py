"""The layers of docs/architecture.md, as import-linter contracts (pyproject.toml): the engine
imports no RL framework, each layer imports only those below it, and no modules import each
other in a circle."""

import os
import shutil
import subprocess
import sys

import pytest

from conftest import REPO


def lint_imports_command() -> list[str] | None:
    local = os.path.join(os.path.dirname(sys.executable), "lint-imports")
    if os.path.exists(local):
        return [local]
    found = shutil.which("lint-imports")
    return [found] if found else None


@pytest.mark.skipif(lint_imports_command() is None, reason="import-linter is not installed (the test extra)")
def test_the_layer_contracts_hold():
    proc = subprocess.run([*lint_imports_command(), "--no-cache"], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "3 kept, 0 broken" in proc.stdout


#: The other libraries' code our own copies and overrides were written against (docs/architecture.md,
#: "Private APIs of other libraries"): a hash of each function's source in the pinned releases.
#: A new release that changes one fails here, so that the copy is reviewed (MaskedDQN.train is
#: SB3's DQN.train with the mask added: an upstream fix there must be carried over) before the
#: upper bound in pyproject.toml is raised and the hash updated.
WRITTEN_AGAINST = {
    ("stable_baselines3", "DQN.train"): "696507cb4053336a",
    ("stable_baselines3", "DQN._setup_model"): "0ada8eb0ee4ae468",
    ("stable_baselines3", "DQN._sample_action"): "91b38e02c7784347",
    ("pettingzoo.utils.wrappers", "TerminateIllegalWrapper.step"): "b29c889550660427",
}


def test_the_private_apis_are_those_written_against():
    import hashlib
    import importlib
    import inspect

    pytest.importorskip("stable_baselines3")
    changed = []
    for (module, name), digest in WRITTEN_AGAINST.items():
        owner, attribute = name.split(".")
        fn = getattr(getattr(importlib.import_module(module), owner), attribute)
        if hashlib.sha256(inspect.getsource(fn).encode()).hexdigest()[:16] != digest:
            changed.append(f"{module}.{name}")
    assert not changed, f"changed upstream since our copies were written: {changed}"


def _tool(name: str) -> str | None:
    local = os.path.join(os.path.dirname(sys.executable), name)
    return local if os.path.exists(local) else shutil.which(name)


@pytest.mark.skipif(_tool("ruff") is None, reason="ruff is not installed (the test extra)")
def test_the_code_is_ruff_clean():
    proc = subprocess.run([_tool("ruff"), "check", "."], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.skipif(_tool("mypy") is None, reason="mypy is not installed (the test extra)")
def test_the_engine_type_checks():
    proc = subprocess.run([_tool("mypy")], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
