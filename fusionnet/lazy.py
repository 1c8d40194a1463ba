"""A package's names imported from their modules when first used (PEP 562 ``__getattr__``), so that
importing the package does not import what those modules need (torch for ``fusionnet.Pipeline``,
Lightning for the learned head and the data module): in the package's ``__init__``,
``__getattr__ = lazy_names(__name__, {"Pipeline": "fusionnet.pipeline"})`` (with the same names
imported under ``TYPE_CHECKING`` for the type checker)."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_names(package: str, names: dict[str, str]) -> Callable[[str], object]:
    """The ``__getattr__`` of ``package``: ``names`` maps each lazy name to the module it lives in;
    any other name is the usual ``AttributeError``.

    Example:
        >>> getattr_ = lazy_names("pkg", {"sqrt": "math"})
        >>> getattr_("sqrt")(4.0)
        2.0
    """

    def __getattr__(name: str):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(module), name)

    return __getattr__
