"""The package's shape, read from the source: layers that import one way, no cycles, no private
names across modules, one import name.

Every module of ``pipeline/`` (the package ``sunshade``) and ``synthetic/``
(``sunshade.synthetic``) is parsed, nested imports included, and its imports of
other ``sunshade`` modules are checked against the layer order of
``docs/architecture.md``::

    base (errors, concurrency, _version) <- physics <- image <- io <- app
        <- synthetic <- report <- cli <- the package itself (the public API)

A module may import its own layer and the layers below it, never above.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import tomllib
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Layer of each top-level name under ``sunshade``; higher may import lower.
LAYERS = {
    "errors": 0, "concurrency": 0, "_version": 0,
    "physics": 1,
    "image": 2,
    "io": 3,
    "app": 4,
    "synthetic": 5,
    "report": 6,
    "cli": 7,
    "api": 8, "__main__": 8,
}
TOP = 9  # the package's own __init__ (the public API)

#: Layers whose functions are pure computation: they never raise a SunshadeError
#: (ValueError/TypeError instead) and never name a command-line flag.
PURE = ("physics", "image")

#: A nested import of another sunshade module must say why on its line.
LAZY_MARK = "# lazy:"
MAX_LAZY = 3


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    parts = ["sunshade", *parts[1:]] if parts[0] == "pipeline" else ["sunshade", "synthetic", *parts[1:]]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for top in ("pipeline", "synthetic"):
        for path in sorted((ROOT / top).rglob("*.py")):
            out[_module_name(path)] = path
    return out


MODULES = _modules()


def _layer(module: str) -> int:
    parts = module.split(".")
    return TOP if len(parts) == 1 else LAYERS[parts[1]]


def _resolve(name: str) -> str | None:
    """The module an imported dotted name lives in (a module, or the module defining it)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


