"""The README's pipeline example runs as written (paths pointed at a small rendered sequence and the
shared data)."""

import re

import pytest

from fusionnet.config import PROJECT_ROOT, shared_data_dir
from fusionnet.data.sim.simulate import simulate_sequence
from fusionnet.data.sweeps import render_history


def readme_block(heading: str) -> str:
    text = (PROJECT_ROOT / "README.md").read_text()
    section = text.split(heading, 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_pipeline_example(tmp_path, capsys):
    if not (shared_data_dir() / "kitti_object_3frames").is_dir():
        pytest.skip("shared KITTI frames not available")
    code = readme_block("## Run the pipeline on a robot")
    assert len(code.strip().splitlines()) <= 15
    seq = simulate_sequence(6, tmp_path / "s6", frames=2, width=96, height=48)
    render_history(seq)
    code = code.replace("data/kitti_object_3frames", str(shared_data_dir() / "kitti_object_3frames"))
    code = code.replace("outputs/sequences/512x256_f12_v2/seed0/scenario6", str(seq))
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    out = scope["out"]
    assert out.p_free.shape == (48, 96) and set(out.ms) >= {"densify", "total"}
    assert "total" in capsys.readouterr().out


def test_readme_own_robot_example(capsys):
    root = shared_data_dir() / "vlp16_camera_1frame"
    if not (root / "derived" / "free_space_labels.json").is_file():
        pytest.skip("the VLP-16 sample is not in data/")
    code = readme_block("## Your own robot")
    assert len(code.strip().splitlines()) <= 15
    code = code.replace('"data/vlp16_camera_1frame"', repr(str(root)))
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    printed = capsys.readouterr().out
    assert "above the floor plane" in printed and printed.splitlines()[1].startswith("ok {'accuracy'")
    assert scope["out"].free.shape == (720, 1280) and scope["rig"].floor.residual < 0.05
