"""``fusionnet-fit``: fit a GP densifier for a sensor on the *input* rings of its hold-out only (the
scored rings never reach the fit), and write its config where ``data.sensor_gp=<name>`` finds it.

    fusionnet-fit data=sequence data.path=<seq> name=gp_mysensor
    fusionnet-eval data=sequence data.path=<seq> data.sensor_gp=gp_mysensor

``name=`` writes ``<user configs>/densifier/<name>.yaml`` (``$FUSIONNET_HOME/configs`` or the
checkout's / current folder's ``user_configs/``; ``data.sensor_gp`` and ``densifier_config`` look
there after ``configs/densifier/``); ``out=`` writes any path (``data.sensor_gp=<path>`` reads it).
The settings: ``configs/fit.yaml``; the fit: :mod:`fusionnet.eval.holdout.fit`. Exits 2 on a user error.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from fusionnet.cli.hydra_command import hydra_command
from fusionnet.config import user_config_dir

PROG = "fusionnet-fit"


def target(cfg) -> Path:
    """The YAML to write: ``name`` (in the user configs) or ``out``, exactly one of them."""
    if (cfg.name is None) == (cfg.out is None):
        raise ValueError("give exactly one of name=<config name> or out=<yaml path>")
    if cfg.name is not None:
        name = str(cfg.name)
        if not name.replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"name must be letters, digits, _ or -, got {name!r}")
        return user_config_dir() / "densifier" / f"{name}.yaml"
    return Path(str(cfg.out))


def settings_found(cfg) -> Path:
    """The command's own settings, checked before anything heavy is imported; returns :func:`target`."""
    if int(cfg.data.get("ring_offset", 0)) != 0:
        raise ValueError("fusionnet-fit reads the input rings ring % keep_every == 0: data.ring_offset must be 0")
    if str(cfg.data.get("holdout", "auto")) == "blocks":
        raise ValueError("data.holdout=blocks (image tiles) cannot be fitted on held-out rings; "
                         "use data.holdout=elevation_bands for a LiDAR without rings")  # fmt: skip
    return target(cfg)


def command_line(argv: list[str]) -> str:
    """The overrides that made this fit, for the config's header."""
    return " ".join([PROG, *(a if " " not in a else repr(a) for a in argv)])


def job(cfg, out_dir: str) -> dict:
    """The fit (:func:`fusionnet.eval.holdout.fit.fit_gp`) of the composed ``configs/fit.yaml``."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from fusionnet.cli.compose import compose_option, hydra_choice
    from fusionnet.config import build
    from fusionnet.data.partials import write_text_atomic
    from fusionnet.data.sources import holdout_frames
    from fusionnet.eval.holdout.fit import FitSettings, fit_gp

    out = settings_found(cfg)
    settings = FitSettings.from_mapping({key: cfg[key] for key in ("objective", "iters", "factor", "inner")}
                                        | {"grid": OmegaConf.to_container(cfg.grid)})  # fmt: skip
    base = compose_option("densifier", str(cfg.base))
    for key, _ in settings.grid:
        if OmegaConf.select(base, key) is None:
            raise ValueError(f"grid.{key} is not a setting of densifier={cfg.base}")

    def make(params: dict):
        c = base.copy()
        for key, val in params.items():
            OmegaConf.update(c, key, val)
        return instantiate(c)

    task = cfg.data.task
    if "protocol" not in task:
        raise ValueError(f"data={hydra_choice(cfg, 'data')} has no hold-out to fit on: use a real set "
                         "(data=kitti_object|vlp16_sample|nuscenes|sequence)")  # fmt: skip
    protocol = build(task.protocol, "data.task.protocol")  # the evaluation's (configs/task/holdout.yaml)
    holdout, bands = str(task.holdout), int(task.bands)
    frames, holdout = holdout_frames(build(cfg.data.source, "data.source"), holdout, bands)
    fitted = fit_gp(make, str(cfg.base), frames, protocol, settings, command_line(sys.argv[1:]))
    fitted.report = {"data": str(cfg.data.name), "holdout": holdout, **fitted.report}
    if holdout == "elevation_bands":
        fitted.header.append(f"(a LiDAR without rings: its {bands} equal-count elevation bands are the rings "
                             "above, as in the evaluation's data.holdout=elevation_bands)")  # fmt: skip
    if fitted.report.get("n_tied_best", 1) > 1:
        differ = ", ".join(fitted.report["tied_differ_in"]) or "nothing: the same values"
        print(f"warning: {fitted.report['n_tied_best']} settings tie at the best RMSE "
              f"{fitted.report['best_rmse']:.4f} (they differ in {differ}): the splits cannot select these; "
              "the first in grid order is taken. A GP whose windows hold no data there returns its fill"
              + ("" if any(key == "context" for key, _ in settings.grid) else ": try '+grid.context=[8,24]'"),
              file=sys.stderr)  # fmt: skip
    for path, text in ((out, fitted.yaml()), (out.with_suffix(".json"), json.dumps(fitted.report, indent=1))):
        write_text_atomic(path, text)
    print(f"wrote {out} (use it as data.sensor_gp={out.stem} from the user configs, or data.sensor_gp={out})")
    rows = fitted.report.get("grid_rows", [])
    if rows:
        keys = [key for key, _ in settings.grid]
        print("| " + " | ".join([*keys, "rmse"]) + " |\n|" + "---|" * (len(keys) + 1))
        for r in rows[:10]:
            print("| " + " | ".join([*(f"{r[key]:g}" for key in keys), f"{r['rmse']:.3f}"]) + " |")
    print(json.dumps({key: val for key, val in fitted.report.items() if key != "grid_rows"}, indent=1))
    return fitted.report


main = hydra_command(PROG, "fit", job, check=settings_found)

if __name__ == "__main__":
    main()
