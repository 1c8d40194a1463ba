"""The scenario, road and ablation tasks are objects built with their settings from
``configs/task/*.yaml`` and checked when built (before any scene is rendered or detector trained);
a task runs on :class:`fusionnet.eval.parts.EvalParts`, never on the configuration."""

import inspect

import pytest
from hydra import compose, initialize_config_dir

from fusionnet.cli.evaluate import build_task
from fusionnet.config import CONFIG_DIR
from fusionnet.eval.holdout import HoldoutEvaluation
from fusionnet.eval.tasks import RoadTransferEvaluation, ScenarioEvaluation
from fusionnet.eval.tasks.ablation import KernelAblation


def _task(*overrides):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return build_task(compose("eval", overrides=list(overrides)))


def test_scenario_task_carries_its_settings():
    t = _task("data=scenario3", "data.test_seed=7", "eval.regions=[image,blind_spot]", "eval.figures=false")
    assert isinstance(t, ScenarioEvaluation)
    assert (t.scenarios, t.test_seed, t.regions, t.figures.enabled, t.cache_densified) == (
        [3], 7, ["image", "blind_spot"], False, ["cp", "dct", "gp"]
    )  # fmt: skip
    assert t.figures.methods[0] == "depth" and t.figures.densifier is None


@pytest.mark.parametrize(
    "override, msg",
    [
        ("data.scenarios=[7]", r"data.scenarios\[0\]"),
        ("data.scenarios=[]", "data.scenarios is empty"),
        ("data.test_seed=-1", "data.test_seed"),
        ("eval.regions=[image,sky]", r"eval.regions: unknown \['sky'\]"),
        ("eval.max_depth=0", "eval.max_depth"),
        ("eval.motion_scenario=9", "eval.motion_scenario"),
        ("eval.figures=1", "eval.figures must be true or false"),
        ("eval.motion=yes", "eval.motion must be true or false"),
        ("eval.figure_methods=depth", "eval.figure_methods must be a list"),
        ("+data.task.colour=red", "ScenarioEvaluation.*colour"),
    ],
)
def test_scenario_task_bad_settings_fail_when_built(override, msg):
    with pytest.raises(ValueError, match=msg):
        _task(override)


def test_road_and_ablation_tasks_replace_the_scenario_task():
    road = _task("data=kitti_road")
    assert isinstance(road, RoadTransferEvaluation) and len(road.frames) == 3 and road.name == "kitti_road"
    ab = _task("experiment=kernel_ablation", "ablation.kernels=[spatial]", "ablation.means=[constant]")
    assert isinstance(ab, KernelAblation) and list(ab.variants) == [
        "spatial/constant/linear/gaussian", "spatial/constant/linear/student_t",
        "spatial/constant/log/gaussian", "spatial/constant/log/student_t",
    ]  # fmt: skip
    with pytest.raises(ValueError, match="ablation.kernels is empty"):
        _task("experiment=kernel_ablation", "ablation.kernels=[]")
    with pytest.raises(ValueError, match="road_frames is empty"):
        _task("data=kitti_road", "data.road_frames=[]")


@pytest.mark.parametrize("task", [ScenarioEvaluation, HoldoutEvaluation, RoadTransferEvaluation, KernelAblation])
def test_no_task_receives_the_configuration(task):
    assert list(inspect.signature(task.run).parameters) == ["self", "parts", "out_dir", "log"]
    src = inspect.getsource(inspect.getmodule(task))
    assert "DictConfig" not in src and "cfg." not in src


def test_a_hand_built_parts_without_what_the_task_needs_is_a_clear_error(tmp_path):
    from fusionnet.eval.parts import EvalParts
    from fusionnet.eval.tasks.common import Log

    task = _task("data=kitti_object", "paths.data_dir=/nonexistent")
    with pytest.raises(ValueError, match=r"needs EvalParts.source"):
        task.run(EvalParts(), tmp_path, Log())


def test_bad_sources_and_road_frames_are_the_constructors_message():
    from fusionnet.cli.evaluate import parts_from_config

    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["data=kitti_object", "data.rings.method=bogus"])
    with pytest.raises(ValueError, match=r"^data.rings.method must be one of"):
        parts_from_config(cfg).need("source")()
    with pytest.raises(ValueError, match=r"road_frames\[0\] must be"):
        _task("data=kitti_road", "data.road_frames=[um_000000.png]")
