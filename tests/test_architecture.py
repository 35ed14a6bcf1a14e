"""The shape of the code, held by tests: no import cycles, modules and functions of a readable size, every
package installed, no test or package reaching into bench/ through sys.path (issue 12's targets)."""
from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80  # body lines (a kernel's parameter list is not counted)


def _modules():
    """{dotted name: path} of flexwarp (flexwarp/) and flexwarp.kernels (kernels/)."""
    mods = {}
    for base, prefix in ((ROOT / "flexwarp", "flexwarp"), (ROOT / "kernels", "flexwarp.kernels")):
        for p in base.rglob("*.py"):
            parts = list(p.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join([prefix] + parts)] = p
    return mods


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The module of ours that `import name` loads (the longest known prefix)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(mod: str, path: Path) -> set[str]:
    """Our modules imported anywhere in `path` (module level or inside functions), relative imports resolved.
    `from pkg import name` is an edge to pkg.name where that is a module, else to pkg."""
    tree = ast.parse(path.read_text())
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    targets = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets += [_resolve(a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for a in node.names:
                full = f"{base}.{a.name}"
                targets.append(full if full in MODULES else _resolve(base))
    return {t for t in targets if t and t != mod}


def _graph():
    return {m: _imports(m, p) for m, p in MODULES.items()}


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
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
                comps.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return comps


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    graph = _graph()
    # a package's __init__ re-exporting its children is not a cycle unless a child imports the package back
    assert _cycles(graph) == []


def test_kernels_import_nothing_from_above():
    for mod, deps in _graph().items():
        if mod.startswith("flexwarp.kernels"):
            above = sorted(d for d in deps if not d.startswith("flexwarp.kernels"))
            assert not above, f"{mod} imports {above}"


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_module_size(mod):
    n = len(MODULES[mod].read_text().splitlines())
    assert n <= MAX_MODULE_LINES, f"{MODULES[mod].relative_to(ROOT)} has {n} lines (limit {MAX_MODULE_LINES})"


def _long_functions(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
                body = body[1:] or body  # the docstring is not code
            n = node.end_lineno - body[0].lineno + 1
            if n > MAX_FUNCTION_LINES:
                yield f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)"


def test_function_size():
    long = [f for p in MODULES.values() for f in _long_functions(p)]
    assert not long, "functions over the limit: " + "; ".join(long)


def test_every_package_is_installed():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    declared = set(cfg["packages"])
    packages = {m for m, p in MODULES.items() if p.name == "__init__.py"}
    assert packages == declared, f"pyproject packages differ: missing {sorted(packages - declared)}, " \
                                 f"extra {sorted(declared - packages)}"


def test_nothing_reaches_into_bench_through_sys_path():
    bad = []
    for folder in ("flexwarp", "kernels", "tests"):
        for p in (ROOT / folder).rglob("*.py"):
            text = p.read_text()
            if re.search(r"sys\.path\.(insert|append)", text) or re.search(r"^\s*(from|import) bench", text, re.M):
                bad.append(str(p.relative_to(ROOT)))
    assert [b for b in bad if b != "tests/test_architecture.py"] == []

