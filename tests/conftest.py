import os
from pathlib import Path

import pytest
import torch
from hypothesis import settings

from fusionnet.config import shared_data_dir

# The suite's property tests are reproducible (the same 1000 cases each run, no example database);
# `pytest --hypothesis-profile=explore` draws new cases.
settings.register_profile("default", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

SHARED = shared_data_dir()  # the samples shipped in data/ (or $FUSIONNET_DATA)
KITTI_ROOT = SHARED / "kitti_object_3frames" / "data" / "object" / "training"
SMALL_SCENARIO = ["data.scenarios=[4]", "data.train_scenarios=[4]", "data.frames=2", "data.width=128",
                  "data.height=64", "model.width=4"]  # fmt: skip
"""Overrides for a small scenario-4 run (one scenario scored and trained on, 2 frames, 128 x 64)."""
VLP16_ROOT = SHARED / "vlp16_camera_1frame"
NUSC_ROOT = SHARED / "nuscenes_1sample"


def need(path: Path):
    if not path.exists():
        pytest.skip(f"shared data not found: {path}")
    return path


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    yield


def pytest_configure(config):
    """Under ``pytest -n 2`` (pytest-xdist, the README's ``make test``) each worker computes on one
    thread: two workers with two OpenMP threads each on two cores spin against each other."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        torch.set_num_threads(1)
