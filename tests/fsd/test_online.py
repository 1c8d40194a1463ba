"""The per-sequence online state (fusionnet.fsd.online): causal, and labels from the memory only."""

import numpy as np
import pytest
import torch

from fusionnet.data.frame import Frame
from fusionnet.data.sweeps import Sweep
from fusionnet.fsd.online import OnlineFreeSpace
from fusionnet.geometry.equirectangular import EquirectangularCamera
from fusionnet.geometry.extrinsics import Extrinsics


def _frame(t, x):
    pose = np.eye(4)
    pose[0, 3] = x
    floor = torch.tensor(
        [[r * np.cos(a), r * np.sin(a), -0.61] for r in (2.3, 2.6, 3.0) for a in np.linspace(-1, 1, 60)]
    )
    return Frame(
        points=floor.float(),
        rgb=np.full((32, 64, 3), 120, np.uint8),
        camera=CAM,
        extrinsics=EXT,
        pose=pose,
        lidar_time=t,
        h_l=0.61,
        h_c=1.0,
    )


CAM = EquirectangularCamera(64, 32)
EXT = Extrinsics.paper(1.0, 0.61, 0.0, 0.0)


def test_online_step_is_causal_and_learns_only_from_earlier_frames():
    online = OnlineFreeSpace(0.61, 2.28, {"size": 10.0})
    f0, f1 = _frame(0.0, 0.0), _frame(0.2, 0.28)
    s0 = online.step(f0, [Sweep(0.0, f0.pose, f0.points, 0)])
    floor = s0.zone >= 0
    assert torch.equal(s0.p_image[floor], torch.full_like(s0.p_image[floor], 0.5))  # nothing learnt yet
    assert (s0.labels[floor] == 1).any() and not (s0.labels[~floor] >= 0).any()  # free labels on the floor only
    with pytest.raises(ValueError, match="after the frame"):
        online.step(f1, [Sweep(0.4, f1.pose, f1.points)])
    s1 = online.step(f1, [Sweep(0.2, f1.pose, f1.points, 1)])
    # only free labels so far (one class): the detector still has nothing to tell apart
    assert not online.detector.trained and float((s1.p_image[s1.zone >= 0] - 0.5).abs().max()) == 0.0
    assert float(s1.memory.min()) < 0  # the floor returns of both sweeps: free evidence
    with pytest.raises(ValueError, match="time order"):
        online.step(f0, [])
