"""fusionnet: LiDAR + wide-angle camera fusion with uncertainty (De Silva et al., Sensors 2018).

Subpackages follow the data flow ``data -> densify / features -> fsd / ogm -> pipeline -> eval ->
cli`` (``geometry``, ``metrics``, ``config`` below them all; ``tests/test_architecture.py`` checks
it); ``data`` holds the readers and the scenario simulator. ``fusionnet.Pipeline`` runs every step
on one frame (imported on first use, so the command-line tools start fast).
"""

from typing import TYPE_CHECKING

from fusionnet.lazy import lazy_names

if TYPE_CHECKING:
    from fusionnet.pipeline import Pipeline, PipelineOutput

__version__ = "0.2.0"
__all__ = ["Pipeline", "PipelineOutput", "__version__"]
__getattr__ = lazy_names(__name__, dict.fromkeys(("Pipeline", "PipelineOutput"), "fusionnet.pipeline"))
