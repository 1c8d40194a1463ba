"""fusionnet: LiDAR + wide-angle camera fusion with uncertainty (De Silva et al., Sensors 2018).

Subpackages follow the data flow ``data -> densify / features -> fsd / ogm -> pipeline -> eval ->
cli`` (``geometry``, ``metrics``, ``config`` below them all; ``tests/test_architecture.py`` checks
it); ``data`` holds the readers and the scenario simulator. ``fusionnet.Pipeline`` runs every step
on one frame (imported on first use, so the command-line tools start fast).
"""

__version__ = "0.2.0"
__all__ = ["Pipeline", "PipelineOutput", "__version__"]


def __getattr__(name: str):
    if name in ("Pipeline", "PipelineOutput"):
        from fusionnet import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'fusionnet' has no attribute {name!r}")
