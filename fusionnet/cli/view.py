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

from fusionnet.cli.errors import require_sequence_folder

PROG = "fusionnet-view"


def parse(argv):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sequence", help="a sequence folder (manifest.json): a scenario or an imported recording")
    ap.add_argument("--save", help="write the recording to this .rrd file instead of opening the viewer")
    ap.add_argument("--frames", type=int, help="only the first N frames")
    ap.add_argument("--fusion", default="calibrated", choices=["calibrated", "safe"])
    ap.add_argument("--preset", default="full", choices=["full", "fast"], help="pipeline settings (docs/benchmarks.md)")
    ap.add_argument("--h-l", type=float, help="LiDAR height above the floor (m), when the manifest has no rig")
    ap.add_argument("--h-c", type=float, help="camera height above the floor (m) (default from the extrinsics)")
    return ap.parse_args(argv)


def view(a) -> int:
    require_sequence_folder(a.sequence)  # before the viewer and torch load
    try:
        import rerun as rr
    except ImportError:
        raise ValueError("the viewer needs rerun-sdk: pip install 'fusionnet[viewer]'") from None
    from fusionnet.data.sequence import Sequence
    from fusionnet.data.sweeps import sequence_stream
    from fusionnet.pipeline import Pipeline, preset
    from fusionnet.progress import track
    from fusionnet.viz.rerun_view import log_frame, log_setup

    seq = Sequence(a.sequence)
    pipe = Pipeline.for_sequence(seq, a.h_l, a.h_c, **preset(a.preset, a.fusion))
    rec = rr.RecordingStream("fusionnet", recording_id=seq.name)
    if a.save:
        rec.save(a.save)
    else:
        rec.spawn()
    log_setup(rec)
    n = 0
    total = len(seq) if a.frames is None else min(len(seq), a.frames)
    for i, f, history in track(sequence_stream(seq, a.frames), f"{PROG} {seq.name}", total=total):
        log_frame(rec, i, f, pipe.run(f, history))
        n += 1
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
