"""The package's shape, checked: one-way imports between layers, size limits, no hidden imports."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "fusionnet"

# Data flows one way: a module may import its own layer or lower ones only.
LAYERS = {
    "checks": 0,
    "interrupt": 0,
    "lazy": 0,
    "config": 0,
    "threads": 0,
    "progress": 0,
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
    "rig": 5,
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


BELOW_CLI = [p for p in MODULES if "cli" not in p.relative_to(PKG).parts]


def test_nothing_below_the_cli_receives_the_configuration():
    """The composed configuration stops at the commands (``fusionnet/cli/``: the entry points and
    their assembly, :mod:`fusionnet.cli.evaluate` and :mod:`fusionnet.cli.training`): tasks, methods,
    densifiers and everything else receive objects. No module below names ``DictConfig``."""
    readers = sorted(str(p.relative_to(PKG)) for p in BELOW_CLI if "DictConfig" in p.read_text())
    assert not readers, readers


def _names_imported(tree) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


def test_nothing_below_the_cli_composes_configs():
    """Hydra's compose API (and composing an option by name) is the commands' alone
    (:mod:`fusionnet.cli.compose`)."""
    for path in BELOW_CLI:
        rel = str(path.relative_to(PKG))
        names = _names_imported(ast.parse(path.read_text()))
        hydra = {n for n in names if n in ("hydra.compose", "hydra.initialize", "hydra.initialize_config_dir")}
        hydra |= {n for n in names if n.startswith("hydra.core.hydra_config") or n.startswith("fusionnet.cli")}
        assert not hydra, (rel, hydra)


def test_one_online_step():
    """Only :class:`fusionnet.fsd.step.OnlineStep` (and the state it drives) steps the memory and the
    image detector: no other module or script feeds a memory, teaches a detector or steps the
    online state itself (what is fitted, measured and run on a robot is one computation)."""
    own = {PKG / "fsd" / "online.py", PKG / "fsd" / "step.py"}
    calls = ("memory.add(", "detector.learn(", "online.step(", ".image_memory.add(")
    files = [*PKG.rglob("*.py"), *(PKG.parent / "scripts").glob("*.py")]
    found = [(str(p.relative_to(PKG.parent)), c) for p in files if p not in own for c in calls if c in p.read_text()]
    assert not found, found


MAX_PARAMETERS = 10
OVER_THE_LIMIT: dict[tuple[str, str], int] = {}  # the debt (none left): it may shrink, never grow


def _parameter_counts():
    """(file, qualified name) -> parameters (self / cls not counted) of every function below cli/."""
    counts = {}
    for path in MODULES:
        rel = path.relative_to(PKG).as_posix()
        if rel.startswith("cli/"):
            continue

        def visit(node, rel, prefix=""):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.ClassDef):
                    visit(child, rel, f"{prefix}{child.name}.")
                elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                    a = child.args
                    names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs) if x.arg not in ("self", "cls")]
                    counts[(rel, f"{prefix}{child.name}")] = len(names)
                    visit(child, rel, f"{prefix}{child.name}.")

        visit(ast.parse(path.read_text()), rel)
    return counts


def test_no_function_below_the_cli_takes_more_than_ten_parameters():
    counts = _parameter_counts()
    over = {k: n for k, n in counts.items() if n > MAX_PARAMETERS}
    new = {k: n for k, n in over.items() if n > OVER_THE_LIMIT.get(k, MAX_PARAMETERS)}
    assert not new, f"more than {MAX_PARAMETERS} parameters (group them into a settings object): {new}"
    paid = [k for k in OVER_THE_LIMIT if counts.get(k, 0) <= MAX_PARAMETERS]
    assert not paid, f"within the limit now: remove from OVER_THE_LIMIT {paid}"


def test_the_checks_module_imports_neither_omegaconf_nor_torch():
    """``fusionnet.checks`` is what every constructor uses: importing it pulls in no configuration
    library (nor torch), so a class below the CLI can check its settings without them."""
    import subprocess
    import sys

    code = "import sys, fusionnet.checks; print(sorted(m for m in ('omegaconf', 'torch', 'hydra') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_the_live_path_imports_no_training_framework():
    """``fusionnet.Pipeline`` (a robot's process) and the packages it reads do not import Lightning
    or torchmetrics (~3 s at start-up); the learned head and the data module are still reachable by
    their package names, imported when first named."""
    import subprocess
    import sys

    code = (
        "import sys; from fusionnet import Pipeline; import fusionnet.fsd, fusionnet.data, fusionnet.ogm; "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'lightning', 'torchmetrics'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
    code = "from fusionnet.fsd import FSDModule; from fusionnet.data import ScenarioScenes; print(FSDModule.__module__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "fusionnet.fsd.head", out.stdout
    import fusionnet.fsd

    with pytest.raises(AttributeError, match="no attribute 'FSDModel'"):
        fusionnet.fsd.FSDModel  # noqa: B018
