"""Every numeric setting of every shipped densifier and free-space method config: NaN or a negative
value is refused where the object is built, the message naming the setting (never a hang, never a
NaN result later)."""

import math

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from omegaconf import OmegaConf

from fusionnet.config import CONFIG_DIR, group_options

ALLOWED_NEGATIVE = {"l_free", "seed", "label_free"}  # settings whose meaning is a signed number


def _leaves(node, path=""):
    for k, v in node.items():
        p = f"{path}.{k}" if path else str(k)
        if OmegaConf.is_dict(v):
            yield from _leaves(v, p)
        elif isinstance(v, int | float) and not isinstance(v, bool):
            yield p


def _cases():
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        for name in group_options("densifier"):
            node = compose("eval", overrides=[f"densifier={name}"]).densifier
            for leaf in _leaves(node):
                yield f"densifier/{name}", node, leaf
        cfg = compose("eval", overrides=[f"method=[{','.join(group_options('method'))}]"])
        for name in group_options("method"):
            for key, node in cfg.method.items():
                if key == name or (name == "heads" and key.startswith("head")):
                    OmegaConf.resolve(node)
                    for leaf in _leaves(node):
                        yield f"method/{name}", node, leaf


CASES = list(_cases())


@pytest.mark.parametrize("where, node, leaf", CASES, ids=[f"{w}:{leaf}" for w, _, leaf in CASES])
def test_out_of_range_numbers_are_refused_naming_the_setting(where, node, leaf):
    values = [math.nan] + ([] if leaf.split(".")[-1] in ALLOWED_NEGATIVE else [-1.0])
    for value in values:
        c = node.copy()
        OmegaConf.update(c, leaf, value)
        with pytest.raises(Exception) as e:
            instantiate(c)
        msg = str(e.value)
        assert leaf.split(".")[-1] in msg and "must" in msg, f"{where}: {leaf}={value}: {msg[-300:]}"


@pytest.mark.parametrize("value", [np.ones(2), torch.ones(3), np.array(1 + 2j), np.bool_(True), "1.0", None, [1.0]])
def test_a_setting_that_is_no_single_number_is_one_clear_error(value):
    """``fusionnet.checks.check_number`` on an array of several values, a complex or bool numpy
    scalar, a string, None or a list: a ValueError naming the setting (an array raised numpy's
    'can only convert an array of size 1 to a Python scalar', a tensor torch's RuntimeError)."""
    from fusionnet.checks import check_number

    with pytest.raises(ValueError, match=r"^width must be a number > 0, got "):
        check_number("width", value, 0, above=True)
    assert check_number("width", np.float32(2.5), 0, above=True) == 2.5
    assert check_number("width", torch.tensor(3), 0, integer=True) == 3
