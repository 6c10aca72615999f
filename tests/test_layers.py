"""The package's layers, read from the source with ``ast``: every import of an apfjax
module (at module level or inside a function) goes to the same layer or a lower one,
the import graph has no cycle, and ``envs/`` imports nothing of ``apfjax``."""

from __future__ import annotations

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# lowest first; a module's layer is that of the longest prefix listed
LAYERS = [
    ("apfjax", "apfjax.errors", "apfjax.fields", "apfjax.metric_names", "apfjax.source", "apfjax.settings",
     "apfjax.io_utils", "apfjax.seeds"),
    ("apfjax.core",),
    ("apfjax.agents",),
    ("apfjax.config",),
    ("apfjax.training",),
    ("apfjax.policies",),
    ("apfjax.analysis",),
    ("apfjax.host",),
    ("apfjax.cli", "apfjax.__main__"),
]
MAX_TOP_LEVEL_MODULES = 12


def _modules(package: str) -> dict[str, str]:
    out = {}
    for folder, dirs, names in os.walk(os.path.join(ROOT, package)):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for name in names:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                dotted = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                out[dotted[: -len(".__init__")] if dotted.endswith(".__init__") else dotted] = path
    return out


def _imports(module: str, path: str, known: dict) -> set[str]:
    """The apfjax / envs modules that ``module`` imports anywhere in its source."""
    tree = ast.parse(open(path).read(), path)
    package = module if path.endswith("__init__.py") else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            # "from pkg import name": name is a submodule or an attribute of pkg
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # "import apfjax.core.apf" names the module itself
                t = t.rpartition(".")[0]
            if t and t != module:
                found.add(t)
    return found


def _layer(module: str) -> int:
    best, rank = -1, None
    for i, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best:
                best, rank = len(name), i
    assert rank is not None, f"{module} is in no layer: add it to LAYERS"
    return rank


def _graph():
    known = {**_modules("apfjax"), **_modules("envs")}
    return known, {m: _imports(m, p, known) for m, p in known.items()}


def test_no_module_imports_a_higher_layer():
    known, graph = _graph()
    upward = [f"{m} ({_layer(m)}) imports {t} ({_layer(t)})" for m, targets in graph.items()
              if m.startswith("apfjax") for t in sorted(targets) if t.startswith("apfjax") and _layer(t) > _layer(m)]
    assert upward == []


def test_envs_imports_nothing_of_apfjax():
    _, graph = _graph()
    assert [(m, t) for m, ts in graph.items() if m.startswith("envs") for t in ts if t.startswith("apfjax")] == []


def test_the_import_graph_has_no_cycle():
    _, graph = _graph()
    # a package imports its own submodules through its __init__ only as a namespace: skip those edges
    edges = {m: {t for t in ts if not t.startswith(m + ".")} for m, ts in graph.items()}
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = "open"
        for t in sorted(edges.get(m, ())):
            if state.get(t) == "open":
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t, stack + [t])
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    assert cycles == []


def test_the_top_level_package_stays_small():
    top = [n for n in os.listdir(os.path.join(ROOT, "apfjax")) if n.endswith(".py")]
    assert len(top) <= MAX_TOP_LEVEL_MODULES, sorted(top)


README = os.path.join(ROOT, "README.md")
README_LIMIT_BYTES = 16_000


def test_the_readme_stays_short():
    """The README is a user's entry point; long explanations belong in docs/."""
    size = os.path.getsize(README)
    assert size <= README_LIMIT_BYTES, f"README.md is {size} bytes; move detail into docs/"


def test_the_readme_layout_names_every_module():
    """Each module of apfjax/ and envs/ appears in the README's layout section, under
    its own package's line or the lines after it."""
    text = open(README, encoding="utf-8").read()
    layout = text[text.index("## Layout"):]
    layout = layout[: layout.index("\n## ", 1)]
    files = sorted({os.path.basename(path) for package in ("apfjax", "envs")
                    for path in _modules(package).values()} - {"__init__.py"})
    missing = [name for name in files if name not in layout]
    assert not missing, f"modules missing from the README's layout: {missing}"
