"""ROS 1 / ROS 2 bags with ``sensor_msgs/PointCloud2`` and ``sensor_msgs/Image`` (pure-Python
``rosbags`` package, an optional dependency: ``pip install rosbags``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fusionnet.data.frame import Frame
from fusionnet.data.readers.cloud import camera_from_calib, cloud_from_fields

# sensor_msgs/PointField datatypes
_PF = {1: "i1", 2: "u1", 3: "<i2", 4: "<u2", 5: "<i4", 6: "<u4", 7: "<f4", 8: "<f8"}


def cloud_to_arrays(msg) -> dict[str, np.ndarray]:
    """Fields of a PointCloud2 message as 1-D arrays (x, y, z, and any others such as intensity, ring)."""
    if msg.is_bigendian:
        raise ValueError("big-endian PointCloud2 is not supported")
    names, formats, offsets = [], [], []
    if msg.point_step <= 0 or msg.width < 0 or msg.height < 0:
        raise ValueError(f"PointCloud2 has point_step {msg.point_step}, width {msg.width}, height {msg.height}")
    for f in msg.fields:
        if f.datatype not in _PF:
            raise ValueError(f"PointCloud2 field {f.name!r} has unknown datatype {f.datatype}")
        if f.name in names:
            raise ValueError(f"PointCloud2 field {f.name!r} appears twice")
        if f.offset < 0 or f.offset + np.dtype(_PF[f.datatype]).itemsize > msg.point_step:
            raise ValueError(f"PointCloud2 field {f.name!r} at offset {f.offset} overruns point_step {msg.point_step}")
        names.append(f.name)
        formats.append(_PF[f.datatype])
        offsets.append(f.offset)
    dt = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": msg.point_step})
    n = msg.width * msg.height
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size < n * msg.point_step:
        raise ValueError(f"PointCloud2 holds {data.size} bytes, header says {n} x {msg.point_step}")
    arr = np.frombuffer(data[: n * msg.point_step].tobytes(), dtype=dt)
    return {k: np.ascontiguousarray(arr[k]) for k in names}


def image_to_rgb(msg) -> np.ndarray:
    """An Image message as (H, W, 3) uint8 RGB (encodings rgb8, bgr8, mono8)."""
    data = np.asarray(msg.data, dtype=np.uint8)
    ch = {"rgb8": 3, "bgr8": 3, "mono8": 1}.get(msg.encoding)
    if ch is None:
        raise ValueError(f"unsupported image encoding {msg.encoding!r} (rgb8, bgr8, mono8)")
    if msg.width <= 0 or msg.height <= 0 or msg.step < msg.width * ch:
        raise ValueError(f"image of {msg.width} x {msg.height} ({msg.encoding}) cannot have row step {msg.step}")
    if data.size < msg.height * msg.step:
        raise ValueError(f"image holds {data.size} bytes, header says {msg.height} x {msg.step}")
    img = (
        data[: msg.height * msg.step]
        .reshape(msg.height, msg.step)[:, : msg.width * ch]
        .reshape(msg.height, msg.width, ch)
    )
    if msg.encoding == "bgr8":
        img = img[..., ::-1]
    if ch == 1:
        img = np.repeat(img, 3, 2)
    return np.ascontiguousarray(img)


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def read_rosbag(
    path: str | Path, calib: dict, cloud_topic: str | None = None, image_topic: str | None = None, max_dt: float = 0.1
):
    """Yield ``(name, loader)`` pairs of LiDAR + camera frames from a bag: every cloud is paired with
    the image nearest in time (within ``max_dt`` s, else the frame is reported and skipped).

    Args:
        path: a ROS 2 bag folder or a ROS 1 ``.bag`` file.
        calib: ``K``, ``width``, ``height``, ``lidar_to_camera`` (4x4), optional ``dist``.
        cloud_topic, image_topic: topics (default: the first of each type).
    """
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as e:
        raise ImportError("reading bags needs the 'rosbags' package: pip install rosbags") from e
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"bag not found: {path}")
    cam, ext = camera_from_calib(calib)
    clouds: list = []
    images: list = []
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:

        def pick(msgtype, topic):
            conns = [c for c in reader.connections if c.msgtype == msgtype and (topic is None or c.topic == topic)]
            if not conns:
                raise ValueError(f"{path}: no {msgtype} topic" + (f" named {topic!r}" if topic else ""))
            return [c for c in conns if c.topic == conns[0].topic]

        pc, im = pick("sensor_msgs/msg/PointCloud2", cloud_topic), pick("sensor_msgs/msg/Image", image_topic)
        for conn, _, raw in reader.messages(connections=pc + im):
            msg = reader.deserialize(raw, conn.msgtype)
            (clouds if conn.msgtype.endswith("PointCloud2") else images).append((_stamp(msg), msg))
    if not images:
        raise ValueError(f"{path}: no image messages")
    img_t = np.array([t for t, _ in images])
    out = []
    for k, (t, cloud) in enumerate(clouds):
        j = int(np.argmin(np.abs(img_t - t)))
        gap = float(abs(img_t[j] - t))

        def load(cloud=cloud, img=images[j][1], dt=gap, k=k):
            if dt > max_dt:
                raise ValueError(f"no image within {max_dt} s of cloud {k} (nearest {dt:.3f} s)")
            pts, ring, inten = cloud_from_fields(cloud_to_arrays(cloud), f"cloud {k}")
            rgb = image_to_rgb(img)
            if rgb.shape[:2] != (cam.height, cam.width):
                raise ValueError(
                    f"cloud {k}: image is {rgb.shape[1]}x{rgb.shape[0]}, calib says {cam.width}x{cam.height}"
                )
            return Frame(pts, rgb, cam, ext, inten, ring, f"cloud{k:05d}")

        out.append((f"cloud{k:05d}@{t:.3f}", load))
    return out
