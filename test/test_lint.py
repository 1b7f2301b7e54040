"""The repository passes ``ruff check`` with the rules of ruff.toml (make installs ruff)."""
from __future__ import annotations

import importlib.util
import subprocess
import sys

import timeouts
from ros_domain import REPO


def test_ruff_check_passes():
    assert importlib.util.find_spec("ruff") is not None, \
        "ruff is not installed in this environment (make venv installs it)"
    done = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "."], cwd=REPO,
                          capture_output=True, text=True, timeout=timeouts.COMMAND)
    assert done.returncode == 0, f"ruff check . found problems:\n{done.stdout}{done.stderr}"
