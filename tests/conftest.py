import os
from pathlib import Path

import pytest
import torch

SHARED = Path(os.environ.get("FUSIONNET_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))
KITTI_ROOT = SHARED / "kitti_object_3frames" / "data" / "object" / "training"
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
