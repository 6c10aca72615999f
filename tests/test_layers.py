"""The package's layers, read from the source with ``ast``: every import of an apfjax
module (at module level or inside a function) goes to the same layer or a lower one,
the import graph has no cycle, and ``envs/`` imports nothing of ``apfjax``. The agents
and the jitted core take the values they need, never the whole config; ``analysis/``
runs on numpy and scipy, without JAX."""

from __future__ import annotations

import ast
import dataclasses
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# lowest first; a module's layer is that of the longest prefix listed
LAYERS = [
    ("apfjax", "apfjax.errors", "apfjax.fields", "apfjax.metric_names", "apfjax.source", "apfjax.settings",
     "apfjax.io_utils", "apfjax.seeds"),
    ("apfjax.core",),
    ("apfjax.agents",),
    ("apfjax.config",),
    ("apfjax.run_files",),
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


def _import_nodes(path: str, at_import: bool = False) -> list:
    """The import statements of the file at ``path``: all of them, or (``at_import``)
    those that run when the module is imported, i.e. outside any function."""
    out = []

    def visit(node):
        for child in ast.iter_child_nodes(node):
            if at_import and isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                out.append(child)
            visit(child)

    visit(ast.parse(open(path).read(), path))
    return out


def _imports(module: str, path: str, known: dict, at_import: bool = False) -> set[str]:
    """The apfjax / envs modules that ``module`` imports anywhere in its source (or,
    ``at_import``, outside its functions)."""
    package = module if path.endswith("__init__.py") else module.rpartition(".")[0]
    found = set()
    for node in _import_nodes(path, at_import):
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


def test_the_design_notes_layout_names_every_module():
    """Each module of apfjax/ and envs/ appears in the layout section of docs/design.md
    (the page the README points to for the layout), under its own package's line or
    the lines after it."""
    text = open(os.path.join(ROOT, "docs", "design.md"), encoding="utf-8").read()
    layout = text[text.index("## Layout"):] + "\n## "
    layout = layout[: layout.index("\n## ", 1)]
    files = sorted({os.path.basename(path) for package in ("apfjax", "envs")
                    for path in _modules(package).values()} - {"__init__.py"})
    missing = [name for name in files if name not in layout]
    assert not missing, f"modules missing from the layout in docs/design.md: {missing}"
    assert "docs/design.md" in open(README, encoding="utf-8").read()


# ----------------------------------------------------------------------------- no config below the config
def _config_only_names() -> set:
    """The attributes that only a ``Config`` has: its fields and properties but those
    that the per-run ``HyperParams`` shares (agent, own, apf)."""
    from apfjax.config import Config

    names = {f.name for f in dataclasses.fields(Config)}
    names |= {n for n, v in vars(Config).items() if isinstance(v, property)}
    return names - {"agent", "own", "apf"}


def test_agents_and_the_core_take_values_not_the_config():
    """No function in apfjax/agents or apfjax/core takes a ``cfg`` or ``config``
    argument or reads an attribute that only a Config has (``train``, ``env``,
    ``apf_state_dim``, ...): they take sections and numbers, so the layer picture
    shows every dependency."""
    known = _modules("apfjax")
    found = []
    only = _config_only_names()
    for module, path in known.items():
        if not module.startswith(("apfjax.agents", "apfjax.core")):
            continue
        for node in ast.walk(ast.parse(open(path).read(), path)):
            if isinstance(node, (ast.FunctionDef, ast.Lambda)):
                names = [a.arg for a in node.args.args + node.args.kwonlyargs]
                found += [f"{module}:{node.lineno} argument {n}" for n in names if n in ("cfg", "config")]
            elif isinstance(node, ast.Attribute) and node.attr in only:
                found.append(f"{module}:{node.lineno} .{node.attr}")
    assert found == []


# ----------------------------------------------------------------------------- analysis: numpy and scipy
JAX_PACKAGES = ("jax", "jaxlib", "flax", "optax", "orbax", "chex", "mujoco")


def _third_party(path: str, at_import: bool = False) -> set[str]:
    """The top-level names of the packages outside apfjax and envs that a file imports."""
    names = set()
    for node in _import_nodes(path, at_import):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif not node.level and node.module:
            names.add(node.module.split(".")[0])
    return names - {"apfjax", "envs"}


def _loads_jax_at_import(module: str, known: dict, seen: set) -> bool:
    """Whether importing ``module`` imports a JAX package, through the imports that run
    at import (its own, its packages' and those of what they import)."""
    if module in seen:
        return False
    seen.add(module)
    if set(JAX_PACKAGES) & _third_party(known[module], at_import=True):
        return True
    packages = {p for p in known if module.startswith(p + ".")}
    return any(_loads_jax_at_import(t, known, seen) for t in _imports(module, known[module], known, True) | packages)


def test_analysis_imports_numpy_and_scipy_not_jax():
    """What the README says of analysis/: no module of it imports a JAX package
    (anywhere, functions included), and every apfjax module it imports loads none at
    its import."""
    known, graph = _graph()
    analysis = [m for m in known if m.startswith("apfjax.analysis")]
    direct = {m: sorted(set(JAX_PACKAGES) & _third_party(known[m])) for m in analysis}
    assert {m: p for m, p in direct.items() if p} == {}
    heavy = {t for m in analysis for t in graph[m] if not t.startswith("apfjax.analysis")
             and _loads_jax_at_import(t, known, set())}
    assert heavy == set()


ANALYSIS_WITHOUT_JAX = """
import importlib, pkgutil, sys, tempfile
import numpy as np, yaml
import apfjax.analysis as analysis
for info in pkgutil.iter_modules(analysis.__path__):
    importlib.import_module("apfjax.analysis." + info.name)
from apfjax.analysis.report import write_report
run = tempfile.mkdtemp()
rng = np.random.default_rng(0)
shape = (2, 3, 12)
np.savez(run + "/metrics.npz", agents=np.array(["ddpg", "apf_ddpg"]), env_return=rng.normal(size=shape),
         success=rng.random(shape) < 0.5, length=rng.integers(1, 30, shape))
open(run + "/config.yaml", "w").write(yaml.safe_dump({"agent": {"algorithm": "td3"}, "td3": {"policy_delay": 3},
                                                      "report": {"bootstrap_samples": 50}}))
write_report(run)
print(sorted(m for m in sys.modules if m.split(".")[0] in PACKAGES))
"""


def test_a_report_runs_without_jax():
    """In a fresh interpreter: every analysis module imported and a whole report
    written (its config naming an agent's own section) leave JAX unloaded."""
    code = ANALYSIS_WITHOUT_JAX.replace("PACKAGES", repr(JAX_PACKAGES))
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().splitlines()[-1] == "[]"
