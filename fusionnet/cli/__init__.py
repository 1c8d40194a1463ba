"""Entry points (``[project.scripts]`` in pyproject.toml): thin ``main()`` functions over plain
functions that tests call directly.

``fusionnet-eval`` -> :mod:`fusionnet.cli.eval`, ``fusionnet-train`` -> :mod:`fusionnet.cli.train`,
``fusionnet-simulate`` -> :mod:`fusionnet.cli.simulate`, ``fusionnet-import`` ->
:mod:`fusionnet.cli.importer`, ``fusionnet-project`` -> :mod:`fusionnet.cli.project`.
"""
