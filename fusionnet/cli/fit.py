"""``fusionnet-fit``: fit a GP densifier for a sensor on the *input* rings of its hold-out only (the
scored rings never reach the fit), and write its config where ``data.sensor_gp=<name>`` finds it.

    fusionnet-fit --data sequence --set data.path=<seq> --objective holdout --name gp_mysensor
    fusionnet-eval data=sequence data.path=<seq> data.sensor_gp=gp_mysensor

``--name`` writes ``<user configs>/densifier/<name>.yaml`` (``$FUSIONNET_HOME/configs`` or the
checkout's / current folder's ``user_configs/``; ``data.sensor_gp`` and ``densifier_config`` look
there after ``configs/densifier/``); ``--out`` writes any path (``data.sensor_gp=<path>`` reads it).
The objectives and protocol options: ``fusionnet.cli.fit_gp``. Exits 2 on a user error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

PROG = "fusionnet-fit"


def parse(argv):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="kitti_object", help="a data config (configs/data/<name>.yaml)")
    ap.add_argument("--base", default="gp_robust", help="the densifier config the fit starts from")
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--name", help="write <user configs>/densifier/<name>.yaml (found by data.sensor_gp=<name>)")
    where.add_argument("--out", type=Path, help="write this YAML path")
    ap.add_argument("--objective", choices=("ml2", "holdout"), default="holdout")
    ap.add_argument("--iters", type=int, default=120, help="ml2: optimiser steps")
    ap.add_argument("--factor", type=int, default=2, help="holdout: row merge factor of the inner split")
    ap.add_argument("--inner", choices=("auto", "scale_matched", "leave_one_out"), default="auto",
                    help="holdout: inner split (auto: leave_one_out for such data, else scale_matched)")  # fmt: skip
    ap.add_argument("--grid", action="append", default=[], help="key=v1,v2 (holdout objective), repeatable")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a data override of the protocol to fit (e.g. data.path=<seq>), repeatable")  # fmt: skip
    ap.add_argument("--threads", default="auto", help="torch threads: a number or auto")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    from fusionnet.cli.errors import run_reporting_user_errors
    from fusionnet.config import user_config_dir

    if a.threads != "auto":
        a.threads = int(a.threads) if a.threads.isdigit() else a.threads
    if a.name is not None:
        if not a.name.replace("_", "").replace("-", "").isalnum():
            print(f"{PROG}: error: --name must be letters, digits, _ or -, got {a.name!r}", file=sys.stderr)
            return 2
        a.out = user_config_dir() / "densifier" / f"{a.name}.yaml"
    from fusionnet.cli.fit_gp import fit

    run_reporting_user_errors(PROG, fit, a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
