"""``fusionnet-train``: train the learned free-space head on the scenarios (Hydra + Lightning).

Examples: ``fusionnet-train``, ``fusionnet-train experiment=head_depth_only``, ``fusionnet-train
trainer=ddp``, ``fusionnet-train ckpt_path=<run>/checkpoints/last.ckpt`` (resume).
"""

from __future__ import annotations

from fusionnet.cli.hydra_command import hydra_command


def job(cfg, out_dir: str):
    from fusionnet.cli.training import train

    return train(cfg, out_dir)


main = hydra_command("fusionnet-train", "train", job, lightning_banners=True, remove_unfinished=True)

if __name__ == "__main__":
    main()
