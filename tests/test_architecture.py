"""The dependency order of docs/architecture.md, kept: every import of the package parsed, no module importing
one that imports it back, no package importing one above it."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "src" / "hykey_lit"
# docs/architecture.md's table; a package may import only packages of a lower layer (and itself)
LAYERS = {
    "errors": 0,
    "config_checks": 1, "atomic": 1, "spectra": 1, "configs": 1, "cli": 1, "progress": 1,
    "geometry": 2, "estimators": 2,
    "data": 3, "features": 3,
    "models": 4,
    "cpu_backend": 5, "synth": 5, "convert": 5, "losses": 5, "metrics": 5, "viz": 5,
    "checkpoints": 6,
    "detector": 7,
    "training": 8, "evaluation": 8,
    "onnx_export": 8,
    "sweep": 10,  # a sweep runs fits
    "commands": 11,  # each command parses, calls the library, prints
    "fit": 12, "evaluate": 12, "infer": 12, "export": 12, "track": 12,  # python -m hykey_lit.<command>
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports() -> dict[str, set[str]]:
    """module -> the hykey_lit modules it imports (at any depth of the file, lazily or not)."""
    graph: dict[str, set[str]] = defaultdict(set)
    for path in PACKAGE.rglob("*.py"):
        name = module_name(path)
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in _walk_outside_main_guard(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)] if node.level else []
                target = ".".join(base + ([node.module] if node.module else [])) if node.level else node.module
                if not target or not target.startswith("hykey_lit"):
                    continue
                if node.module is None:  # from .. import x: x is a module
                    graph[name] |= {f"{target}.{a.name}" for a in node.names}
                else:
                    graph[name].add(target)
            elif isinstance(node, ast.Import):
                graph[name] |= {a.name for a in node.names if a.name.startswith("hykey_lit")}
    return graph


def _walk_outside_main_guard(tree: ast.Module) -> list[ast.AST]:
    """Every node but those of an ``if __name__ == "__main__":`` block: a module's entry wiring (``python -m``
    runs its command) is no dependency of the module."""
    guard = [n for n in tree.body if isinstance(n, ast.If) and isinstance(n.test, ast.Compare)
             and isinstance(n.test.left, ast.Name) and n.test.left.id == "__name__"]
    skipped = {id(n) for g in guard for n in ast.walk(g)}
    return [n for n in ast.walk(tree) if id(n) not in skipped]


def top(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_no_package_imports_one_above_it() -> None:
    arrows = {(top(a), top(b)) for a, bs in imports().items() for b in bs if top(a) and top(b) and top(a) != top(b)}
    unknown = sorted({p for pair in arrows for p in pair if p not in LAYERS})
    assert not unknown, f"packages missing from the layer table: {unknown}"
    up = sorted((a, b) for a, b in arrows if LAYERS[b] >= LAYERS[a])
    assert not up, f"imports that go up or sideways: {up}"
    assert ("models", "cpu_backend") not in arrows and ("data", "synth") not in arrows


def test_no_module_imports_one_that_imports_it_back() -> None:
    graph = imports()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    # the package root is the composition root: it imports everything, and a module importing ``hykey_lit``
    # itself would close a circle through it
    assert not cycles, f"import circles: {cycles}"


def test_the_checker_sees_an_arrow_up() -> None:
    graph = imports()
    assert "hykey_lit.data.formats.bands" in graph["hykey_lit.models.spectral_input"]  # a real, allowed arrow is found
    assert "hykey_lit.models.kernels" in graph["hykey_lit.cpu_backend"]  # the registration, downwards
    assert LAYERS["models"] > LAYERS["data"] and LAYERS["cpu_backend"] > LAYERS["models"]


def test_the_models_band_count_is_the_cameras_and_import_hykey_lit_stays_light() -> None:
    import subprocess
    import sys

    from hykey_lit.data.formats.bands import N_BANDS
    from hykey_lit.models.masking import CUBE_BANDS

    assert CUBE_BANDS == N_BANDS
    # the public entry points (HyKeyNet, load_detector) import neither Lightning nor the generator
    probe = "import sys, hykey_lit; print(sorted(m for m in ('lightning', 'hykey_lit.synth') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stdout + done.stderr


def test_commands_import_the_library_never_each_other() -> None:
    graph = imports()
    commands = {m for m in graph if m.startswith("hykey_lit.commands.")}
    assert {f"hykey_lit.commands.{c}" for c in ("fit", "evaluate", "infer", "track", "export", "convert", "sweep",
                                                 "synth", "band_stats")} <= commands
    crossing = sorted((a, b) for a in commands for b in graph[a] if b.startswith("hykey_lit.commands"))
    assert not crossing, f"commands importing commands: {crossing}"
    library = {m for m in graph if not m.startswith("hykey_lit.commands") and top(m) not in ENTRY_POINTS}
    up = sorted((a, b) for a in library for b in graph[a] if b.startswith("hykey_lit.commands"))
    assert not up, f"library modules importing a command: {up}"


ENTRY_POINTS = {"fit", "evaluate", "infer", "export", "track"}  # python -m hykey_lit.<command>: re-exports only


def test_no_system_exit_outside_the_commands() -> None:
    """The library raises typed refusals; only a command (argparse's own exits aside) and the boundary exit."""
    raising = []
    for path in PACKAGE.rglob("*.py"):
        name = module_name(path)
        if name.startswith("hykey_lit.commands") or name == "hykey_lit.cli":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                called = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(called, ast.Name) and called.id == "SystemExit":
                    raising.append(f"{name}:{node.lineno}")
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "exit" \
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "sys":
                raising.append(f"{name}:{node.lineno} (sys.exit)")
    assert not raising, f"SystemExit raised outside the commands: {raising}"


def test_the_fit_command_is_thin_and_every_command_is_a_console_script() -> None:
    import tomllib

    assert len((PACKAGE / "commands" / "fit.py").read_text().splitlines()) < 80
    scripts = tomllib.loads((PACKAGE.parent.parent / "pyproject.toml").read_text())["project"]["scripts"]
    for command in ("fit", "evaluate", "infer", "track", "export", "convert", "sweep", "synth", "band_stats"):
        assert f"hykey_lit.commands.{command}:cli" in scripts.values(), command


def test_the_layer_table_of_the_docs_is_the_checked_one() -> None:
    import re

    doc = (PACKAGE.parent.parent / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\| (\d+) \| ([^|]+) \|", doc, re.M)
    documented = {name.strip("` "): int(layer) for layer, names in rows for name in names.split(",")}
    assert documented == LAYERS


def test_metric_names_are_defined_once() -> None:
    """``evaluate``'s columns, the sweeps' catalogue and the set of logged keys come from ``metrics/names.py``; no
    other module spells a metric's label."""
    from hykey_lit.evaluation.tables import TABLE_COLUMNS
    from hykey_lit.metrics.names import CATALOGUE, COMPARE, HEADLINE, logged_metrics
    from hykey_lit.sweep.spec import METRIC_CATALOGUE, logged_test_metrics

    assert [(m.key, m.label) for m in COMPARE] == TABLE_COLUMNS and set(HEADLINE) < set(COMPARE)
    assert {k: (v.key, v.scale) for k, v in METRIC_CATALOGUE.items()} == \
        {k: (m.logged("test"), m.scale) for k, m in CATALOGUE.items()}
    assert logged_test_metrics() == logged_metrics("test") >= {m.logged("test") for m in CATALOGUE.values()}
    spelled = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py") if p.name != "names.py"
               and any(f'"{m.label}"' in p.read_text() for m in COMPARE)]
    assert not spelled, f"metric labels spelled outside metrics/names.py: {spelled}"


def test_tables_intervals_and_per_pair_files_are_each_written_once() -> None:
    """The table renderer (its marks), the bootstrap and the reading of per-pair files live in one module each;
    ``evaluate``, ``fit`` and the sweeps import them from there."""
    owners = {"<u>{": "metrics/table.py", r"\underline": "metrics/table.py",
              "[:, :, None], pairs[:, None, :]]": "metrics/intervals.py", "csv.DictReader": None}
    found: dict[str, list[str]] = {k: [] for k in owners}
    for path in PACKAGE.rglob("*.py"):
        text = path.read_text()
        for needle in owners:
            if needle in text:
                found[needle].append(str(path.relative_to(PACKAGE)))
    for needle, owner in owners.items():
        if owner is not None:
            assert found[needle] == [owner], (needle, found[needle])
    readers = [p for p in found["csv.DictReader"] if "test_pairs" in (PACKAGE / p).read_text()
               or "planar.csv" in (PACKAGE / p).read_text()]
    assert readers == ["metrics/pair_files.py"], readers
    graph = imports()
    for user in ("hykey_lit.evaluation.tables", "hykey_lit.sweep.report", "hykey_lit.training.test_table"):
        assert "hykey_lit.metrics.table" in graph[user], user
    for user in ("hykey_lit.evaluation.compare", "hykey_lit.sweep.intervals"):
        assert "hykey_lit.metrics.pair_files" in graph[user], user
