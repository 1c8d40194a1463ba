"""Train (or reuse from the evaluation's cache) the default configuration's detectors (HOG + SVM and
the learned heads) and fit the probabilistic fusion, on the built-in scenarios' training rendering
only, and write them into the package (``fusionnet/fsd/weights/``), where ``fusionnet-eval`` uses
them when its settings produce the same key (``eval.detectors.pretrained``) and
:class:`fusionnet.Pipeline` loads the fusion weights.

    python scripts/export_weights.py [--fusion-only] [--prefix P] [hydra overrides of configs/eval.yaml]

The pipeline's ``fast`` preset's weights (``fusion_fast_*.json``)::

    python scripts/export_weights.py --fusion-only --prefix fast_ \
        method.fusion_probabilistic.densifier=gp_fast ogm.online.selfsup.refine=true

``--fusion-only`` refits the fusion weights and keeps the package's detectors (their training does
not read the online settings; retrained on another CPU they come out different: CHANGELOG 0.3.0).

The training and the fit are the ones ``fusionnet-eval`` runs (``fusionnet.train.detectors``,
``fusionnet.eval.parts.fusion_model``): they read the training rendering (``data.train_seed``) and
the validation rendering (the heads' model selection), never a test rendering.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from fusionnet.cli.evaluate import build_methods, fusion_model, fusion_parts
from fusionnet.cli.quiet import quiet_lightning
from fusionnet.cli.training import detector_key, load_or_train_detectors
from fusionnet.config import CONFIG_DIR
from fusionnet.eval.online_methods import ProbabilisticFusion
from fusionnet.fsd.fusion_model import SHIPPED
from fusionnet.train.detectors import CACHE_KEYS, SHIPPED_DETECTORS
from fusionnet.train.fusion import fusion_key


def export_detectors(cfg) -> None:
    """Copy the cached training of ``cfg`` (trained first when absent) without its Lightning runs."""
    load_or_train_detectors(cfg, print)
    src = Path(cfg.eval.detectors.cache_dir) / detector_key(cfg)
    tmp = SHIPPED_DETECTORS.with_name(".detectors.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(src, tmp, ignore=shutil.ignore_patterns("runs"))
    tmp.chmod(0o755)
    meta = json.loads((tmp / "config.json").read_text())  # the key and settings, not this machine's paths
    meta["config"] = {k: v for k, v in meta["config"].items() if k not in CACHE_KEYS}
    (tmp / "config.json").write_text(json.dumps(meta, indent=1))
    shutil.rmtree(SHIPPED_DETECTORS, ignore_errors=True)
    tmp.rename(SHIPPED_DETECTORS)
    print(f"wrote {SHIPPED_DETECTORS} (key {detector_key(cfg)})")


def main(overrides: list[str]) -> None:
    fusion_only = "--fusion-only" in overrides
    overrides = [o for o in overrides if o != "--fusion-only"]
    prefix = ""
    if "--prefix" in overrides:
        k = overrides.index("--prefix")
        prefix = overrides[k + 1]
        overrides = overrides[:k] + overrides[k + 2 :]
    torch.set_num_threads(2)
    quiet_lightning()
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[*overrides, "eval.detectors.pretrained=false"])
        dm = instantiate(cfg.data.scenes)
        dm.prepare_data()
        method = next(m for m in build_methods(cfg).values() if isinstance(m, ProbabilisticFusion))
        key = fusion_key(fusion_parts(cfg, dm, method))
        models = fusion_model(cfg, dm, method, print)
    SHIPPED.mkdir(parents=True, exist_ok=True)
    for name, model in models.items():
        trained_on = f"scenarios {list(dm.train_scenarios)}, seed {cfg.data.train_seed}"
        model.info = {**model.info, "key": key, "trained_on": trained_on}
        model.save(SHIPPED / f"fusion_{prefix}{name}.json")
        print(f"wrote {SHIPPED / f'fusion_{prefix}{name}.json'} (key {key})")
    if not fusion_only:
        export_detectors(cfg)


if __name__ == "__main__":
    main(sys.argv[1:])
