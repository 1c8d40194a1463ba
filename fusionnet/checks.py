"""The checks every constructor runs on its settings, in one module that imports neither omegaconf
nor torch: :func:`check_number` (a finite number in a range), :func:`check_flag` (true or false) and
:func:`settings_of` (a frozen settings dataclass from a mapping, unknown keys named) and
:func:`updated` (one with some fields replaced)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping


def check_flag(name: str, value) -> bool:
    """``value`` if it is a bool, else a ``ValueError`` naming the setting (a YAML ``"no"`` or ``1`` is
    not taken for a flag).

    Example:
        >>> check_flag("selfsup.refine", "yes")
        Traceback (most recent call last):
        ...
        ValueError: selfsup.refine must be true or false, got 'yes'
    """
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return value


def settings_of(cls, settings, what: str, moved: dict[str, str] | None = None):
    """A frozen settings dataclass ``cls`` from ``settings``: an instance (returned as it is), a mapping
    of some of its fields (a YAML node; the others take their defaults) or None (the defaults); an
    unknown key is one ValueError that names it and the known ones (``what``: the settings' name); a
    key of ``moved`` (old name -> new name) is one ValueError that names the new one.

    Example:
        >>> from fusionnet.fsd.stream import StreamSettings
        >>> settings_of(StreamSettings, {"dark": 4}, "stream").dark
        4
    """
    if isinstance(settings, cls):
        return settings
    if settings is not None and not isinstance(settings, Mapping):
        raise ValueError(f"{what} must be a {cls.__name__} or a mapping of its fields, got {type(settings).__name__}")
    d = dict(settings or {})
    old = sorted(set(d) & set(moved or {}))
    if old:
        raise ValueError("; ".join(f"{what}.{k} is {what}.{(moved or {})[k]} now" for k in old))
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ValueError(f"unknown {what} setting(s) {unknown}; known: {known}")
    return cls(**d)


def updated(settings, fields):
    """A frozen settings object with some ``fields`` (a mapping; None or empty: none) replaced, built
    again by its class's ``of`` (so an unknown or renamed key is named, and every field checked).

    Example:
        >>> from fusionnet.fsd.stream import StreamSettings
        >>> updated(StreamSettings(dark=4), {"bright": 200}).dark
        4
    """
    if not fields:
        return settings
    current = {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)}
    return type(settings).of({**current, **fields})


def check_number(
    name: str,
    value,
    low: float | None = None,
    high: float | None = None,
    integer: bool = False,
    above: bool = False,
    optional: bool = False,
):
    """``value`` as a finite number (an ``int`` with ``integer``) in ``[low, high]`` (``(low, high]``
    with ``above``), else a ``ValueError`` naming the setting; None passes when ``optional``.

    Example:
        >>> check_number("chunk_size", 0, low=1, integer=True)
        Traceback (most recent call last):
        ...
        ValueError: chunk_size must be an integer >= 1, got 0
    """
    if value is None and optional:
        return None
    kind = "an integer" if integer else "a number"
    bounds = []
    if low is not None:
        bounds.append(f"{'>' if above else '>='} {low:g}")
    if high is not None:
        bounds.append(f"<= {high:g}")
    want = f"{name} must be {kind}" + (f" {' and '.join(bounds)}" if bounds else "") + (" or null" if optional else "")
    if isinstance(value, bool):
        raise ValueError(f"{want}, got {value!r}")
    if not isinstance(value, int | float):
        try:  # numpy / torch scalars (an array of several values is no number)
            value = value.item()
        except (AttributeError, ValueError, RuntimeError, TypeError):
            raise ValueError(f"{want}, got {value!r:.60}") from None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{want}, got {value!r:.60}")
    if integer and (not float(value).is_integer() if isinstance(value, float) else False):
        raise ValueError(f"{want}, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{want}, got {value!r}")
    if (low is not None and (value <= low if above else value < low)) or (high is not None and value > high):
        raise ValueError(f"{want}, got {value!r}")
    return int(value) if integer else value
