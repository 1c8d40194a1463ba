"""``fusionnet-view <sequence>``: look at a sequence in Rerun (``pip install fusionnet[viewer]``):
the camera image, the LiDAR sweep in 3-D and projected, dense depth and its standard deviation, the
LiDAR memory, the image detector, the fused free space and its decision, ms per stage, on the
sequence's timeline. The frames go through :class:`fusionnet.Pipeline` (in time order, with the
LiDAR-only sweeps between them).

    fusionnet-view outputs/sequences/512x256_f12_v2/seed0/scenario6            # opens the viewer
    fusionnet-view <sequence> --save frames.rrd                                # headless: a file
    rerun frames.rrd                                                           # view it later
"""

from __future__ import annotations

import argparse
import sys

PROG = "fusionnet-view"


def parse(argv):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sequence", help="a sequence folder (manifest.json): a scenario or an imported recording")
    ap.add_argument("--save", help="write the recording to this .rrd file instead of opening the viewer")
    ap.add_argument("--frames", type=int, help="only the first N frames")
    ap.add_argument("--fusion", default="calibrated", choices=["calibrated", "safe"])
    ap.add_argument("--h-l", type=float, help="LiDAR height above the floor (m), when the manifest has no rig")
    ap.add_argument("--h-c", type=float, help="camera height above the floor (m) (default from the extrinsics)")
    return ap.parse_args(argv)


def view(a) -> int:
    try:
        import rerun as rr
    except ImportError:
        raise ValueError("the viewer needs rerun-sdk: pip install 'fusionnet[viewer]'") from None
    from fusionnet.data.sequence import Sequence
    from fusionnet.data.sweeps import sequence_sweeps
    from fusionnet.pipeline import Pipeline
    from fusionnet.viz.rerun_view import log_frame, log_setup

    seq = Sequence(a.sequence)
    h_l, h_c = seq.rig_heights()
    h_l = a.h_l if a.h_l is not None else h_l
    h_c = a.h_c if a.h_c is not None else h_c
    if h_l is None:
        raise ValueError(f"{seq.root}: the manifest has no rig heights; pass --h-l <LiDAR height in m>")
    rec = rr.RecordingStream("fusionnet", recording_id=seq.name)
    if a.save:
        rec.save(a.save)
    else:
        rec.spawn()
    log_setup(rec)
    sweeps = [s for s in sequence_sweeps(seq) if s.frame is None]
    f0 = seq.load(0)
    pipe = Pipeline(f0.camera, f0.extrinsics, h_l=h_l, h_c=h_c, fusion=a.fusion)
    n = len(seq) if a.frames is None else min(a.frames, len(seq))
    last = float("-inf")
    for i in range(n):
        f = f0 if i == 0 else seq.load(i)
        out = pipe.run(f, [s for s in sweeps if last < s.time <= f.lidar_time])
        last = f.lidar_time
        log_frame(rec, i, f, out)
    rec.flush()
    print(f"{PROG}: {n} frames of {seq.root} logged" + (f" to {a.save}" if a.save else " to the viewer"))
    return n


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    from fusionnet.cli.errors import run_reporting_user_errors

    run_reporting_user_errors(PROG, view, a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
