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
