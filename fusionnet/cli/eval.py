"""``fusionnet-eval``: the evaluation task of the chosen data config (default: every method on the six
scenarios, paper Table 1 and more); writes ``results.json``, ``results.md`` and ``figures/``."""

from __future__ import annotations

from fusionnet.cli.hydra_command import hydra_command


def job(cfg, out_dir: str):
    from fusionnet.cli.evaluate import evaluate

    return evaluate(cfg, out_dir)


main = hydra_command("fusionnet-eval", "eval", job, lightning_banners=False, remove_unfinished=True)

if __name__ == "__main__":
    main()
