"""Entry points (``[project.scripts]`` in pyproject.toml): thin ``main()`` functions that parse the
command line before importing torch (``--help`` and a bad argument in well under a second), over
plain functions that tests call directly.

``fusionnet-eval`` -> :mod:`fusionnet.cli.eval`, ``fusionnet-train`` -> :mod:`fusionnet.cli.train`,
``fusionnet-simulate`` -> :mod:`fusionnet.cli.simulate` (work: :mod:`~fusionnet.cli.simulate_scenes`),
``fusionnet-densify`` -> :mod:`fusionnet.cli.densify` (work: :mod:`~fusionnet.cli.densify_dataset`),
``fusionnet-fit`` -> :mod:`fusionnet.cli.fit` (work: :mod:`fusionnet.eval.holdout.fit`),
``fusionnet-import`` -> :mod:`fusionnet.cli.importer`, ``fusionnet-calib`` -> :mod:`fusionnet.cli.calib`,
``fusionnet-run`` -> :mod:`fusionnet.cli.run`, ``fusionnet-view`` -> :mod:`fusionnet.cli.view`,
``fusionnet-report`` -> :mod:`fusionnet.cli.report`, ``fusionnet-project`` -> :mod:`fusionnet.cli.project`.
The console scripts go through :mod:`fusionnet.cli.entry` (Ctrl-C at any moment: one line, exit 130).
Errors: :mod:`fusionnet.cli.errors`; Lightning's tips silenced: :mod:`fusionnet.cli.quiet`.
"""