class _Imports:
    """Every import of a sunshade module in one file, and the private names it takes."""

    def __init__(self, module: str, path: Path):
        self.module, self.path = module, path
        self.source = path.read_text(encoding="utf-8")
        self.tree = ast.parse(self.source)
        self.lines = self.source.splitlines()
        self.edges: list[tuple[str, int, bool]] = []  # (target module, line, nested)
        self.private: list[tuple[str, int]] = []
        nested = {id(n) for f in ast.walk(self.tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                  for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))}
        aliases: dict[str, str] = {}
        for node in ast.walk(self.tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [(a.name, None, a.asname) for a in node.names if a.name.split(".")[0] == "sunshade"]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "sunshade":
                targets = [(node.module, a.name, a.asname) for a in node.names]
            for src, name, asname in targets:
                full = f"{src}.{name}" if name else src
                target = _resolve(full)
                if name and full in MODULES:
                    aliases[asname or name] = full
                elif asname:
                    aliases[asname] = full
                if name and full not in MODULES and name.startswith("_") and not name.startswith("__"):
                    self.private.append((f"{src}.{name}", node.lineno))
                if target and target != module:
                    self.edges.append((target, node.lineno, id(node) in nested))
        for node in ast.walk(self.tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                self.private.append((f"{aliases[node.value.id]}.{node.attr}", node.lineno))


IMPORTS = {m: _Imports(m, p) for m, p in MODULES.items()}


def _where(module: str, line: int) -> str:
    return f"{MODULES[module].relative_to(ROOT)}:{line}"


def test_every_module_has_a_layer():
    for module in MODULES:
        _layer(module)  # KeyError names a module outside the map


def test_imports_point_down_the_layers():
    wrong = [f"{_where(m, line)}: {m} imports {t}" for m, imp in IMPORTS.items()
             for t, line, _ in imp.edges if _layer(t) > _layer(m)]
    assert not wrong, "imports against the layer order:\n" + "\n".join(wrong)


def test_no_import_cycles_nested_imports_included():
    graph = defaultdict(set)
    for m, imp in IMPORTS.items():
        graph[m] |= {t for t, _, _ in imp.edges}
    # Tarjan's strongly connected components, iteratively.
    index, low, on, stack, cycles, counter = {}, {}, set(), [], [], [0]

    def visit(v):
        work = [(v, iter(sorted(graph[v])))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        while work:
            node, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[node] = min(low[node], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == node:
                            break
                    if len(comp) > 1:
                        cycles.append(sorted(comp))

    for v in sorted(MODULES):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_no_private_name_crosses_a_module():
    leaks = [f"{_where(m, line)}: {name}" for m, imp in IMPORTS.items() for name, line in imp.private]
    assert not leaks, "private names used across modules:\n" + "\n".join(leaks)


def test_sibling_imports_are_at_the_top():
    lazy, unmarked = [], []
    for m, imp in IMPORTS.items():
        for t, line, nested in imp.edges:
            if nested:
                (lazy if LAZY_MARK in imp.lines[line - 1] else unmarked).append(f"{_where(m, line)}: {t}")
    assert not unmarked, ("sunshade imports inside functions (move them to the top, or say why "
                          f"with '{LAZY_MARK} ...'):\n" + "\n".join(unmarked))
    assert len(lazy) <= MAX_LAZY, lazy


def _function_lengths():
    for m, imp in IMPORTS.items():
        for node in ast.walk(imp.tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                body = node.body
                first = body[1] if (len(body) > 1 and isinstance(body[0], ast.Expr)
                                    and isinstance(getattr(body[0], "value", None), ast.Constant)) else body[0]
                yield node.end_lineno - first.lineno + 1, f"{m}.{node.name}"


def test_functions_are_short():
    lengths = sorted(_function_lengths(), reverse=True)
    assert lengths[0][0] <= 150, lengths[:3]
    over_100 = [f for f in lengths if f[0] > 100]
    assert len(over_100) <= 4, over_100


def test_pyproject_lists_every_package_folder():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(meta["tool"]["setuptools"]["packages"])
    folders = {m for m, p in MODULES.items() if p.name == "__init__.py"}
    assert listed == folders
    assert meta["tool"]["setuptools"]["package-dir"] == {"sunshade": "pipeline", "sunshade.synthetic": "synthetic"}
    assert meta["project"]["scripts"]["sunshade"] == "sunshade.cli:main"


@pytest.mark.parametrize("folder", ["pipeline", "synthetic"])
def test_only_sunshade_is_an_import_name(folder, tmp_path):
    """``pipeline`` and ``synthetic`` are folders, not import names: not from an install, and not
    from the checkout's root either (the package refuses to load under the folder's name)."""
    for cwd in (tmp_path, ROOT):
        r = subprocess.run([sys.executable, "-c", f"import {folder}"], cwd=cwd, capture_output=True,
                           text=True, env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
        assert r.returncode != 0, (cwd, r.stdout)
        assert ("No module named" in r.stderr) or ("import sunshade" in r.stderr), r.stderr
    r = subprocess.run([sys.executable, "-c", "import sunshade, sunshade.synthetic; print(sunshade.__version__)"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip(), r.stderr


#: The only names of :mod:`sunshade.errors` a pure layer may raise: data-dependent refusals
#: (both are ValueErrors too).  Parameter errors there are plain ValueError/TypeError.
PURE_ERRORS = {"RegionError", "PhysicsError"}

#: ... and may use: the one helper that cuts what a message quotes of a user's value.
PURE_ERROR_HELPERS = {"quote"}

_FLAG = re.compile(r"(?<![\w-])--[A-Za-z]")


def _pure_modules():
    return {m: imp for m, imp in IMPORTS.items() if m.split(".")[1:2] and m.split(".")[1] in PURE}


def test_pure_layers_import_only_the_data_errors():
    wrong = []
    for m, imp in _pure_modules().items():
        for node in ast.walk(imp.tree):
            if isinstance(node, ast.ImportFrom) and node.module == "sunshade.errors":
                wrong += [f"{_where(m, node.lineno)}: {a.name}" for a in node.names
                          if a.name not in PURE_ERRORS | PURE_ERROR_HELPERS]
            elif isinstance(node, ast.Import):
                wrong += [f"{_where(m, node.lineno)}: import {a.name}" for a in node.names
                          if a.name == "sunshade.errors"]
    assert not wrong, ("pure layers raise ValueError/TypeError for bad parameters and only "
                       f"{sorted(PURE_ERRORS)} for data they refuse:\n" + "\n".join(wrong))


def _docstring_ids(tree) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
        # A bare string statement (an attribute's doc) is documentation too.
        if isinstance(node, ast.Expr) and isinstance(node.value, (ast.Constant, ast.JoinedStr)):
            out.add(id(node.value))
    return out


def test_pure_layers_name_no_command_line_flag():
    found = []
    for m, imp in _pure_modules().items():
        docs = _docstring_ids(imp.tree)
        for node in ast.walk(imp.tree):
            if (isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs
                    and _FLAG.search(node.value)):
                found.append(f"{_where(m, node.lineno)}: {node.value!r}")
    assert not found, ("flags belong to the CLI and the app; a pure layer names its parameters:\n"
                       + "\n".join(found))
