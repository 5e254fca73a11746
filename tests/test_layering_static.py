"""DESIGN.md's layers, checked statically: every module imports jointscope modules only from
its own layer or below. The one exception is the containers' notebook methods (``plot``,
``_repr_html_``), which import the report layer lazily, as the reports issue asks."""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "jointscope"

#: Layer of each top-level module or package of jointscope, bottom first.
LAYERS = {
    "__init__": 0, "__main__": 7, "errors": 0, "config": 0, "files": 0,
    "signal": 1, "models": 1,
    "sim": 2, "recording": 2, "robot": 2, "plan": 2,
    "analysis": 3, "io": 3,
    "monitor": 4,
    "report": 5,
    "workflows": 6, "cli": 7,
    "server": 6,
}
LAZY_UPWARD_OK = {"plot", "_repr_html_"}


def _top(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "jointscope":
        return None
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(tree: ast.AST):
    """(imported jointscope module, enclosing function name or None) for every import."""
    def walk(node, func):
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) \
                else func
            if isinstance(child, ast.Import):
                for alias in child.names:
                    yield alias.name, func
            elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                yield child.module, func
            yield from walk(child, name)

    yield from walk(tree, None)


def test_every_module_imports_only_its_layer_or_below():
    files = sorted(SRC.rglob("*.py"))
    assert len(files) > 40
    bad = []
    for path in files:
        rel = path.relative_to(SRC)
        own = rel.parts[0].removesuffix(".py")
        assert own in LAYERS, f"{rel}: add its layer to LAYERS"
        for module, func in _imports(ast.parse(path.read_text())):
            top = _top(module)
            if top is None or top == own:
                continue
            if LAYERS[top] > LAYERS[own] and not (func in LAZY_UPWARD_OK and top == "report"):
                bad.append(f"{rel} imports {module} (layer {LAYERS[top]} > {LAYERS[own]})")
    assert not bad, "\n".join(bad)


#: Inside monitor/: the engine and its parts are pure (no store, no service, no SQL).
PURE_MONITOR = ("assess", "baseline", "engine", "results", "signatures", "stack")


def test_the_engine_and_its_parts_import_neither_the_store_nor_sqlalchemy():
    bad = []
    for name in PURE_MONITOR:
        path = SRC / "monitor" / f"{name}.py"
        for module, _ in _imports(ast.parse(path.read_text())):
            if module.split(".")[0] in ("sqlalchemy", "alembic") or module.startswith(
                    ("jointscope.monitor.store", "jointscope.monitor.service",
                     "jointscope.monitor.schema")):
                bad.append(f"monitor/{name}.py imports {module}")
    assert not bad, "\n".join(bad)
