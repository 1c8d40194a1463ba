"""``fusionnet-import <format> <src> out=<dir>``: convert a recording into the sequence format.

Formats: kitti_object, kitti_raw, nuscenes, vlp16_sample, pcd, rosbag, dgp (see fusionnet.data.readers.importers).
Prints what was written and every skipped frame with its reason; exits 1 if nothing could be read.
"""

from __future__ import annotations

import argparse
import os
import sys

FORMAT_NAMES = ("dgp", "kitti_object", "kitti_raw", "nuscenes", "pcd", "rosbag", "vlp16_sample")
"""The readers' names (``fusionnet.data.readers.importers.FORMATS``, imported after parsing: --help
without torch; a test checks they agree)."""


def missing_input(a) -> str | None:
    """The message for a missing source or (pcd / rosbag) calibration, as the readers word it."""
    if not os.path.exists(a.src):
        return f"source not found: {a.src}"
    if a.format in ("pcd", "rosbag"):
        src = os.path.abspath(a.src)
        calib = a.calib or os.path.join(src if a.format == "pcd" else os.path.dirname(src), "calib.json")
        if not os.path.isfile(calib):
            return f"calibration (calib.json: K, width, height, lidar_to_camera) not found: {calib}"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="fusionnet-import", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("format", choices=FORMAT_NAMES)
    ap.add_argument("src")
    ap.add_argument("out", help="out=<dir> (or just <dir>)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing non-empty output folder")
    ap.add_argument(
        "--calib",
        help="kitti_raw: folder of calib_cam_to_cam.txt + calib_velo_to_cam.txt (default: the date folder, "
        "then the drive folder); pcd / rosbag: the calib.json (default: in the folder / next to the bag)",
    )
    ap.add_argument(
        "--rings",
        help="'auto' or the sensor's beam count, for clouds without a ring field "
        "(KITTI: from the firing order, default 64; pcd / rosbag / dgp: from the beam elevations, "
        "default: store no rings)",
    )
    ap.add_argument("--cloud-topic", help="rosbag: PointCloud2 topic (default: the first)")
    ap.add_argument("--image-topic", help="rosbag: Image topic (default: the first)")
    ap.add_argument("--camera", help="dgp: camera sensor name (default: the first image datum)")
    ap.add_argument("--lidar", help="dgp: LiDAR sensor name (default: the first point-cloud datum)")
    a = ap.parse_args(argv)
    if (missing := missing_input(a)) is not None:  # before the readers (and torch) load
        print(f"fusionnet-import: error: {missing}", file=sys.stderr)
        return 2
    from fusionnet.cli.errors import MACHINE_FAULTS
    from fusionnet.data.readers.importers import import_recording

    out = a.out.split("=", 1)[1] if a.out.startswith("out=") else a.out
    opts = {"calib": a.calib, "cloud_topic": a.cloud_topic, "image_topic": a.image_topic, "rings": a.rings}
    opts |= {"camera": a.camera, "lidar": a.lidar}
    try:
        report = import_recording(a.format, a.src, out, overwrite=a.overwrite, **opts)
    except KeyboardInterrupt:  # what was written is complete (atomic files); a rerun resumes
        print("fusionnet-import: interrupted", file=sys.stderr)
        return 130
    except OSError as e:
        if e.errno in MACHINE_FAULTS:  # a full disk, a read-only folder: the machine, naming the path
            print(
                f"fusionnet-import: error: {e.filename or out}: {e.strerror or os.strerror(e.errno)}", file=sys.stderr
            )
            return 1
        print(f"fusionnet-import: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2 if isinstance(e, FileNotFoundError | NotADirectoryError | IsADirectoryError) else 1
    except (ValueError, ImportError) as e:  # the recording or the arguments: a user error
        print(f"fusionnet-import: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    print(report.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
