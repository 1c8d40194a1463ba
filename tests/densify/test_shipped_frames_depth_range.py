"""'No negative depth on any shipped frame': the paper GP and the sensor's GP config, on
every shipped real frame, with the hold-out's input and with all returns in, predict depths inside
(0, the frame's largest return]."""

import pytest
import torch
from hydra import compose
from hydra.utils import instantiate

from fusionnet.cli.compose import compose_option, hydra_context
from fusionnet.data.holdout import ring_holdout
from tests.conftest import KITTI_ROOT, NUSC_ROOT, VLP16_ROOT, need

SETS = {"kitti_object": KITTI_ROOT, "nuscenes": NUSC_ROOT, "vlp16_sample": VLP16_ROOT}
SENSOR_GP = {"kitti_object": ("gp_kitti", "gp_kitti_32"), "nuscenes": ("gp_nuscenes",), "vlp16_sample": ("gp_vlp16",)}


@pytest.mark.parametrize("data", sorted(SETS))
def test_gp_depths_are_positive_and_within_the_data(data):
    need(SETS[data])
    with hydra_context():
        cfg = compose("eval", overrides=[f"data={data}"])
    frames = instantiate(cfg.data.source).frames()
    for name in ("gp", *SENSOR_GP[data]):  # the paper's and the sensor's (per protocol)
        module = instantiate(compose_option("densifier", name))
        for f in frames:
            inputs = [f.sparse]
            if cfg.data.get("protocol", "every") == "every":
                inputs.append(ring_holdout(f, int(cfg.data.keep_every)).sparse)
                if data == "kitti_object":  # the 1-in-2 protocol of gp_kitti_32
                    inputs.append(ring_holdout(f, 2).sparse)
            for sparse in inputs:
                with torch.inference_mode():
                    d, v = module(f.grey[None, None], sparse[None, None].float())
                top = float(sparse[sparse > 0].max())
                assert float(d.min()) > 0, (name, f.name)
                assert float(d.max()) <= top * (1 + 1e-5), (name, f.name)
                assert torch.isfinite(v).all() and (v >= 0).all()
