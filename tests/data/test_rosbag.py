import json

import numpy as np
import pytest
import torch

rosbags = pytest.importorskip("rosbags")

from fusionnet.data.readers.importers import import_recording  # noqa: E402
from fusionnet.data.sequence import Sequence  # noqa: E402


def _write_bag(path, n=3, bad_encoding_at=None):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    PF, PC2, Img = T["sensor_msgs/msg/PointField"], T["sensor_msgs/msg/PointCloud2"], T["sensor_msgs/msg/Image"]
    rng = np.random.default_rng(0)
    clouds = []
    with Writer(path, version=9) as w:
        cc = w.add_connection("/velodyne_points", PC2.__msgtype__, typestore=ts)
        ci = w.add_connection("/camera/image", Img.__msgtype__, typestore=ts)
        for k in range(n):
            pts = np.zeros(
                200,
                dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"), ("pad", "<u2")],
            )
            pts["x"], pts["y"], pts["z"] = rng.uniform(2, 8, 200), rng.uniform(-2, 2, 200), rng.uniform(-0.5, 1, 200)
            pts["intensity"], pts["ring"] = rng.uniform(0, 100, 200), rng.integers(0, 16, 200)
            clouds.append(pts)
            fields = [
                PF(name="x", offset=0, datatype=7, count=1),
                PF(name="y", offset=4, datatype=7, count=1),
                PF(name="z", offset=8, datatype=7, count=1),
                PF(name="intensity", offset=12, datatype=7, count=1),
                PF(name="ring", offset=16, datatype=4, count=1),
            ]
            stamp = Time(sec=10 + k, nanosec=0)
            msg = PC2(
                header=Header(stamp=stamp, frame_id="velodyne"),
                height=1,
                width=200,
                fields=fields,
                is_bigendian=False,
                point_step=20,
                row_step=4000,
                data=np.frombuffer(pts.tobytes(), np.uint8),
                is_dense=True,
            )
            w.write(cc, (10 + k) * 10**9, ts.serialize_cdr(msg, PC2.__msgtype__))
            img = np.full((48, 64, 3), 40 * k, np.uint8)
            enc = "yuv422" if k == bad_encoding_at else "rgb8"
            im = Img(
                header=Header(stamp=Time(sec=10 + k, nanosec=20_000_000), frame_id="cam"),
                height=48,
                width=64,
                encoding=enc,
                is_bigendian=0,
                step=64 * 3,
                data=img.reshape(-1),
            )
            w.write(ci, (10 + k) * 10**9 + 20_000_000, ts.serialize_cdr(im, Img.__msgtype__))
    return clouds


def _calib(path):
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    path.write_text(
        json.dumps(
            {"K": [[50, 0, 32], [0, 50, 24], [0, 0, 1]], "width": 64, "height": 48, "lidar_to_camera": T.tolist()}
        )
    )
    return path


def test_bag_round_trip(tmp_path):
    clouds = _write_bag(tmp_path / "bag", bad_encoding_at=1)
    calib = _calib(tmp_path / "calib.json")
    rep = import_recording("rosbag", tmp_path / "bag", tmp_path / "seq", calib=str(calib))
    assert len(rep.written) == 2 and len(rep.skipped) == 1 and "encoding" in rep.skipped[0][1]
    seq = Sequence(tmp_path / "seq")
    f = seq.load(1)  # the third cloud
    c = clouds[2]
    assert np.allclose(f.points.numpy(), np.stack([c["x"], c["y"], c["z"]], 1))
    assert torch.equal(f.ring, torch.from_numpy(c["ring"].astype(np.int64)))
    assert f.rgb[0, 0, 0] == 80


def test_bag_errors(tmp_path):
    _write_bag(tmp_path / "bag", n=1)
    with pytest.raises(FileNotFoundError, match=r"calibration \(calib.json.*\) not found"):
        import_recording("rosbag", tmp_path / "bag", tmp_path / "seq")
    calib = _calib(tmp_path / "calib.json")
    with pytest.raises(ValueError, match="no sensor_msgs/msg/PointCloud2 topic named"):
        import_recording("rosbag", tmp_path / "bag", tmp_path / "seq", calib=str(calib), cloud_topic="/lidar")
