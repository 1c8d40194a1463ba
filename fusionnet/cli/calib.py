"""``fusionnet-calib``: write the generic ``calib.json`` from a calibration tool's files.

    fusionnet-calib --intrinsics camera_info.yaml --extrinsics lidar_to_cam.txt out=calib.json
    fusionnet-calib --intrinsics ost.yaml --extrinsics tf.yaml --direction camera_to_lidar out=calib.json

Formats: see fusionnet.data.readers.calib_files (ROS camera_info / OpenCV FileStorage / KITTI / JSON
intrinsics; 4x4, 3x4, x y z qx qy qz qw, KITTI or JSON / YAML extrinsics). Prints the camera and
the camera centre in the LiDAR frame (a quick check of the direction); exits 2 on a bad file.
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="fusionnet-calib", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--intrinsics", required=True, help="camera intrinsics file")
    ap.add_argument("--extrinsics", required=True, help="LiDAR-camera extrinsics file")
    ap.add_argument("--direction", default="lidar_to_camera", choices=["lidar_to_camera", "camera_to_lidar"])
    ap.add_argument("--width", type=int, help="image width (when the intrinsics file has none)")
    ap.add_argument("--height", type=int, help="image height (when the intrinsics file has none)")
    ap.add_argument("out", help="out=<calib.json> (or just the path)")
    a = ap.parse_args(argv)
    for what, path in (("intrinsics", a.intrinsics), ("extrinsics", a.extrinsics)):
        if not os.path.isfile(path):  # before the readers (and torch) load
            print(f"fusionnet-calib: {what} file not found: {path}", file=sys.stderr)
            return 2
    import numpy as np

    from fusionnet.data.readers.calib_files import read_extrinsics, read_intrinsics, write_calib_json

    out = a.out.split("=", 1)[1] if a.out.startswith("out=") else a.out
    try:
        intr = read_intrinsics(a.intrinsics, a.width, a.height)
        T = read_extrinsics(a.extrinsics, a.direction, companion=a.intrinsics)
        calib = write_calib_json(intr, T, out)
    except (OSError, ValueError) as e:
        print(f"fusionnet-calib: {e}", file=sys.stderr)
        return 2
    centre = -np.asarray(calib["lidar_to_camera"])[:3, :3].T @ np.asarray(calib["lidar_to_camera"])[:3, 3]
    K = np.asarray(calib["K"])
    print(f"wrote {out}: {calib['width']}x{calib['height']}, fx {K[0, 0]:.1f} fy {K[1, 1]:.1f}, "
          f"camera centre in the LiDAR frame {np.round(centre, 3).tolist()} m")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
