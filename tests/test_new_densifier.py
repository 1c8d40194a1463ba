"""A new densifier is one class and one YAML: written in a temporary folder (the class on the Python
path, the YAML in the user config folder), named in ``densifiers=[...]``, scored in the beam hold-out
beside a shipped one, with nothing in the project edited. The scores are checked against the class's
own output computed here."""

import json
import os
import subprocess
import sys

import pytest

from fusionnet.config import shared_data_dir

BIN = os.path.dirname(sys.executable)

CLASS = '''
import torch
from torch import nn


class MedianFill(nn.Module):
    """Every pixel: the median of the input depths, variance: their variance (a plain new method)."""

    def forward(self, grey, sparse):
        v = sparse[sparse > 0]
        med = v.median() if v.numel() else sparse.new_tensor(0.0)
        var = v.var() if v.numel() > 1 else sparse.new_tensor(1.0)
        return torch.full_like(sparse, float(med)), torch.full_like(sparse, float(var))
'''


def test_a_new_densifier_is_one_class_and_one_yaml(tmp_path):
    src = shared_data_dir() / "vlp16_camera_1frame"
    if not src.is_dir():
        pytest.skip("shared VLP-16 frame not available")
    (tmp_path / "code").mkdir()
    (tmp_path / "code" / "my_fills.py").write_text(CLASS)
    cfg_dir = tmp_path / "home" / "configs" / "densifier"
    cfg_dir.mkdir(parents=True)
    (cfg_dir / "median_fill.yaml").write_text("_target_: my_fills.MedianFill\n")
    env = {**os.environ, "FUSIONNET_HOME": str(tmp_path / "home"), "PYTHONPATH": str(tmp_path / "code")}
    seq = tmp_path / "seq"
    subprocess.run([os.path.join(BIN, "fusionnet-import"), "vlp16_sample", str(src), str(seq)], check=True,
                   capture_output=True, env=env, timeout=600)  # fmt: skip
    run = tmp_path / "run"
    res = subprocess.run([os.path.join(BIN, "fusionnet-eval"), "data=sequence", f"data.path={seq}",
                          "densifiers=[nearest,median_fill]", "eval.figures=false", "eval.interval_calibration=none",
                          f"hydra.run.dir={run}"], capture_output=True, text=True, env=env, timeout=600)  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    rows = {r["method"]: r for r in json.loads((run / "results.json").read_text()) if r.get("frame") != "all"}
    assert {"depth:nearest", "depth:median_fill"} <= set(rows)
    # the reference: the class's own prediction against the held-out returns, computed here
    sys.path.insert(0, str(tmp_path / "code"))
    try:
        from my_fills import MedianFill

        from fusionnet.data.holdout import KeepEvery
        from fusionnet.data.sequence import Sequence

        frame = Sequence(seq).frames()[0]
        se, n = 0.0, 0
        for s in KeepEvery(2).splits(frame):
            d, _ = MedianFill()(frame.grey[None, None], s.sparse[None, None])
            m = s.target > 0
            se += float((d[0, 0][m] - s.target[m]).double().square().sum())
            n += int(m.sum())
    finally:
        sys.path.remove(str(tmp_path / "code"))
    assert rows["depth:median_fill"]["rmse"] == pytest.approx((se / n) ** 0.5, rel=1e-5)
    assert rows["depth:median_fill"]["rmse"] > rows["depth:nearest"]["rmse"]  # a constant is a poor fill


def test_an_unknown_densifier_names_where_it_looked(tmp_path):
    env = {**os.environ, "FUSIONNET_HOME": str(tmp_path / "home")}
    cmd = [
        os.path.join(BIN, "fusionnet-eval"),
        "data=vlp16_sample",
        "densifiers=[nearest,no_such_fill]",
        f"hydra.run.dir={tmp_path / 'run'}",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 2
    assert "unknown densifier 'no_such_fill'" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()
