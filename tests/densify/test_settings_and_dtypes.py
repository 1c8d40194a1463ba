"""Every numeric densifier setting is range-checked where the object is built (the message names
the setting), and half-precision or empty inputs are handled the documented way."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from fusionnet.densify import (
    ColorizationDensifier,
    CPDensifier,
    DCTDensifier,
    GPDensifier,
    GuidedDensifier,
    JointBilateralDensifier,
    MorphologicalDensifier,
    NearestDensifier,
    SpatialGreyKernel,
    StudentTLikelihood,
    VarianceFactors,
)
from fusionnet.densify.gp_terms import GP_SETTINGS
from fusionnet.densify.patches import chunk_spans

ALL = (GPDensifier, CPDensifier, DCTDensifier, GuidedDensifier, MorphologicalDensifier, NearestDensifier,
       ColorizationDensifier, JointBilateralDensifier)  # fmt: skip


def _bad_values(low, high, integer, above):
    yield math.nan
    yield math.inf
    yield "1"
    yield True
    if low is not None:
        yield low if above else low - 1
    if high is not None:
        yield high + 1
    if integer:
        yield 2.5


@pytest.mark.parametrize("name", sorted(GP_SETTINGS))
def test_every_gp_setting_is_range_checked(name):
    low, high, integer, above, _ = GP_SETTINGS[name]
    for value in _bad_values(low, high, integer, above):
        with pytest.raises(ValueError, match=rf"^{name} must be"):
            GPDensifier(**{name: value})


PART_SETTINGS = {  # setting of a GP part -> (part, (low, high, integer, low excluded))
    "noise_std": (StudentTLikelihood, (0, 1e3, False, True)),
    "noise_floor": (StudentTLikelihood, (0, 1e3, False, True)),
    "nu": (StudentTLikelihood, (0, 1e6, False, True)),
    "irls_iters": (StudentTLikelihood, (0, 100, True, False)),
    "scale": (VarianceFactors, (0, 1e6, False, True)),
    "spread": (VarianceFactors, (0, 1e6, False, False)),
    "prior_scale": (VarianceFactors, (0, 1e6, False, True)),
}


def _gp_with(name, value) -> GPDensifier:
    """A GP with one setting, of the GP itself or of its likelihood / variance factors."""
    kwargs = {name: value}
    if name == "noise_floor" and isinstance(value, int | float) and math.isfinite(value) and value > 0:
        kwargs["noise_std"] = min(max(0.05, 2 * float(value)), 1e3)
    if name not in PART_SETTINGS:
        return GPDensifier(**kwargs)
    part = PART_SETTINGS[name][0]
    return GPDensifier(**{"likelihood" if part is StudentTLikelihood else "variance_factors": part(**kwargs)})


@pytest.mark.parametrize("name", sorted(PART_SETTINGS))
def test_every_setting_of_the_gp_parts_is_range_checked(name):
    for value in _bad_values(*PART_SETTINGS[name][1]):
        with pytest.raises(ValueError, match=rf"^{name} must be"):
            _gp_with(name, value)


def test_chunk_size_zero_does_not_hang():
    with pytest.raises(ValueError, match="chunk_size must be an integer >= 1"):
        chunk_spans([3, 4, 5], 0)
    with pytest.raises(ValueError, match="chunk_size must be an integer >= 1, got -1"):
        GPDensifier(chunk_size=-1)


@pytest.mark.parametrize("kw", [{"k_p": math.nan}, {"k_i": -1.0}, {"outputscale": math.inf}, {"k_p_rows": 0.0}])
def test_kernel_widths_must_be_finite_and_positive(kw):
    with pytest.raises(ValueError, match=f"{next(iter(kw))} must be a number > 0"):
        SpatialGreyKernel(**kw)


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_precision_is_computed_in_float32(cls, dtype):
    torch.manual_seed(0)
    grey = torch.rand(1, 1, 32, 48)
    sparse = torch.zeros(1, 1, 32, 48)
    sparse[..., ::4, ::4] = 5.0 + torch.rand(1, 1, 8, 12)
    ref = cls()(grey, sparse)
    out = cls()(grey.to(dtype), sparse.to(dtype))
    for r, o in zip(ref, out, strict=True):
        if r is None:
            assert o is None
            continue
        assert o.dtype == dtype and torch.isfinite(o.float()).all()
    # the half result is the float32 result of the rounded inputs, rounded once
    exact = cls()(grey.to(dtype).float(), sparse.to(dtype).float())[0].to(dtype)
    assert torch.equal(out[0], exact)


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
@pytest.mark.parametrize("shape", [(1, 1, 0, 5), (1, 1, 4, 0), (0, 1, 4, 4)])
def test_empty_images_are_refused(cls, shape):
    with pytest.raises(ValueError, match="empty"):
        cls()(torch.zeros(shape), torch.zeros(shape))


def test_depths_beyond_any_sensor_are_refused():
    grey, sparse = torch.rand(1, 1, 16, 16), torch.zeros(1, 1, 16, 16)
    sparse[..., ::4, ::4] = 3e38
    with pytest.raises(ValueError, match="16 pixels beyond 100000 m"):
        GPDensifier()(grey, sparse)


number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(-(10**6), 10**6),
    st.sampled_from([0, 1, 2, 0.5, 1e-12, 1e12, -1]),
)


@settings(max_examples=300, deadline=None)
@given(
    name=st.sampled_from(sorted(GP_SETTINGS) + sorted(PART_SETTINGS)),
    value=number,
    dtype=st.sampled_from(["float32", "float64", "float16", "bfloat16"]),
)
def test_any_gp_setting_builds_a_finite_gp_or_names_itself(name, value, dtype):
    """Any number for any setting: a GP whose output on a small frame is finite, or a ValueError
    naming the setting. Never a hang, a crash deep in torch or a NaN."""
    if name in ("patch_size", "context") and isinstance(value, int | float) and math.isfinite(value) and value > 32:
        value = 32 if float(value).is_integer() else value  # big windows: same checks, less work
    try:
        gp = _gp_with(name, value)
    except ValueError as e:
        assert str(e).startswith(name) or str(e).startswith("noise_std"), e
        return
    g = torch.Generator().manual_seed(0)
    grey = torch.rand(1, 1, 24, 24, generator=g).to(getattr(torch, dtype))
    sparse = torch.zeros(1, 1, 24, 24)
    sparse[..., ::3, ::3] = 2 + torch.rand(1, 1, 8, 8, generator=g)
    depth, var = gp(grey, sparse.to(grey.dtype))
    assert depth.dtype == grey.dtype and torch.isfinite(depth.float()).all() and torch.isfinite(var.float()).all()
