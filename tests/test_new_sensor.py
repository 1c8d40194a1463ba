"""A new sensor in three commands, as the README walks through them: import a recording, fit a GP for
it (``fusionnet-fit name=``), evaluate with ``data.sensor_gp=<name>``: no search path, no file
edited by hand."""

import os
import subprocess
import sys

import pytest
from omegaconf import OmegaConf

from fusionnet.config import shared_data_dir

BIN = os.path.dirname(sys.executable)
ONE_SETTING = ["grid.mean.prior.s=[300]", "grid.kernel.k_p_rows=[100]", "grid.kernel.k_p=[16]",
               "grid.kernel.k_i=[0.01]", "grid.kernel.outputscale=[0.25]",
               "grid.likelihood.noise_std=[0.3]"]  # fmt: skip


def _run(*cmd, env):
    res = subprocess.run([os.path.join(BIN, cmd[0]), *cmd[1:]], capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, f"{cmd[0]}: {res.stderr[-3000:]}"
    return res.stdout


def test_import_fit_evaluate(tmp_path):
    src = shared_data_dir() / "vlp16_camera_1frame"
    if not src.is_dir():
        pytest.skip("shared VLP-16 frame not available")
    env = {**os.environ, "FUSIONNET_HOME": str(tmp_path / "home")}
    seq = tmp_path / "seq"
    _run("fusionnet-import", "vlp16_sample", str(src), str(seq), env=env)
    out = _run("fusionnet-fit", "data=sequence", f"data.path={seq}", "name=gp_walk", *ONE_SETTING, "threads=1",
               f"hydra.run.dir={tmp_path / 'fit'}", env=env)  # fmt: skip
    written = OmegaConf.load(tmp_path / "home" / "configs" / "densifier" / "gp_walk.yaml")
    assert "gp_walk" in out and written.likelihood.noise_std == 0.3 and written.mean.prior.s == 300
    assert written.variance_factors.scale > 0 and written.variance_factors.spread >= 0  # the fitted parts, nested
    res = _run("fusionnet-eval", "data=sequence", f"data.path={seq}", "data.sensor_gp=gp_walk", "densifiers=[nearest]",
               "eval.figures=false", f"hydra.run.dir={tmp_path / 'run'}", env=env)  # fmt: skip
    assert "depth:gp_walk" in res and "depth:nearest" in res
    bad = subprocess.run([os.path.join(BIN, "fusionnet-eval"), "data=sequence", f"data.path={seq}",
                          "data.sensor_gp=gp_nope", f"hydra.run.dir={tmp_path / 'bad'}"],
                         capture_output=True, text=True, env=env, timeout=600)  # fmt: skip
    assert bad.returncode == 2 and "unknown densifier 'gp_nope'" in bad.stderr
