"""The package's layers, checked from its source: every import statement, function bodies
included, against the layer order written in the package docstring (``musclefinger/__init__.py``).

A module may import from its own layer or the ones below it, never from a layer above;
there is no import cycle among the package's modules (an import inside a function counts
like one at the top); package modules are imported at module top, and the optional
dependencies only inside functions. The order is read from the docstring, not repeated
here, so the docstring is the one place it is written.
"""

from __future__ import annotations

import ast
import io
import re
import sys
import tokenize
from dataclasses import dataclass
from pathlib import Path

import pytest

from musclefinger import fileio

PACKAGE = Path(__file__).resolve().parents[1] / "musclefinger"

#: Most lines of code a module may have (docstrings, comments and blank lines not counted).
MAX_LINES_OF_CODE = 700

#: Imported only inside the functions that need them: an install without the extra works.
OPTIONAL = ("dask", "distributed", "mujoco", "myo_sim", "IPython", "opensim")

#: Required, but imported inside the few functions that use them: SciPy's integrate,
#: optimize, signal and spatial submodules take 1.5 s to import together, which would triple
#: ``import musclefinger`` (0.5 s) and every command's start for the runs that never call
#: them. Everything else a module needs is imported at its top.
DEFERRED = ("scipy",)


@dataclass(frozen=True)
class Edge:
    source: str  # importing module, dotted
    target: str  # imported module of the package, dotted
    line: int
    in_function: bool
    type_only: bool  # under ``if TYPE_CHECKING:``


def _modules(root: Path = PACKAGE) -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its ``__init__``)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(module: str, path: Path, node: ast.ImportFrom | ast.Import,
             modules: dict[str, Path]) -> list[str]:
    """The package modules an import statement imports (an attribute import: its module)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        if node.level:
            base = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
            base = base[: len(base) - (node.level - 1)]
            stem = ".".join(base + ([node.module] if node.module else []))
        else:
            stem = node.module or ""
        names = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in modules else stem
                 for a in node.names]
    out = []
    for name in names:
        if not name.startswith("musclefinger"):
            continue
        while name not in modules and "." in name:
            name = name.rsplit(".", 1)[0]
        out.append(name)
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    ids: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                ids.update(id(n) for n in ast.walk(child))
    return ids


def _function_nodes(tree: ast.AST) -> set[int]:
    ids: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            ids.update(id(n) for n in ast.walk(node) if n is not node)
    return ids


def imports(root: Path = PACKAGE) -> tuple[list[Edge], list[tuple[str, str, int, bool]]]:
    """Package-internal edges, and every import of another top-level name
    ``(module, imported top-level name, line, inside a function)``."""
    modules = _modules(root)
    edges, external = [], []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        in_fn, type_only = _function_nodes(tree), _type_checking_nodes(tree)
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target in dict.fromkeys(_resolve(module, path, node, modules)):
                if target != module:
                    edges.append(Edge(module, target, node.lineno, id(node) in in_fn,
                                      id(node) in type_only))
            if isinstance(node, ast.Import):
                tops = [a.name.split(".")[0] for a in node.names]
            else:
                tops = [] if node.level else [(node.module or "").split(".")[0]]
            external += [(module, t, node.lineno, id(node) in in_fn) for t in tops
                         if t != "musclefinger"]
    return edges, external


def layer_table(root: Path = PACKAGE) -> list[tuple[int, tuple[str, ...]]]:
    """The numbered layer list of the package docstring: ``[(number, module names)]``."""
    doc = ast.get_docstring(ast.parse((root / "__init__.py").read_text(encoding="utf-8")))
    if not doc or "Layers" not in doc:
        raise AssertionError("musclefinger/__init__.py's docstring has no 'Layers' list")
    table, numbers = [], []
    for line in doc[doc.index("Layers"):].splitlines()[1:]:
        m = re.match(r"^\s*(\d+)\.\s+(.*)$", line)
        if m:
            names = tuple(n.strip().strip("`") for n in m.group(2).split(":")[0].split(","))
            table.append((int(m.group(1)), names))
            numbers.append(int(m.group(1)))
        elif table and line.strip() and not line.startswith(" "):
            break
    if numbers != list(range(len(numbers))):
        raise AssertionError(f"layer numbers must run 0, 1, 2, ...: {numbers}")
    return table


def layer_of(module: str, table) -> int | None:
    """A module's layer: that of the longest listed name it is or lies inside."""
    rel = module.removeprefix("musclefinger").lstrip(".") or "__init__"
    best, depth = None, -1
    for number, names in table:
        for name in names:
            if (rel == name or rel.startswith(name + ".")) and name.count(".") > depth:
                best, depth = number, name.count(".")
    return best


def cycles(edges: list[Edge]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        graph.setdefault(e.source, set()).add(e.target)
        graph.setdefault(e.target, set())
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph) + 100))

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


EDGES, EXTERNAL = imports()
TABLE = layer_table()


def test_every_module_has_a_layer():
    missing = sorted(m for m in _modules() if layer_of(m, TABLE) is None)
    assert not missing, f"modules in no layer of the package docstring: {missing}"


