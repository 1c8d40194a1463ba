"""Fit (or reuse from the evaluation's cache) the probabilistic fusion's weights on the built-in
scenarios' training rendering and write them where :class:`fusionnet.Pipeline` finds them
(``fusionnet/fsd/weights/fusion_{calibrated,safe}.json``).

    python scripts/export_fusion_weights.py [hydra overrides of configs/eval.yaml]

The fit is the one ``fusionnet-eval`` runs (``fusionnet.eval.parts.fusion_model``): it
reads the training rendering (``data.train_seed``) only, never a test rendering.
"""

from __future__ import annotations

import sys

import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from fusionnet.config import CONFIG_DIR
from fusionnet.eval.online_methods import ProbabilisticFusion
from fusionnet.eval.parts import build_methods, fusion_model
from fusionnet.pipeline import WEIGHTS


def main(overrides: list[str]) -> None:
    torch.set_num_threads(2)
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["method=[fusion_probabilistic]", *overrides], return_hydra_config=False)
        dm = instantiate(cfg.data.datamodule)
        dm.prepare_data()
        method = next(m for m in build_methods(cfg).values() if isinstance(m, ProbabilisticFusion))
        models = fusion_model(cfg, dm, method, print)
    WEIGHTS.mkdir(parents=True, exist_ok=True)
    for name, model in models.items():
        model.info = {**model.info, "trained_on": f"scenarios {list(dm.train_scenarios)}, seed {cfg.data.train_seed}"}
        model.save(WEIGHTS / f"fusion_{name}.json")
        print(f"wrote {WEIGHTS / f'fusion_{name}.json'}")


if __name__ == "__main__":
    main(sys.argv[1:])
