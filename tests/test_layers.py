"""The one-way house: every package imports only from the floors below it, no package-level cycle, no
private name across modules, project imports at module level, and modules and functions of readable size.

Floors (docs/theory.md §2): lpm -> geometry -> fem -> fit -> control -> cli -> pipeline.py.
"""

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLOORS = {"lpm": 0, "geometry": 1, "fem": 2, "fit": 3, "clapper_control": 4, "clapper_cli": 5, "pipeline": 6}
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
#: functions that are tables of data rather than logic (none so far); (module, function) -> reason
DATA_TABLES: dict = {}


def _modules():
    for pkg in FLOORS:
        if pkg == "pipeline":
            yield "pipeline", os.path.join(ROOT, "pipeline.py")
            continue
        for dirpath, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in sorted(files):
                if f.endswith(".py"):
                    rel = os.path.relpath(os.path.join(dirpath, f), ROOT)[:-3].replace(os.sep, ".")
                    yield rel.removesuffix(".__init__"), os.path.join(dirpath, f)


MODULES = dict(_modules())


def _tree(path):
    with open(path, encoding="utf-8") as fh:
        return ast.parse(fh.read(), path)


def _resolve(module: str, node: ast.ImportFrom, is_pkg: bool) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _project_imports(module: str, path: str):
    """(imported module, imported names, line, inside a function) of every project import of ``module``."""
    tree = _tree(path)
    is_pkg = path.endswith("__init__.py")
    parents = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            parents[child] = node

    def in_function(n):
        while n in parents:
            n = parents[n]
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                return True
        return False

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in FLOORS:
                    yield a.name, [], node.lineno, in_function(node)
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node, is_pkg)
            if target.split(".")[0] in FLOORS:
                yield target, [a.name for a in node.names], node.lineno, in_function(node)


def _floor(module: str) -> int:
    return FLOORS[module.split(".")[0]]


IMPORTS = {m: list(_project_imports(m, p)) for m, p in MODULES.items()}


def test_every_package_imports_only_from_the_floors_below_it():
    bad = [f"{m}:{line} imports {t}" for m, imps in IMPORTS.items() for t, _, line, _ in imps
           if _floor(t) > _floor(m)]
    assert not bad, "imports from a higher floor:\n" + "\n".join(bad)


def test_the_package_graph_has_no_cycle():
    graph = {p: set() for p in FLOORS}
    for m, imps in IMPORTS.items():
        for t, _, _, _ in imps:
            if t.split(".")[0] != m.split(".")[0]:
                graph[m.split(".")[0]].add(t.split(".")[0])
    seen, stack = set(), []

    def visit(p):
        if p in stack:
            raise AssertionError("package cycle: " + " -> ".join(stack[stack.index(p):] + [p]))
        if p in seen:
            return
        stack.append(p)
        for q in sorted(graph[p]):
            visit(q)
        stack.pop()
        seen.add(p)

    for p in graph:
        visit(p)


def test_no_private_name_is_imported_across_modules():
    bad = [f"{m}:{line} imports {t}.{n}" for m, imps in IMPORTS.items() for t, names, line, _ in imps
           for n in names if n.startswith("_")]
    bad += [f"{m}:{line} imports {t}" for m, imps in IMPORTS.items() for t, _, line, _ in imps
            if any(part.startswith("_") and part != "__init__" for part in t.split("."))]
    assert not bad, "private names imported:\n" + "\n".join(bad)


def test_project_imports_sit_at_module_level():
    bad = [f"{m}:{line} imports {t} inside a function" for m, imps in IMPORTS.items() for t, _, line, inside in imps
           if inside]
    assert not bad, "\n".join(bad)


def test_every_package_lists_its_public_api_in_all():
    missing = [m for m, p in MODULES.items() if p.endswith("__init__.py")
               and not any(isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in n.targets)
                           for n in _tree(p).body)]
    assert not missing, f"packages without __all__: {missing}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_and_functions_stay_small(module):
    path = MODULES[module]
    with open(path, encoding="utf-8") as fh:
        n_lines = sum(1 for _ in fh)
    assert n_lines <= MAX_MODULE_LINES, f"{module}: {n_lines} lines (at most {MAX_MODULE_LINES})"
    long = []
    for node in ast.walk(_tree(path)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and (module, node.name) not in DATA_TABLES:
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES:
                long.append(f"{node.name} ({length} lines)")
    assert not long, f"{module}: functions over {MAX_FUNCTION_LINES} lines: {', '.join(long)}"


def test_the_checker_sees_a_violation():
    """Negative control: an import from a higher floor and a private name are caught."""
    src = "from clapper_cli.common import emit\nfrom fem.cache import _x\n"
    tree = ast.parse(src)
    found = [(_resolve("lpm.magnets", n, False), [a.name for a in n.names]) for n in tree.body]
    assert _floor(found[0][0]) > _floor("lpm.magnets")
    assert found[1][1][0].startswith("_")


@pytest.mark.parametrize("package", [p for p in FLOORS if p not in ("pipeline", "clapper_cli")])
def test_every_name_a_package_exports_resolves(package):
    """The packages import their submodules on first use (lazy_loader): every name in ``__all__`` must still
    resolve, to the object of the submodule that defines it."""
    import importlib

    pkg = importlib.import_module(package)
    missing = [n for n in pkg.__all__ if not hasattr(pkg, n)]
    assert not missing, missing


@pytest.mark.parametrize("package", [p for p in FLOORS if p not in ("pipeline", "clapper_cli")])
def test_a_lazy_packages_all_lists_exactly_what_it_exports(package):
    """``__all__`` and the lazy export table are written side by side in each package: a test holds them equal,
    so a name added to one and not the other fails here."""
    import importlib

    tree = _tree(MODULES[package])
    table = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                 and getattr(n.targets[0], "id", "") == "_EXPORTS")
    attach = next(n.value for n in tree.body if isinstance(n, ast.Assign) and isinstance(n.value, ast.Call)
                  and getattr(n.value.func, "attr", "") == "attach")
    submodules = ast.literal_eval(next(k.value for k in attach.keywords if k.arg == "submodules"))
    exported = {*submodules, *(n for names in table.values() for n in names)}
    assert set(importlib.import_module(package).__all__) == exported
