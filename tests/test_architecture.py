"""The house keeps its shape: the parts import one way, no module imports itself in a circle, and
no function hides an import of the project's own modules (docs/ARCHITECTURE.md).

The imports are read from the code (every ``import`` and ``from`` statement, at any depth),
with ``antenna_testbed.X`` taken as the folder ``X`` and relative imports resolved.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PARTS = [
    "components.cores",         # the run-time physics: standard library only, what the FMUs run
    "components.design",        # design-time analysis (NumPy, SciPy)
    "components.fmu",           # the FMU packaging: slaves, native binary, build
    "orchestrator.engine",      # system packages, masters, records, result files
    "orchestrator.studies",     # the paper's experiments and the studies
    "orchestrator.frontends",   # the testbed command, the API, plots, sweeps
    "benchmarks",               # measurements of all of the above
]
"""The parts, lowest first: a module may import its own part and those before it."""

BELONGS = {"components": "components.cores", "orchestrator": "orchestrator.frontends",
           "orchestrator.__main__": "orchestrator.frontends"}
"""Modules outside the parts' folders: the packages' own ``__init__`` (a version, a docstring)
and ``python -m antenna_testbed.orchestrator``."""

THIRD_PARTY_CORES = {"math", "dataclasses", "collections", "functools", "itertools", "typing"}
"""What the cores may import besides each other: an FMU carries them and runs on the standard library."""


def module_name(root, path):
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def read_imports(root, folders=("components", "orchestrator", "benchmarks")):
    """{module: [(imported module, line, local)]} of the project's own modules; ``local`` is true
    for an import inside a function."""
    paths = {module_name(root, p): p for folder in folders for p in (root / folder).rglob("*.py")
             if "__pycache__" not in p.parts}

    def resolve(name):
        while name and name not in paths:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for mod, path in paths.items():
        tree = ast.parse(path.read_text(), str(path))
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        found = []

        def visit(node, local):
            for child in ast.iter_child_nodes(node):
                inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                targets = []
                if isinstance(child, ast.Import):
                    targets = [a.name[len("antenna_testbed."):] for a in child.names
                               if a.name.startswith("antenna_testbed.")]
                elif isinstance(child, ast.ImportFrom):
                    if child.level:
                        base = package.split(".")
                        base = base[:len(base) - (child.level - 1)]
                        source = ".".join(base + ([child.module] if child.module else []))
                    elif (child.module or "").startswith("antenna_testbed."):
                        source = child.module[len("antenna_testbed."):]
                    else:
                        source = None
                    if source is not None:
                        targets = [f"{source}.{a.name}" if resolve(f"{source}.{a.name}") == f"{source}.{a.name}"
                                   else source for a in child.names]
                for target in targets:
                    hit = resolve(target)
                    if hit and hit != mod:
                        found.append((hit, child.lineno, inner))
                visit(child, inner)

        visit(tree, False)
        graph[mod] = found
    return graph


def part_of(mod):
    for part in sorted(PARTS, key=len, reverse=True):
        if mod == part or mod.startswith(part + "."):
            return part
    return BELONGS.get(mod)


def wrong_way(graph):
    """Imports of a later part from an earlier one: (module, line, imported module)."""
    out = []
    for mod, edges in graph.items():
        mine = PARTS.index(part_of(mod))
        for target, line, _ in edges:
            if PARTS.index(part_of(target)) > mine:
                out.append((mod, line, target))
    return out


def circles(graph):
    """The import circles (Tarjan's strongly connected components of more than one module)."""
    edges = {m: sorted({t for t, _, _ in es}) for m, es in graph.items()}
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, []):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            strong(v)
    return found


@pytest.fixture(scope="module")
def graph():
    return read_imports(ROOT)


def test_every_module_belongs_to_a_part(graph):
    assert [m for m in graph if part_of(m) is None] == []


def test_the_parts_import_one_way(graph):
    assert wrong_way(graph) == [], "an earlier part imports a later one (module, line, imported)"


def test_no_module_imports_itself_in_a_circle(graph):
    assert circles(graph) == []


def test_no_function_hides_an_import_of_the_projects_own_modules(graph):
    local = [(m, line, t) for m, es in graph.items() for t, line, inner in es if inner]
    assert local == [], "function-local imports of the project's own modules (module, line, imported)"


def test_the_cores_run_on_the_standard_library(graph):
    """What an FMU carries imports nothing but the standard library and the cores themselves."""
    import sys

    for path in (ROOT / "components" / "cores").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                assert top in sys.stdlib_module_names, f"{path.name} imports {name}"


def test_the_checks_find_a_circle_a_wrong_way_import_and_a_hidden_one(tmp_path):
    """The checks above can fail: a made-up house with one of each."""
    files = {
        "components/__init__.py": "",
        "components/cores/__init__.py": "",
        "components/cores/a.py": "from . import b\n",
        "components/cores/b.py": "from .a import x\n",
        "components/cores/c.py": "from antenna_testbed.orchestrator.engine import m\n",
        "orchestrator/__init__.py": "",
        "orchestrator/engine/__init__.py": "",
        "orchestrator/engine/m.py": "def f():\n    from ...components.cores import a\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    made = read_imports(tmp_path, ("components", "orchestrator"))
    assert circles(made) == [["components.cores.a", "components.cores.b"]]
    assert wrong_way(made) == [("components.cores.c", 1, "orchestrator.engine.m")]
    assert [(m, t) for m, es in made.items() for t, _, inner in es if inner] == [
        ("orchestrator.engine.m", "components.cores.a")]
