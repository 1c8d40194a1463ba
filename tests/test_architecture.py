"""The package's shape, checked: one-way imports between layers, size limits, no hidden imports."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "fusionnet"

# Data flows one way: a module may import its own layer or lower ones only.
LAYERS = {
    "config": 0,
    "threads": 0,
    "geometry": 0,
    "metrics": 0,
    "data": 1,
    "densify": 2,
    "features": 2,
    "fsd": 3,
    "ogm": 3,
    "viz": 4,
    "train": 5,
    "pipeline": 5,
    "eval": 6,
    "cli": 7,
}
MODULES = sorted(p for p in PKG.rglob("*.py"))
LAZY_ENTRY_POINTS = {"main", "run", "view", "app", "job"}


def _part(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if parts[0] == "fusionnet" and len(parts) > 1 else None


def _imports(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node, node.module
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node, a.name


def _layer_of(path: Path) -> tuple[str, int]:
    rel = path.relative_to(PKG)
    part = rel.parts[0].removesuffix(".py")
    return part, LAYERS.get(part, -1)


def test_every_subpackage_has_a_layer():
    parts = {_layer_of(p)[0] for p in MODULES} - {"__init__"}
    assert parts <= set(LAYERS), parts - set(LAYERS)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_no_lower_layer_imports_a_higher_one(path):
    part, layer = _layer_of(path)
    if part == "__init__":
        return
    bad = []
    for _, mod in _imports(ast.parse(path.read_text())):
        other = _part(mod)
        if other in LAYERS and LAYERS[other] > layer:
            bad.append(mod)
    assert not bad, f"{part} (layer {layer}) imports higher layers: {bad}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_size_limits_and_no_hidden_package_imports(path):
    src = path.read_text()
    assert len(src.splitlines()) <= 400, "module over 400 lines"
    tree = ast.parse(src)
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            assert n <= 80, f"{node.name} is {n} lines (limit 80)"
            inner = [m for sub, m in _imports(node) if _part(m)]
            if path.parent.name == "cli" and node.name in LAZY_ENTRY_POINTS:
                continue  # argparse entry points import the package after parsing: --help in well under 2 s
            assert not inner, f"{node.name} imports {inner} inside the function: import at the top"


CONFIG_READERS = {"config.py", "eval/run.py", "eval/parts.py", "train/detectors.py", "train/heads.py",
                  "train/svm.py"}  # fmt: skip
"""Below the CLI only these modules take the composed configuration: the evaluation's assembly
(``eval/run.py``, ``eval/parts.py``), training (built at the top, as lightning-hydra-template does)
and the config helpers. Tasks, methods and everything else get objects."""


def test_only_the_assembly_modules_receive_the_configuration():
    readers = sorted(
        str(p.relative_to(PKG)) for p in MODULES if p.parent.name != "cli" and "DictConfig" in p.read_text()
    )
    assert set(readers) <= CONFIG_READERS, set(readers) - CONFIG_READERS


COMPOSERS = {"train/detectors.py", "train/heads.py", "eval/parts.py"}
"""Below the CLI only ``config.py`` imports Hydra's compose API, and only the assembly modules call its
``compose_option`` (tasks and methods receive built objects, or ask ``EvalParts.densifier``)."""


def _names_imported(tree) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


def test_only_the_assembly_composes_configs():
    for path in MODULES:
        rel = str(path.relative_to(PKG))
        if path.parent.name == "cli":
            continue
        names = _names_imported(ast.parse(path.read_text()))
        hydra_compose = {n for n in names if n in ("hydra.compose", "hydra.initialize", "hydra.initialize_config_dir")}
        assert not hydra_compose or rel == "config.py", (rel, hydra_compose)
        if "fusionnet.config.compose_option" in names:
            assert rel in COMPOSERS, f"{rel} composes a config by name: take the built object (or EvalParts.densifier)"
