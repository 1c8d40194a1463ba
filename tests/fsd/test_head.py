import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from fusionnet.cli.training import train
from fusionnet.config import CONFIG_DIR
from fusionnet.fsd import FSDHead, FSDModule, head_inputs
from tests.conftest import SMALL_SCENARIO

SMALL = SMALL_SCENARIO


def _cfg(tmp_path, extra=()):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        overrides = [*SMALL, f"data.cache_dir={tmp_path / 'seq'}", f"model.cache_dir={tmp_path / 'dens'}", *extra]
        return compose("train", overrides=overrides)


def test_head_shapes_inputs_and_errors():
    b = {"grey": torch.rand(2, 1, 32, 48), "depth": torch.rand(2, 1, 32, 48) * 5, "var": torch.rand(2, 1, 32, 48)}
    x = head_inputs(b, ("grey", "depth", "logvar"))
    assert x.shape == (2, 3, 32, 48)
    assert FSDHead(3, 8)(x).shape == (2, 1, 32, 48)
    m = FSDModule(("depth",), 4)
    assert m.predict_free(b).shape == (2, 1, 32, 48) and m.name == "head:depth"
    with pytest.raises(ValueError, match="unknown head input"):
        FSDModule(("rgb",))


def test_fast_dev_run(tmp_path):
    out = train(_cfg(tmp_path, ["+trainer.fast_dev_run=true"]), tmp_path / "run")
    assert set(out["metrics"]) >= {"train/loss", "val/loss"}


def test_train_checkpoints_and_resume(tmp_path):
    cfg = _cfg(tmp_path, ["trainer.max_epochs=2", "trainer.enable_progress_bar=false"])
    out = train(cfg, tmp_path / "run")
    assert os.path.isfile(out["last"]) and (tmp_path / "run" / "csv").is_dir()
    ck = torch.load(out["last"], weights_only=False)
    assert ck["epoch"] == 1
    cfg2 = _cfg(tmp_path, ["trainer.max_epochs=3", "trainer.enable_progress_bar=false", f"ckpt_path={out['last']}"])
    out2 = train(cfg2, tmp_path / "run2")
    assert torch.load(out2["last"], weights_only=False)["epoch"] == 2  # resumed, one more epoch
    bad = tmp_path / "damaged.ckpt"
    bad.write_bytes(Path(out["last"]).read_bytes()[:5000])  # a truncated checkpoint
    cfg3 = _cfg(tmp_path, ["trainer.max_epochs=3", f"ckpt_path={bad}"])
    with pytest.raises(ValueError, match="damaged.ckpt: not a loadable checkpoint") as e:
        train(cfg3, tmp_path / "run3")
    assert "\n" not in str(e.value)
    with pytest.raises(FileNotFoundError, match="not found"):
        train(_cfg(tmp_path, [f"ckpt_path={tmp_path / 'none.ckpt'}"]), tmp_path / "run4")


@pytest.mark.slow
def test_ddp_two_cpu_processes(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "fusionnet-train")
    run = tmp_path / "ddp"
    cmd = [
        exe,
        "trainer=ddp",
        "trainer.max_epochs=1",
        *SMALL,
        f"data.cache_dir={tmp_path / 'seq'}",
        f"model.cache_dir={tmp_path / 'dens'}",
        f"hydra.run.dir={run}",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (run / "checkpoints" / "last.ckpt").is_file()
    out = res.stdout + res.stderr
    assert "MEMBER: 2/2" in out and "distributed_backend=gloo" in out  # two ranks joined, over gloo
    assert (run / "train_ddp_process_1.log").is_file()


def test_weights_do_not_depend_on_threads(tmp_path):
    """Trained with 1 and with 2 torch threads: identical weights and metrics."""
    outs = []
    before = torch.get_num_threads()
    try:
        for n in (1, 2):
            torch.set_num_threads(n)
            cfg = _cfg(tmp_path, ["trainer.max_epochs=2", "trainer.enable_progress_bar=false"])
            outs.append(train(cfg, tmp_path / f"run{n}"))
    finally:
        torch.set_num_threads(before)
    a, b = (torch.load(o["last"], weights_only=True)["state_dict"] for o in outs)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert outs[0]["metrics"] == outs[1]["metrics"]
