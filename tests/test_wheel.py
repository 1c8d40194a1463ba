"""The wheel: built from the checkout, installed into a clean virtual environment (no source tree),
its configs and fusion weights found inside the package, ``fusionnet-eval`` runs from it."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_installs_and_runs(tmp_path):
    py = sys.executable
    subprocess.run([py, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist"),
                    str(ROOT)], check=True, capture_output=True, timeout=300)  # fmt: skip
    wheel = next((tmp_path / "dist").glob("fusionnet-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([py, "-m", "venv", str(venv)], check=True, timeout=120)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "-c", str(ROOT / "constraints.txt")]
    res = subprocess.run([*pip, str(wheel)], capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "FUSIONNET_DATA": str(ROOT / "data")}
    env.pop("PYTHONPATH", None)
    cmd = [str(venv / "bin" / "fusionnet-eval"), "experiment=quick", "data.scenarios=[4]",
           "data.train_scenarios=[4]", "model.enabled=false",
           "method=[lidar,lidar_memory,image_selfsup]", "densifiers=[nearest]", "eval.figures=false"]  # fmt: skip
    res = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "image_selfsup" in res.stdout and list((work / "outputs" / "eval").glob("*/results.md"))
    where = subprocess.run([str(venv / "bin" / "python"), "-c", "import fusionnet.config as c; print(c.CONFIG_DIR)"],
                           cwd=work, capture_output=True, text=True, check=True)  # fmt: skip
    assert str(venv) in where.stdout  # the packaged configs, not the checkout's
