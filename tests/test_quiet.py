"""The commands' Lightning output: no tips about cloud loggers, no deprecation notice from
Lightning's own code; the training progress (INFO banners) stays unless the evaluation asks."""

import subprocess
import sys

SCRIPT = """
import warnings
from fusionnet.cli.quiet import quiet_lightning
{call}
from lightning.pytorch import Trainer
from lightning.pytorch.loggers import CSVLogger
from lightning.pytorch.utilities.rank_zero import rank_zero_info
Trainer(logger=CSVLogger({tmp!r}), enable_progress_bar=False, max_epochs=0, accelerator="cpu")
rank_zero_info("a banner line")
warnings.warn("`isinstance(treespec, LeafSpec)` is deprecated, use ...", FutureWarning)
"""


def _run(tmp_path, call: str) -> str:
    res = subprocess.run([sys.executable, "-c", SCRIPT.format(call=call, tmp=str(tmp_path))],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout + res.stderr


def test_tips_and_the_tree_deprecation_are_dropped_banners_stay(tmp_path):
    loud = _run(tmp_path, "")
    assert "Tip:" in loud and "LeafSpec" in loud  # what the filter is for (the reference)
    quiet = _run(tmp_path, "quiet_lightning()")
    assert "Tip:" not in quiet and "LeafSpec" not in quiet
    assert "a banner line" in quiet


def test_the_evaluation_also_drops_the_banners(tmp_path):
    out = _run(tmp_path, "quiet_lightning(banners=False)")
    assert "Tip:" not in out and "a banner line" not in out
