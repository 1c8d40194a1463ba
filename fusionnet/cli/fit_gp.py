"""Fit a GP densifier config per sensor, honestly, on the *input* rings of the beam hold-out only
(the scored rings never reach the fit). Two objectives:

* ``--objective ml2``: type-II ML of the kernel and noise on the input rings' pixels, then a variance
  calibration on a hold-out inside them (every other input ring predicts the rest).
* ``--objective holdout``: a grid search (``--grid``) scored by pooled RMSE on the *scale-matched*
  inner hold-out (every other input ring predicts the rest at half the rows, so the gaps are as many
  pixels as in the scored protocol: ``fusionnet.eval.holdout.calibration.scale_matched_split``), then the
  variance calibrated on the same split (±1σ coverage 0.683).

    fusionnet-fit --data kitti_object --base gp_robust --objective holdout --out configs/densifier/gp_kitti.yaml
    fusionnet-fit --data nuscenes --base gp_robust --objective holdout --out configs/densifier/gp_nuscenes.yaml
    fusionnet-fit --data kitti_object --base gp_fill_log --out /tmp/gp_kitti_ml2.yaml
    fusionnet-fit --data kitti_object --set data.keep_every=2 --base gp_robust --objective holdout \
        --out configs/densifier/gp_kitti_32.yaml   # the 32-of-64 protocol
    fusionnet-fit --data sequence --set data.path=<seq> --objective holdout --name gp_mysensor
        # then: fusionnet-eval data=sequence data.path=<seq> data.sensor_gp=gp_mysensor

Prints the fitted values (and for ``holdout`` the best grid rows), writes the YAML and a JSON report
next to it (``<out>.json``).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import torch
from hydra import compose
from hydra.utils import instantiate
from omegaconf import OmegaConf

from fusionnet.cli.compose import compose_option, hydra_context
from fusionnet.config import build, resolve_threads
from fusionnet.data.partials import write_text_atomic
from fusionnet.densify.cache import predictive_noise
from fusionnet.densify.gp_parts import VarianceCalibration
from fusionnet.eval.holdout.calibration import (
    calibrate_intervals,
    fit_on_inputs,
    grid_search,
    leave_one_out_splits,
    scale_matched_split,
    split_rings,
    tied_with_best,
    variance_scale_for,
)
from fusionnet.geometry.projection import project_to_depth_map


def write_fitted(out: Path, yaml_text: str, report: dict) -> None:
    """The fitted config and its JSON report (``<out>.json``), each written atomically."""
    for path, text in ((out, yaml_text), (out.with_suffix(".json"), json.dumps(report, indent=1))):
        write_text_atomic(path, text)
    print(f"wrote {out} (use it as data.sensor_gp={out.stem} from the user configs, or data.sensor_gp={out})")


def inner_split(frame, keep_every):
    a, b = split_rings(frame.ring, keep_every)
    sa = project_to_depth_map(frame.points[a], frame.camera, frame.extrinsics)
    tb = project_to_depth_map(frame.points[b], frame.camera, frame.extrinsics)
    return sa, torch.where(sa > 0, torch.zeros_like(tb), tb)


def standardised_errors(gp, splits) -> torch.Tensor:
    """``|depth - target| / predictive sd`` at every target pixel of the inner splits."""
    zs = []
    with torch.inference_mode():
        for grey, sa, tb in splits:
            d, v = gp(grey, sa[None, None])
            v = v + predictive_noise(gp, v)
            m = tb[None, None] > 0
            zs.append((d[m] - tb[None, None][m]).abs() / v[m].clamp_min(1e-12).sqrt())
    return torch.cat(zs) if zs else torch.zeros(0)


def calibrate(gp, splits) -> tuple[float, float, float]:
    """The variance factor that puts 68.3 % of the inner hold-out's errors inside ±1σ, found as the
    hold-out objective finds it (:func:`~fusionnet.eval.holdout.calibration.variance_scale_for` on the
    errors at factor 1, the base's ``spread`` kept, windows without data on the same factor); sets
    ``gp.calibration`` and returns ``(factor, ±1σ coverage before, after)``."""
    spread = gp.calibration.spread  # the base's spread term stays (the YAML inherits it)
    gp.calibration = VarianceCalibration(1.0, spread)  # windows without data: the same factor
    z = standardised_errors(gp, splits)
    before = float((z <= 1).double().mean()) if z.numel() else math.nan
    gp.calibration = VarianceCalibration(variance_scale_for(z), spread)
    after = float((standardised_errors(gp, splits) <= 1).double().mean())
    return gp.calibration.scale, before, after


# the holdout objective's default grid (config keys of the base densifier); --grid key=v1,v2 replaces one
GRID = {
    "mean.prior.s": [30.0, 100.0, 300.0, 1000.0],
    "kernel.k_p_rows": [100.0, 400.0],
    "kernel.k_p": [16.0, 64.0],
    "kernel.k_i": [0.01, 0.1],
    "kernel.outputscale": [0.25, 1.0],
    "likelihood.noise_std": [0.3, 1.0],
}


def parse_grid(items: list[str]) -> dict:
    grid = dict(GRID)
    for item in items:
        key, _, vals = item.partition("=")
        if not vals:
            raise ValueError(f"--grid wants key=v1,v2,..., got {item!r}")
        try:
            grid[key] = [float(v) for v in vals.split(",")]
        except ValueError:
            raise ValueError(f"--grid {key}: values must be numbers, got {vals!r}") from None
    return grid


def yaml_lines(settings: dict[str, float | None]) -> list[str]:
    """YAML lines of dotted settings (``mean.prior.s``: nested blocks), each parent block once; None
    is written as ``null``."""
    tree: dict = {}
    for key, val in settings.items():
        node = tree
        *heads, leaf = key.split(".")
        for head in heads:
            node = node.setdefault(head, {})
        node[leaf] = val

    def emit(node: dict, indent: str) -> list[str]:
        out = []
        for k, v in node.items():
            if isinstance(v, dict):
                out += [f"{indent}{k}:", *emit(v, indent + "  ")]
            else:
                out.append(f"{indent}{k}: {'null' if v is None else format(v, '.6g')}")
        return out

    return emit(tree, "")


def holdout_fit(a, frames, k, t0) -> None:
    """Grid search + calibration on the scale-matched inner split; writes the YAML and JSON."""
    base = compose_option("densifier", a.base)
    grid = parse_grid(a.grid)
    for key in grid:
        if OmegaConf.select(base, key) is None:
            raise ValueError(f"--grid key {key!r} is not a setting of densifier={a.base}")

    def make(params):
        c = base.copy()
        for key, val in params.items():
            OmegaConf.update(c, key, val)
        return instantiate(c)

    if inner_kind(a) == "leave_one_out":
        splits = [s for f in frames for s in leave_one_out_splits(f, k, a.factor)]
    else:
        splits = [scale_matched_split(f, k, a.factor) for f in frames]
    best, rows = grid_search(make, grid, splits)
    ties = tied_with_best(rows)
    if len(ties) > 1:
        differ = sorted(key for key in grid if len({r[key] for r in ties}) > 1)
        print(
            f"warning: {len(ties)} settings tie at the best inner RMSE {rows[0]['rmse']:.4f} (they differ in "
            f"{', '.join(differ)}): the inner split cannot select these; the first in grid order is taken. "
            "A GP whose windows hold no data there returns its fill"
            + ("" if "context" in grid else ": try --grid context=8,24"),
            file=sys.stderr,
        )
    gp = make(best)
    cal = calibrate_intervals(gp, splits)
    scale, spread, cov2 = cal["best"]["variance_scale"], cal["best"]["spread_variance"], cal["best"]["cov2"]
    report = {"data": a.data, "set": a.set, "base": a.base, "objective": "holdout", "keep_every": k,
              "frames": [f.name for f in frames], "best": best, "variance_scale": scale,
              "spread_variance": spread, "prior_variance_scale": cal["best"]["prior_variance_scale"],
              "n_prior_targets": cal["best"]["n_prior_targets"], "inner_cov2_after": cov2, "calibration": cal["rows"],
              "inner_rmse": rows[0]["rmse"], "n_tied_best": len(ties), "grid_rows": rows,
              "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
    lines = [
        f"# Fitted by: fusionnet-fit --data {a.data} --base {a.base} --objective holdout"
        + "".join(f" --set {o}" for o in a.set)
        + "".join(f" --grid {g}" for g in a.grid)
        + f" --out {a.out}",
        f"# Grid of {len(rows)} settings scored on the {split_name(a, k)}",
        f"# of {len(frames)} frames (pooled RMSE {rows[0]['rmse']:.3f} m); intervals calibrated there (±1σ 0.683,",
        f"# ±2σ {cov2:.3f}: calibration.spread, calibration.scale). {honesty(a.protocol, k)}",
        "defaults:",
        f"  - {a.base}",
        "  - _self_",
    ]
    settings = {**best, "calibration.spread": spread, "calibration.scale": scale,
                "calibration.prior_scale": cal["best"]["prior_variance_scale"]}  # fmt: skip
    lines += yaml_lines(settings)
    write_fitted(a.out, "\n".join(lines) + "\n", report)
    print("| " + " | ".join([*grid, "inner rmse"]) + " |\n|" + "---|" * (len(grid) + 1))
    for r in rows[:10]:
        print("| " + " | ".join([*(f"{r[key]:g}" for key in grid), f"{r['rmse']:.3f}"]) + " |")
    print(json.dumps({key: val for key, val in report.items() if key != "grid_rows"}, indent=1))


def inner_kind(a) -> str:
    """``--inner auto``: leave-one-out splits within the read rings for a leave-one-out data set,
    else the scale-matched split."""
    if a.inner != "auto":
        return a.inner
    return "leave_one_out" if a.protocol == "leave_one_out" else "scale_matched"


def split_name(a, k: int) -> str:
    if inner_kind(a) == "leave_one_out":
        return f"leave-one-out inside the rings ring % {k} == 0 (rows merged x{a.factor})"
    return f"scale-matched hold-out inside the input rings (1 in {k})"


def honesty(protocol: str, k: int) -> str:
    """What the fit read, for the config's header: only rings ``ring % k == 0``. Under the keep-every
    protocol those are the input and the scored rings never reach the fit; under leave-one-out
    every ring is scored in turn, so only the others are a clean hold-out."""
    if protocol == "leave_one_out":
        clean = f"rings with ring % {k} != 0"
        return (
            f"Only rings ring % {k} == 0 were read; leave-one-out scores every ring, so the clean hold-out "
            f"is the {clean} (data.loo_rings)."
        )
    return "The scored rings were never used."


def fit(a) -> None:
    """The fit of ``fusionnet-fit`` (arguments: :func:`fusionnet.cli.fit.parse`)."""
    for item in a.set:
        if not item.startswith("data.") or "=" not in item:
            raise ValueError(f"--set wants data.<key>=<value>, got {item!r}")
    t0 = time.perf_counter()
    torch.set_num_threads(resolve_threads(a.threads))
    with hydra_context():
        cfg = compose("eval", overrides=[f"data={a.data}", *a.set])
    a.protocol = str(cfg.data.get("protocol", "every"))
    k = int(cfg.data.keep_every) if a.protocol == "every" else 2
    frames = build(cfg.data.source, "data.source").frames()
    if a.objective == "holdout":
        holdout_fit(a, frames, k, t0)
        return
    gp = instantiate(compose_option("densifier", a.base))
    greys = [f.grey[None, None].double() for f in frames]
    inputs = [project_to_depth_map(f.points[f.ring % k == 0], f.camera, f.extrinsics)[None, None] for f in frames]
    hist = fit_on_inputs(gp, greys, inputs, iters=a.iters)
    gp.float()
    splits = [(f.grey[None, None], *inner_split(f, k)) for f in frames]
    scale, before, after = calibrate(gp, splits)
    ls, sv = gp.kernel.lengthscale.detach(), float(gp.kernel.outputscale)
    kern = {"k_p": float(ls[1] ** 2), "outputscale": sv}
    if ls.numel() > 2 and 2 in gp.kernel.features:
        kern["k_i"] = float(ls[2] ** 2)
    if getattr(gp.kernel, "ard", False):
        kern["k_p_rows"] = float(ls[0] ** 2)
    fitted = {"kernel": kern, "noise_std": math.sqrt(float(gp.noise_var)), "variance_scale": scale}
    report = {"data": a.data, "set": a.set, "base": a.base, "keep_every": k, "frames": [f.name for f in frames]}
    report.update(fitted)
    report.update(lml_per_point=[hist[0], hist[-1]], inner_cov1_before=before, inner_cov1_after=after)
    report["seconds"] = round(time.perf_counter() - t0, 1)
    lines = [
        f"# Fitted by: fusionnet-fit --data {a.data} --base {a.base}"
        + "".join(f" --set {o}" for o in a.set)
        + f" --out {a.out}",
        f"# ML-II on the input rings (1 in {k}) of {len(frames)} frames; variance calibrated on a hold-out",
        f"# inside them (inner ±1σ coverage {before:.3f} -> {after:.3f}). {honesty(a.protocol, k)}",
        "defaults:",
        f"  - {a.base}",
        "  - _self_",
        *yaml_lines(
            {
                **{f"kernel.{key}": val for key, val in kern.items()},
                "likelihood.noise_std": math.sqrt(float(gp.noise_var)),
                "calibration.scale": scale,
                "calibration.prior_scale": None,
            }
        ),  # fmt: skip
    ]
    write_fitted(a.out, "\n".join(lines) + "\n", report)
    print(json.dumps(report, indent=1))
