"""``threads: auto`` picks the idle CPUs at start-up; explicit values are checked."""

from __future__ import annotations

import subprocess
import sys

import pytest

from fusionnet.config import busy_cpus, resolve_threads, usable_cpus


def test_explicit_thread_counts_and_bad_values():
    assert resolve_threads(1) == 1 and resolve_threads(3) == 3
    for bad in (0, -2, 1.5, "two", True):
        with pytest.raises(ValueError, match="positive integer or 'auto'"):
            resolve_threads(bad)
    assert 1 <= resolve_threads("auto") <= usable_cpus()


def test_auto_leaves_a_busy_cpu_to_its_owner():
    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        import time

        time.sleep(0.3)
        assert busy_cpus(0.3) >= 0.6  # the spinning neighbour keeps about one CPU busy
        if usable_cpus() == 2:
            assert resolve_threads("auto") == 1
    finally:
        spin.kill()
        spin.wait()
