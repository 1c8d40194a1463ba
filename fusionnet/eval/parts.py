"""What an evaluation task works with (:class:`EvalParts`), handed to its ``run`` by the command's
assembly (:func:`fusionnet.cli.evaluate.parts_from_config`) or built by hand in a script or a test:
the tasks receive it and their own settings, never ``cfg``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from fusionnet.train.detectors import Detectors


@dataclass
class EvalParts:
    """What an evaluation task works with, built from the configuration by :func:`parts_from_config`
    (or by hand, in a script or a test). Every member that costs something is a function called when
    the task needs it: a task that scores no learned method never trains one.

    Attributes:
        densifiers: the evaluated densifiers, name -> module.
        densifier_chosen: one densifier was chosen (``densifier=<name>``), not the ``densifiers`` list.
        densifier: ``densifier(name, overrides=())``: any densifier by name (a shipped option, with
            Hydra overrides such as ``densifier/mean=plane``; a user config or a YAML path).
        methods: the free-space methods, name -> object.
        detectors: ``detectors(log, head_inputs=None)``: the trained SVM and heads (loaded or trained;
            ``head_inputs`` replaces the configured head ablation, e.g. ``[["grey"]]``).
        head_densifier: the densifier whose output the learned heads take.
        scenes: the built-in scenarios' renderings (:class:`fusionnet.data.ScenarioScenes`).
        fusion: ``fusion(scenes, method, log)``: the probabilistic fusion's fitted models.
        source: the data config's frame source (:mod:`fusionnet.data.sources`).
        dataset_frames: ``dataset_frames(name, per_scenario)``: frames and hold-out protocol of a data
            option (``scenarios``: that many test frames per scenario).
        config: the run's configuration as plain data (written beside the results).
    """

    densifiers: Callable[[], dict] = dict
    densifier_chosen: bool = False
    densifier: Callable[..., Any] | None = None
    methods: Callable[[], dict] = dict
    detectors: Callable[..., Detectors] = lambda log, head_inputs=None: Detectors()
    head_densifier: Callable[[], Any] | None = None
    scenes: Callable[[], Any] | None = None
    fusion: Callable[..., dict] | None = None
    source: Callable[[], Any] | None = None
    dataset_frames: Callable[[str, int], tuple[list, Any]] | None = None
    config: dict = field(default_factory=dict)

    def need(self, name: str) -> Callable:
        """The member ``name``, or a ValueError saying this task needs it (a hand-built parts)."""
        value = getattr(self, name)
        if value is None:
            raise ValueError(f"this task needs EvalParts.{name} (None here)")
        return value
