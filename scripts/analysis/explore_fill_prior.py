#!/usr/bin/env python
"""The sensor GP with another densifier's fill as its prior mean (the GP then models the fill's
residual), beside that fill and the sensor GP, on a real set's hold-out (the data config's
protocol; intervals calibrated on the image's other sectors). One pre-declared variant per run, the
sensor GP's other settings as fitted on the input rings; prints MAE / RMSE / calibrated ±1σ and
writes JSON.

    python scripts/analysis/explore_fill_prior.py [--data nuscenes] [--fill colorization]
        [--out outputs/fill_prior.json]
"""

from __future__ import annotations

import argparse
import json
import time


def main(argv=None) -> int:
    import torch
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from fusionnet.cli.compose import compose_option
    from fusionnet.config import CONFIG_DIR, build
    from fusionnet.data.holdout import holdout_protocol
    from fusionnet.data.sources import holdout_frames
    from fusionnet.densify import FillMean
    from fusionnet.eval.holdout.task import RunIntervals, evaluate_holdout

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="nuscenes")
    ap.add_argument("--fill", default="colorization", help="a configs/densifier option")
    ap.add_argument("--out", default="outputs/fill_prior.json")
    a = ap.parse_args(argv)
    torch.set_num_threads(2)
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        d = compose("eval", overrides=[f"data={a.data}"]).data
        fill = instantiate(compose_option("densifier", a.fill))
        gp = instantiate(compose_option("densifier", str(d.sensor_gp)))
        variant = instantiate(compose_option("densifier", str(d.sensor_gp)))
    variant.mean = FillMean(fill)
    loo = None if d.get("loo_rings") is None else list(d.loo_rings)
    holdout = str(d.get("holdout", "auto"))
    protocol = holdout_protocol(str(d.get("protocol", "every")), holdout, d.keep_every, d.get("ring_offset", 0),
                                loo, d.get("block", 32))  # fmt: skip
    frames, _ = holdout_frames(build(d.source, "data.source"), holdout, int(d.get("bands", 16)))
    t0 = time.perf_counter()
    dens = {a.fill: fill, str(d.sensor_gp): gp, f"{d.sensor_gp}+{a.fill}_mean": variant}
    rows = evaluate_holdout(frames, dens, protocol, a.data, RunIntervals("sector"))
    print(f"{a.data}: {len(frames)} frames, {time.perf_counter() - t0:.0f} s")
    for r in rows:
        nan = float("nan")
        print(f"{r['frame']} {r['method']}: MAE {r.get('mae', nan):.3f} RMSE {r.get('rmse', nan):.3f} "
              f"cov1 {r.get('cov1', nan):.3f} {r.get('error', '')}")  # fmt: skip
    with open(a.out, "w") as fh:
        json.dump(rows, fh, indent=1, default=str)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
