"""The package's import structure: no import circle (lazy imports included), the library never
imports the application (``vehrecon_jax.commands``), nothing in the package or the
experiments reads the test tree, and no package file points outside the repository for its
conventions."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "vehrecon_jax"


def _modules() -> dict[str, Path]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        modules[name.removesuffix(".__init__")] = path
    return modules


def _imports(path: Path, module: str, modules) -> set[str]:
    """Modules of the package that ``path`` imports anywhere (module level or in a function);
    ``from pkg import sub`` counts as importing ``pkg.sub`` when that is a module."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names = [
                f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                for alias in node.names
            ]
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


def _graph():
    modules = _modules()
    return {m: _imports(p, m, modules) for m, p in modules.items()}


def test_no_import_circle():
    graph = _graph()
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    circles = []

    def visit(node, path):
        state[node] = 1
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                circles.append(path[path.index(target) :] + [target])
            elif target not in state:
                visit(target, path + [target])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not circles, circles[:3]


def test_the_library_never_imports_the_application():
    graph = _graph()
    offenders = {
        module: sorted(t for t in targets if t.startswith("vehrecon_jax.commands"))
        for module, targets in graph.items()
        if not module.startswith("vehrecon_jax.commands") and module != "vehrecon_jax.cli"
    }
    assert not {m: t for m, t in offenders.items() if t}


def test_nothing_in_the_package_or_the_experiments_reads_the_test_tree():
    for folder in (PACKAGE, ROOT / "experiments"):
        for path in folder.rglob("*.py"):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if (
                    isinstance(node, ast.ImportFrom)
                    and (node.module or "").split(".")[0] == "tests"
                ):
                    raise AssertionError(f"{path} imports {node.module}")
                if isinstance(node, ast.Import) and any(
                    a.name.split(".")[0] == "tests" for a in node.names
                ):
                    raise AssertionError(f"{path} imports tests")
                if isinstance(node, ast.Constant) and isinstance(node.value, str):
                    text = node.value
                    assert not (text.startswith("tests") and text.endswith(".py")), (path, text)
                    assert text != "tests", (path, "names the test folder")


def test_experiments_import_no_command_module():
    modules = _modules()
    for path in (ROOT / "experiments").glob("*.py"):
        imported = _imports(path, "experiments." + path.stem, modules)
        assert not [m for m in imported if m.startswith("vehrecon_jax.commands")], path


def test_no_package_file_points_to_the_shared_design_notes():
    # the shared design notes are not part of the repository; the conventions they set live in
    # docs/conventions.md, which travels with the code
    mentions = [
        str(path.relative_to(ROOT))
        for path in PACKAGE.rglob("*")
        if path.is_file()
        and path.suffix in {".py", ".md", ".json", ".toml", ".txt"}
        and "DESIGN.md" in path.read_text(encoding="utf-8", errors="replace")
    ]
    assert mentions == []
    conventions = (ROOT / "docs" / "conventions.md").read_text(encoding="utf-8")
    for topic in ("Ground frame G", "Vehicle frame V", "Keypoint term", "Wireframe term"):
        assert topic in conventions, topic


#: The flax.struct dataclasses the pytree rule of docs/conventions.md allows (input bundles with
#: static fields or many keyword fields, and flax's training state).
STRUCT_DATACLASSES = {
    "vehrecon_jax.shape.model": {"ShapeModel"},
    "vehrecon_jax.energy.observation": {"Observation"},
    "vehrecon_jax.cnn.train": {"TrainState"},
}


def _decorator_names(node: ast.ClassDef) -> set[str]:
    return {ast.unparse(d) for d in node.decorator_list}


def test_pytrees_follow_the_one_rule():
    structs, registered, mutable_configs = {}, [], []
    for module, path in _modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                decorators = _decorator_names(node)
                if decorators & {"struct.dataclass", "flax.struct.dataclass"}:
                    structs.setdefault(module, set()).add(node.name)
                if module == "vehrecon_jax.config" and any(
                    d.startswith("dataclasses.dataclass") for d in decorators
                ):
                    if "frozen=True" not in " ".join(decorators):
                        mutable_configs.append(node.name)
            if isinstance(node, ast.Attribute) and node.attr in {
                "register_pytree_node",
                "register_pytree_node_class",
                "register_pytree_with_keys",
                "register_dataclass",
            }:
                registered.append(module)
    assert structs == STRUCT_DATACLASSES
    assert registered == []
    assert mutable_configs == []
