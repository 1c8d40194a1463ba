"""``fusionnet-run <sequence> --out <dir>``: stream a sequence folder (a built-in scenario or an
imported recording) through :class:`fusionnet.Pipeline`, frame by frame in time order, with the
LiDAR-only sweeps between frames where the folder has them (``sweeps/``).

Writes ``<out>/<frame>.npz`` per frame (``p_free``, ``free``, ``depth``, ``variance``, ``memory``,
``p_image``, ``zone``, ``ms_<stage>``, ``status``: a JSON text of what the frame used,
docs/stream_faults.md; each file written to a temporary name and renamed into
place) and ``<out>/run.json`` (what wrote them). Resumable: a rerun into the same folder with the
same settings replays the frames already written through the memory and the image detector (no
densifying) and computes the rest, so the files are those of one uninterrupted run; other settings
are refused. Exits 2 on a user error, 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from fusionnet.cli.errors import require_sequence_folder
from fusionnet.config import resolve_threads

PROG = "fusionnet-run"


def parse(argv):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sequence", help="a sequence folder (manifest.json)")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--fusion", default="calibrated", choices=["calibrated", "safe"], help="shipped fusion weights")
    ap.add_argument("--preset", default="full", choices=["full", "fast"], help="pipeline settings (docs/benchmarks.md)")
    ap.add_argument("--h-l", type=float, help="LiDAR height above the floor (m), when the manifest has no rig")
    ap.add_argument("--h-c", type=float, help="camera height above the floor (m) (default from the extrinsics)")
    ap.add_argument("--threads", default="auto", help="torch threads: a number or auto (results do not depend on it)")
    ap.add_argument("--device", default="cpu", help="cpu or cuda")
    ap.add_argument("--frames", type=int, help="only the first N frames")
    return ap.parse_args(argv)


def run(a) -> dict:
    threads = resolve_threads(int(a.threads) if a.threads.isdigit() else a.threads)  # mistakes: before torch
    require_sequence_folder(a.sequence)
    import numpy as np
    import torch

    import fusionnet
    from fusionnet.data.partials import write_npz_atomic, write_text_atomic
    from fusionnet.data.sequence import Sequence, remove_stale
    from fusionnet.data.sweeps import sequence_stream
    from fusionnet.pipeline import Pipeline, preset
    from fusionnet.progress import track

    torch.set_num_threads(threads)
    seq = Sequence(a.sequence)
    pipe = Pipeline.for_sequence(seq, a.h_l, a.h_c, device=a.device, **preset(a.preset, a.fusion))
    h_l, h_c = pipe.h_l, pipe.h_c
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale(out)
    n = len(seq) if a.frames is None else min(len(seq), a.frames)
    settings = {"format": "fusionnet-run", "fusionnet": fusionnet.__version__, "sequence": str(seq.root.resolve()),
                "fusion": a.fusion, "preset": a.preset, "h_l": h_l, "h_c": h_c}  # fmt: skip
    meta = out / "run.json"
    if meta.is_file():
        old = json.loads(meta.read_text())
        if {k: old.get(k) for k in settings} != settings:
            raise ValueError(f"{out} holds a run with other settings ({meta}); choose another --out")
    write_text_atomic(meta, json.dumps(settings, indent=1))
    written, replayed, faults, t0 = 0, 0, 0, time.perf_counter()
    for i, f, history in track(sequence_stream(seq, n), f"{PROG} {seq.name}", total=n):
        path = out / f"{seq.frame_name(i)}.npz"
        if path.is_file():
            pipe.advance(f, history)
            replayed += 1
            continue
        r = pipe.run(f, history)
        arrays = {"p_free": r.p_free, "free": r.free, "depth": r.depth, "memory": r.memory, "p_image": r.p_image,
                  "zone": r.zone, **({"variance": r.variance} if r.variance is not None else {})}  # fmt: skip
        payload = {k: v.cpu().numpy() for k, v in arrays.items()}
        payload |= {f"ms_{k}": np.asarray(v, np.float64) for k, v in r.ms.items()}
        payload["status"] = np.asarray(json.dumps(r.status.as_dict()))
        write_npz_atomic(path, compressed=True, **payload)
        written += 1
        if not r.status.ok:
            faults += 1
            print(f"{PROG}: {seq.frame_name(i)}: {r.status.summary()}")
    dt = time.perf_counter() - t0
    print(f"{PROG}: {written} frames written ({faults} with a stream fault), {replayed} replayed from an earlier "
          f"run, in {dt:.1f} s; files in {out}")  # fmt: skip
    return {"written": written, "replayed": replayed, "faults": faults, "out": str(out)}


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    from fusionnet.cli.errors import run_reporting_user_errors

    run_reporting_user_errors(PROG, run, a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
