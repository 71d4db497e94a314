"""The import rules of ARCHITECTURE.md, read from the source: layers import downwards only, torch
stays in ``seg2reg.model``, the CLI reaches ``seg2reg.model`` lazily, and no two modules import
each other (directly or through others), lazily or not."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {
    "service": "seg2reg.service",
    "data": "seg2reg.data",
    "evaluation": "seg2reg.evaluation",
    "model": "seg2reg.model",
    "cli": "seg2reg.cli",
}
ALLOWED = {
    "seg2reg.service": {"seg2reg.service"},
    "seg2reg.data": {"seg2reg.service", "seg2reg.data"},
    "seg2reg.evaluation": {"seg2reg.service", "seg2reg.data", "seg2reg.evaluation"},
    "seg2reg.model": {"seg2reg.service", "seg2reg.data", "seg2reg.evaluation", "seg2reg.model"},
    "seg2reg.cli": {"seg2reg.service", "seg2reg.data", "seg2reg.evaluation", "seg2reg.model", "seg2reg.cli"},
}


def _modules() -> dict[str, Path]:
    modules = {}
    for folder, dotted in PACKAGES.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            parts = parts[:-1] if parts[-1] == "__init__" else parts
            modules[".".join((dotted, *parts))] = path
    return modules


MODULES = _modules()


def _imports(path: Path) -> list[tuple[str, bool]]:
    """(imported module, lazy) for every import of the file; ``TYPE_CHECKING`` blocks are skipped."""
    tree = ast.parse(path.read_text())
    found: list[tuple[str, bool]] = []

    def visit(node: ast.AST, lazy: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                continue
            if isinstance(child, ast.Import):
                found.extend((alias.name, lazy) for alias in child.names)
            elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                for alias in child.names:
                    candidate = f"{child.module}.{alias.name}"
                    found.append((candidate if candidate in MODULES else child.module, lazy))
            inner = lazy or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            visit(child, inner)

    visit(tree, False)
    return found


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def test_every_package_imports_only_its_own_layer_and_those_below() -> None:
    wrong = [
        f"{module} imports {imported}"
        for module, path in MODULES.items()
        for imported, _ in _imports(path)
        if imported.startswith("seg2reg.") and _package(imported) not in ALLOWED[_package(module)]
    ]
    assert wrong == []


SERVICE_LAYERS = {
    "core": {"core"},
    "runtime": {"core", "runtime"},
    "outputs": {"core", "outputs"},
    "batch": {"core", "runtime", "outputs", "batch"},
    "rest": {"core", "runtime", "outputs", "rest"},
}
CORE_SIDE = {"core", "runtime", "outputs"}  # what data, evaluation and model may import of the service
WEB_FRAMEWORKS = {"fastapi", "starlette", "uvicorn"}


def _service_part(module: str) -> str | None:
    """``core`` for ``seg2reg.service.core.layout``; None outside the service's subpackages."""
    parts = module.split(".")
    return parts[2] if len(parts) > 2 and parts[:2] == ["seg2reg", "service"] else None


def _service_layer_violations(imports: dict[str, list[str]]) -> list[str]:
    """``module imports imported`` for each import of a service subpackage above the importer's layer,
    or, from data, evaluation and model, of the batch or HTTP layer."""
    wrong = []
    for module, imported_modules in imports.items():
        part = _service_part(module)
        if part is None and _package(module) in {"seg2reg.data", "seg2reg.evaluation", "seg2reg.model"}:
            allowed = CORE_SIDE
        elif part is not None:
            allowed = SERVICE_LAYERS[part]
        else:
            continue
        wrong += [f"{module} imports {i}" for i in imported_modules if _service_part(i) not in allowed | {None}]
    return wrong


def test_every_service_module_is_in_one_layer() -> None:
    strays = [m for m in MODULES if m.startswith("seg2reg.service.") and _service_part(m) not in SERVICE_LAYERS]
    assert strays == []


def test_service_layers_import_downwards_and_training_never_reaches_the_http_layer() -> None:
    imports = {module: [i for i, _ in _imports(path) if i.startswith("seg2reg.")] for module, path in MODULES.items()}
    assert _service_layer_violations(imports) == []


def test_the_layer_check_finds_an_upward_import() -> None:
    imports = {
        "seg2reg.service.core.layout": ["seg2reg.service.runtime.predictor"],
        "seg2reg.model.export": ["seg2reg.service.rest.app", "seg2reg.service.core.errors"],
        "seg2reg.service.rest.api": ["seg2reg.service.runtime.predictor"],
    }
    assert _service_layer_violations(imports) == [
        "seg2reg.service.core.layout imports seg2reg.service.runtime.predictor",
        "seg2reg.model.export imports seg2reg.service.rest.app",
    ]


def test_only_the_http_layer_imports_a_web_framework() -> None:
    importers = sorted(
        module
        for module, path in MODULES.items()
        if _service_part(module) != "rest" and any(i.split(".")[0] in WEB_FRAMEWORKS for i, _ in _imports(path))
    )
    assert importers == []


def test_torch_is_imported_in_seg2reg_model_only() -> None:
    importers = sorted(
        module
        for module, path in MODULES.items()
        if not module.startswith("seg2reg.model")
        and any(imported.split(".")[0] == "torch" for imported, _ in _imports(path))
    )
    assert importers == []


def test_the_cli_imports_the_training_side_lazily() -> None:
    eager = [
        f"{module} imports {imported}"
        for module, path in MODULES.items()
        if module.startswith("seg2reg.cli")
        for imported, lazy in _imports(path)
        if imported.startswith("seg2reg.model") and not lazy
    ]
    assert eager == []


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in graph.get(node, ()):
            if successor not in index:
                connect(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            connect(node)
    return components


def _graph() -> dict[str, set[str]]:
    """Module → the seg2reg modules it imports; a package's ``__init__`` re-exports are its own edges."""
    return {
        module: {
            imported
            for imported, _ in _imports(path)
            if imported in MODULES and imported != module and not module.startswith(imported + ".")
        }
        for module, path in MODULES.items()
    }


def test_no_import_cycles() -> None:
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("folder", sorted(PACKAGES))
def test_every_folder_has_its_test_folder(folder: str) -> None:
    assert (ROOT / "tests" / folder).is_dir()


def _decoder_name_comparisons(source: str) -> list[str]:
    """``line: comparison`` for each comparison of a decoder (an expression naming one) with a string."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare) and "decoder" in ast.unparse(node).lower():
            operands = [node.left, *node.comparators]
            if any(isinstance(o, ast.Constant) and isinstance(o.value, str) for o in operands):
                found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_decoders_are_dispatched_through_their_records_not_by_name() -> None:
    registries = ("seg2reg.model.decoders", "seg2reg.service.core.decoders")
    compared = [
        f"{path.relative_to(ROOT)}:{line}"
        for module, path in MODULES.items()
        if not module.startswith(registries)
        for line in _decoder_name_comparisons(path.read_text())
    ]
    assert compared == []


def test_the_decoder_comparison_finder_finds_one() -> None:
    source = 'if config.decoder != "seg2reg":\n    pass\nif name == "x" or decoder is None:\n    pass\n'
    assert _decoder_name_comparisons(source) == ["1: config.decoder != 'seg2reg'"]
