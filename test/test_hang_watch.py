"""A test that hangs in C with the GIL held ends its process, with its stacks in a file named
after it (conftest.py's watch), rather than holding the suite."""
from __future__ import annotations

import os
import subprocess
import sys
import time

from conftest import REPO


def test_a_test_stuck_in_c_ends_its_process_with_its_stacks(tmp_path):
    env = {**os.environ, "ANTISLIP_TEST_TIMEOUT_SCALE": "0.002",  # 1.8 s to a hang
           "ANTISLIP_TEST_HANGS": str(tmp_path)}
    begin = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "test/stuck_in_c.py"], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=50)
    assert done.returncode != 0 and time.monotonic() - begin < 50
    (dump,) = tmp_path.iterdir()
    text = dump.read_text()
    assert "stuck_in_c.py::test_stuck_with_the_gil: no end within 1.8 s" in text
    assert 'stuck_in_c.py", line 6 in test_stuck_with_the_gil' in text, text


def test_a_test_that_ends_leaves_no_file(tmp_path):
    env = {**os.environ, "ANTISLIP_TEST_HANGS": str(tmp_path)}
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "test/test_pacing.py"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:]
    assert list(tmp_path.iterdir()) == []



def test_a_test_that_fails_leaves_no_file(tmp_path):
    env = {**os.environ, "ANTISLIP_TEST_HANGS": str(tmp_path)}
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "test/fails_at_once.py"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and "1 failed" in done.stdout, done.stdout[-2000:]
    assert list(tmp_path.iterdir()) == []
