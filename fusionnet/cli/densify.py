"""``fusionnet-densify``: densify a whole dataset into ``<out>/<frame>.npz`` (float32 ``depth`` and
``variance``, image shape; ``variance`` is NaN for methods without one) through Lightning's
``predict``, so ``trainer.devices=N`` / ``trainer.num_nodes=M`` spread the frames over processes,
GPUs and machines. Each file records what wrote it (``densifier``: a hash of the densifier's
resolved config and the fusionnet version; ``input``: a hash of the frame's grey image and sparse
depth). Resumable: a frame whose file was written by the same densifier from the same input is
skipped; one written by another densifier or from other input is recomputed. Each file is written to
a temporary name and renamed into place, so an interrupted run never leaves a partial file."""

from __future__ import annotations

from fusionnet.cli.hydra_command import hydra_command


def job(cfg, out_dir: str):
    from fusionnet.cli.densify_dataset import densify_dataset

    return densify_dataset(cfg)


main = hydra_command("fusionnet-densify", "densify", job)

if __name__ == "__main__":
    main()