def test_no_upward_import():
    up = [f"{e.source} (layer {layer_of(e.source, TABLE)}) -> {e.target} "
          f"(layer {layer_of(e.target, TABLE)}), line {e.line}"
          for e in EDGES if None not in (layer_of(e.target, TABLE), layer_of(e.source, TABLE))
          and layer_of(e.target, TABLE) > layer_of(e.source, TABLE)]
    assert not up, "imports up the layers:\n" + "\n".join(up)


def test_no_import_cycle():
    found = cycles(EDGES)
    detail = []
    for comp in found:
        detail += [f"  {e.source} -> {e.target} line {e.line}" for e in EDGES
                   if e.source in comp and e.target in comp]
    assert not found, f"import cycles: {found}\n" + "\n".join(detail)


def test_package_imports_at_module_top():
    inner = [f"{e.source} line {e.line}: {e.target}" for e in EDGES if e.in_function]
    assert not inner, "package modules imported inside functions:\n" + "\n".join(inner)


def test_optional_dependencies_only_inside_functions():
    top = [f"{m} line {n}: {t}" for m, t, n, f in EXTERNAL if t in OPTIONAL and not f]
    assert not top, "optional dependencies imported at module level:\n" + "\n".join(top)


def test_other_imports_at_module_top():
    inner = [f"{m} line {n}: {t}" for m, t, n, f in EXTERNAL
             if f and t not in OPTIONAL + DEFERRED]
    assert not inner, "imports inside functions (not optional, not deferred):\n" + \
        "\n".join(inner)


def lines_of_code(text: str) -> int:
    """Lines holding code: not blank, not only a comment, not part of a docstring."""
    docstrings: set[int] = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            first = node.body[0] if node.body else None
            if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                    and isinstance(first.value.value, str)):
                docstrings.update(range(first.lineno, first.end_lineno + 1))
    skip = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
            tokenize.ENDMARKER}
    lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type not in skip:
            lines.update(n for n in range(tok.start[0], tok.end[0] + 1) if n not in docstrings)
    return len(lines)


def test_no_module_over_the_size_limit():
    big = {m: n for m, p in _modules().items()
           if (n := lines_of_code(p.read_text(encoding="utf-8"))) > MAX_LINES_OF_CODE}
    assert not big, f"modules over {MAX_LINES_OF_CODE} lines of code: {big}"


def test_lines_of_code_counts_code_only():
    text = '"""Doc\nstring."""\n\n# a comment\nx = (1,\n     2)  # trailing\n\n' \
           'def f():\n    """One."""\n    return x\n'
    assert lines_of_code(text) == 4  # x = (1, / 2) / def f(): / return x


# ---- the checker itself, on a small package written here ---------------------------------
def _write_package(root: Path, files: dict[str, str]) -> Path:
    pkg = root / "musclefinger"
    for rel, text in files.items():
        path = pkg / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return pkg


DOC = '"""Toy.\n\nLayers, lowest first:\n\n0. low\n1. high: a package\n2. __init__\n"""\n'


@pytest.mark.parametrize("body, upward, cyclic, inner", [
    ("from .. import low\n", 0, 0, 0),
    ("def f():\n    from ..high import b\n", 0, 1, 1),  # b imports a back: a cycle
    ("", 0, 0, 0),
])
def test_checker_reads_a_toy_package(tmp_path, body, upward, cyclic, inner):
    """A toy package: edges resolved (relative, in functions), layers looked up."""
    pkg = _write_package(tmp_path, {
        "__init__.py": DOC + "from . import high, low\n",
        "low.py": "import os\n",
        "high/__init__.py": "from .a import x\n",
        "high/a.py": body + "x = 1\n",
        "high/b.py": "from . import a\n",
    })
    edges, _ = imports(pkg)
    table = layer_table(pkg)
    assert layer_of("musclefinger.high.a", table) == 1
    assert layer_of("musclefinger", table) == 2
    ups = [e for e in edges if layer_of(e.target, table) > layer_of(e.source, table)]
    assert len(ups) == upward
    assert len(cycles(edges)) == cyclic
    assert sum(e.in_function for e in edges) == inner


def test_checker_finds_an_upward_edge_and_a_cycle(tmp_path):
    """The low layer importing the high one inside a function is upward and, with the
    high one importing it back, a cycle: both are reported."""
    pkg = _write_package(tmp_path, {
        "__init__.py": DOC,
        "low.py": "def f():\n    from .high import a\n",
        "high/__init__.py": "",
        "high/a.py": "from .. import low\n",
    })
    edges, _ = imports(pkg)
    table = layer_table(pkg)
    ups = [e for e in edges if layer_of(e.target, table) > layer_of(e.source, table)]
    assert [(e.source, e.target, e.in_function) for e in ups] == [
        ("musclefinger.low", "musclefinger.high.a", True)]
    assert cycles(edges) == [["musclefinger.high.a", "musclefinger.low"]]


def test_every_subpackage_is_packaged():
    """pyproject.toml lists its packages explicitly: a new subpackage missing from the list
    imports in an editable install and is absent from a wheel."""
    root = PACKAGE.parent
    listed = set(fileio.tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
                 ["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(root).parts) for p in PACKAGE.rglob("__init__.py")}
    assert found <= listed, f"not in pyproject.toml's packages: {sorted(found - listed)}"
