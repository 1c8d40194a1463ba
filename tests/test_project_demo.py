import cv2
from hydra import compose, initialize_config_dir

from fusionnet.cli.project import project_frames
from fusionnet.config import CONFIG_DIR
from tests.conftest import KITTI_ROOT, VLP16_ROOT, need


def test_demo_writes_overlays(tmp_path):
    need(KITTI_ROOT), need(VLP16_ROOT)
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("project", overrides=["frames=[vlp16_sample,kitti_object]"])
    rows = project_frames(cfg, tmp_path)
    assert [r["frame"] for r in rows] == ["vlp16_sample", "kitti_object"]
    for r in rows:
        img = cv2.imread(r["overlay"])
        assert img is not None and r["pixels_with_depth"] > 2500
