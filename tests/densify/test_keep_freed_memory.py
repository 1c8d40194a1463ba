"""keep_freed_memory (glibc mallopt) keeps the GP's large temporaries out of fresh, page-faulting
memory, without changing any result. Measured in subprocesses (the setting is process wide), with the
kernel's own minor-fault counter as the reference."""

import json
import os
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, resource
import torch
from hydra.utils import instantiate
from fusionnet.cli.compose import compose_option
from fusionnet.threads import keep_freed_memory
kept = keep_freed_memory()
torch.set_num_threads(2)
g = torch.Generator().manual_seed(0)
H, W = 352, 1216
grey = torch.nn.functional.interpolate(torch.rand(1, 1, H // 8, W // 8, generator=g), size=(H, W), mode="bilinear")
sparse = torch.zeros(1, 1, H, W)
rows = torch.arange(120, H, 6)
sparse[0, 0, rows] = (5 + 30 * torch.rand(len(rows), W, generator=g)) * (torch.rand(len(rows), W, generator=g) < 0.5)
mod = instantiate(compose_option("densifier", "gp_kitti"))
with torch.inference_mode():
    for _ in range(2):
        mod(grey, sparse)
    r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(3):
        d, v = mod(grey, sparse)
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0) / 3
sample = {"depth": d.flatten()[::997].tolist(), "var": v.flatten()[::997].tolist()}
print(json.dumps({"kept": kept, "faults": faults, **sample}))
"""


def _run(env_value: str | None) -> dict:
    env = dict(os.environ)
    env.pop("FUSIONNET_KEEP_FREED_MEMORY", None)
    if env_value is not None:
        env["FUSIONNET_KEEP_FREED_MEMORY"] = env_value
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_kept_memory_avoids_page_faults_and_changes_no_result():
    kept, default = _run(None), _run("0")
    if not kept["kept"]:
        pytest.skip("not glibc: keep_freed_memory is a no-op here")
    assert default["kept"] is False  # FUSIONNET_KEEP_FREED_MEMORY=0 turns it off
    # a KITTI-sized gp_kitti frame: with 4 KiB pages, tens of thousands of minor faults a frame with
    # glibc's defaults, under a thousand with the setting. Where the kernel backs large allocations
    # with 2 MiB pages a fault maps 512 pages at once and the defaults took only 1,669-1,717 (two CI
    # machines, one of them with transparent hugepages set to "madvise"; 569-738 with the setting):
    # the kernel's page size, not a setting the test can read, decides the ratio, so the fivefold
    # claim is checked where the defaults' count shows 4 KiB faults and the direction everywhere.
    ratio = 5 if default["faults"] > 10_000 else 1
    assert kept["faults"] * ratio < default["faults"], (kept["faults"], default["faults"])
    assert kept["depth"] == default["depth"] and kept["var"] == default["var"]


def test_keep_freed_memory_can_be_declined(monkeypatch):
    from fusionnet.threads import keep_freed_memory

    assert keep_freed_memory(False) is False
    with pytest.raises(TypeError, match="true or false"):
        keep_freed_memory("no")  # type: ignore[arg-type]
    monkeypatch.setenv("FUSIONNET_KEEP_FREED_MEMORY", "0")
    assert keep_freed_memory() is False
