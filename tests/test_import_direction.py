"""The arrows of the house point one way: experiments -> optimizers, experiments -> quad_att_env.

``quad_att_env`` (the model, kernel, tasks and envs) imports neither ``optimizers`` nor
``experiments``; ``optimizers`` imports neither ``quad_att_env`` nor ``experiments``. Checked
statically (every import statement of every module) and at run time (what importing the
package and making the env actually loads). No exceptions: the core owns its unit-cube map
(``quad_att_env.boxmap``; tests/test_box_maps.py holds it to ``optimizers.box``'s).
"""
from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
FORBIDDEN = {"quad_att_env": {"optimizers", "experiments"},
             "optimizers": {"quad_att_env", "experiments"}}
ALLOWED: set[tuple[str, str]] = set()


def _imports(path: pathlib.Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module or ""


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_statement_points_the_wrong_way(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert len(files) >= 5, files
    bad = [(str(p.relative_to(ROOT)), m) for p in files for m in _imports(p)
           if m.split(".")[0] in FORBIDDEN[package]
           and (str(p.relative_to(ROOT)), m) not in ALLOWED]
    assert bad == []


def test_the_static_check_sees_a_wrong_import(tmp_path):
    p = tmp_path / "m.py"
    p.write_text("import numpy\nfrom optimizers.base import Box\n")
    assert [m for m in _imports(p) if m.split(".")[0] in FORBIDDEN["quad_att_env"]] == [
        "optimizers.base"]


def _loaded_after(code: str) -> list[str]:
    """The ``optimizers`` and ``experiments`` modules a fresh interpreter holds after ``code``
    (run from the repository root, so that this checkout's packages are the ones imported)."""
    code += ("\nimport sys\nprint(sorted(m for m in sys.modules if m.split('.')[0] in "
             "('optimizers', 'experiments')))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    return eval(r.stdout.strip().splitlines()[-1])


def test_importing_the_core_and_making_the_env_loads_neither():
    assert _loaded_after("import gymnasium, quad_att_env\n"
                         "gymnasium.make('QuadAttitude-v0')") == []


def test_running_the_core_loads_neither():
    """A task evaluated, the env stepped in gains mode (the compiled action map) and the
    space's maps used: still nothing of the optimizers or experiments."""
    assert _loaded_after("import gymnasium as gym, quad_att_env\n"
                         "t = quad_att_env.make_task('paper-step', horizon=0.1)\n"
                         "t.evaluate(t.paper_gains())\n"
                         "t.space.to_unit(t.space.from_unit([[0.5] * t.space.dim]))\n"
                         "env = gym.make('QuadAttitude-v0', horizon=0.1); env.reset(seed=0)\n"
                         "env.step(env.action_space.sample())") == []


def test_the_runtime_check_sees_a_loaded_optimizer():
    assert _loaded_after("import optimizers.box") == ["optimizers", "optimizers.box"]


# ------------------------------------------------------------------------------------------------
# commands are thin: no CLI module imports another CLI module
# ------------------------------------------------------------------------------------------------
DISPATCHER = "experiments.cli"
CLI_MODULES = {DISPATCHER, "experiments.leaderboard.cli", "experiments.paper.cli",
               "experiments.simulate", "experiments.tune", "experiments.bench"}


def _module_of(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolved_imports(path: pathlib.Path):
    """(imported module, names) of every import statement, relative ones made absolute; a
    ``from pkg import name`` also yields ``pkg.name`` (it may be a submodule)."""
    mod = _module_of(path)
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, ()
        elif isinstance(node, ast.ImportFrom):
            base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1] if node.level else []
            full = ".".join(base + ([node.module] if node.module else []))
            names = tuple(a.name for a in node.names)
            yield full, names
            for n in names:
                yield f"{full}.{n}", ()


def _cli_imports(path: pathlib.Path) -> list[tuple[str, tuple]]:
    me = _module_of(path)
    return [(m, names) for m, names in _resolved_imports(path)
            if m in CLI_MODULES and m != me]


def test_cli_modules_exist():
    for m in CLI_MODULES:
        p = ROOT / (m.replace(".", "/") + ".py")
        assert p.exists() or (ROOT / m.replace(".", "/") / "__init__.py").exists(), m


@pytest.mark.parametrize("module", sorted(CLI_MODULES - {DISPATCHER}))
def test_no_cli_module_imports_another(module):
    p = ROOT / (module.replace(".", "/") + ".py")
    p = p if p.exists() else ROOT / module.replace(".", "/") / "__init__.py"
    assert _cli_imports(p) == []


def test_the_dispatcher_takes_only_add_parser_from_the_commands():
    used = _cli_imports(ROOT / "experiments" / "cli.py")
    assert {m for m, _ in used} == CLI_MODULES - {DISPATCHER}
    assert {n for _, names in used for n in names} == {"add_parser"}


def test_the_cli_check_sees_a_cli_importing_another(tmp_path, monkeypatch):
    pkg = tmp_path / "experiments" / "paper"
    pkg.mkdir(parents=True)
    (pkg / "cli.py").write_text("from experiments.leaderboard.cli import connect_dask\n"
                                "from ..leaderboard import cli\nfrom .. import tune\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert [m for m, _ in _cli_imports(pkg / "cli.py")] == [
        "experiments.leaderboard.cli", "experiments.leaderboard.cli", "experiments.tune"]


# ------------------------------------------------------------------------------------------------
# no import circles: the graph "module -> the modules of the tree it imports"
# ------------------------------------------------------------------------------------------------
CIRCLE_FREE = ("experiments", "optimizers")
#: the runtime sits under the commands that run experiments and imports none of them
RUNTIME, COMMANDS = "experiments.runtime", ("experiments.leaderboard", "experiments.paper")


def _tree_modules(root: pathlib.Path, packages) -> dict[str, pathlib.Path]:
    """Module name -> file, for every module of ``packages`` under ``root``."""
    out = {}
    for package in packages:
        for p in sorted((root / package).rglob("*.py")):
            parts = list(p.relative_to(root).with_suffix("").parts)
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def _targets(mod: str, is_pkg: bool, node, modules) -> set[str]:
    """The modules of the tree that one import statement of ``mod`` names."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
        return {n for n in names if n in modules}
    pkg = mod if is_pkg else mod.rpartition(".")[0]
    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1] if node.level else []
    full = ".".join(base + ([node.module] if node.module else []))
    subs = {f"{full}.{a.name}" for a in node.names} & set(modules)
    # ``from pkg import sub`` names the submodule; any other name comes from pkg itself
    whole = {full} if full in modules and len(subs) < len(node.names) else set()
    return subs | whole


def import_graph(root: pathlib.Path, packages) -> tuple[dict[str, set[str]], dict]:
    """(module -> the modules of the tree it imports, module -> file). Every ``import`` and
    ``from ... import`` statement anywhere in a module counts: at module level, inside
    functions, under ``if TYPE_CHECKING``; relative imports are resolved. Calls of
    ``importlib.import_module`` are not statements and do not count."""
    modules = _tree_modules(root, packages)
    graph = {}
    for mod, path in modules.items():
        is_pkg = path.name == "__init__.py"
        graph[mod] = set().union(*(
            _targets(mod, is_pkg, node, modules) for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, (ast.Import, ast.ImportFrom)))) - {mod}
    return graph, modules


def import_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (the modules that import
    each other, directly or around a circle), each sorted; Tarjan's algorithm, iterative."""
    index, low, on, stack, comps = {}, {}, set(), [], []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while not comp or comp[-1] != v:
                        comp.append(stack.pop())
                        on.discard(comp[-1])
                    if len(comp) > 1:
                        comps.append(set(comp))
            elif w not in index:
                index[w] = low[w] = len(index)
                stack.append(w)
                on.add(w)
                work.append((w, iter(sorted(graph[w]))))
            elif w in on:
                low[v] = min(low[v], index[w])
    return sorted(sorted(comp) for comp in comps)


def _circle_through(graph, comp: list[str]) -> list[str]:
    """A shortest circle from the component's first module back to it, inside the component."""
    first, comp = comp[0], set(comp)
    paths, seen = [[first]], {first}
    while paths:
        path = paths.pop(0)
        for w in sorted(graph[path[-1]] & comp):
            if w == first:
                return path + [first]
            if w not in seen:
                seen.add(w)
                paths.append(path + [w])
    raise AssertionError(f"{sorted(comp)} is not strongly connected")


def _reachable(graph, start: str) -> dict[str, list[str]]:
    """Every module ``start`` imports directly or through others -> one import chain to it."""
    chains, todo = {start: [start]}, [start]
    while todo:
        v = todo.pop(0)
        for w in sorted(graph[v]):
            if w not in chains:
                chains[w] = chains[v] + [w]
                todo.append(w)
    return chains


def _describe(graph, modules, comp: list[str]) -> str:
    def file(m):
        return str(modules[m].relative_to(ROOT))
    return (f"{', '.join(file(m) for m in comp)} (e.g. "
            f"{' -> '.join(file(m) for m in _circle_through(graph, comp))})")


@pytest.mark.parametrize("package", CIRCLE_FREE)
def test_no_import_circle(package):
    """No circle among the modules of ``package`` (one of :data:`CIRCLE_FREE`).

    A circle is a cycle in the graph of :func:`import_graph` restricted to the package.
    ``from pkg import sub`` (``sub`` a submodule) is an arrow to ``pkg.sub`` only; any other
    name imported from ``pkg`` is an arrow to ``pkg/__init__.py``. Importing ``pkg.sub`` runs
    ``pkg/__init__.py`` first, but that implicit arrow is not drawn: a package that re-exports
    its submodules (``__init__`` importing them) is not a circle; it becomes one only when a
    submodule imports the package back (``from . import name``, ``import pkg``) for a name
    ``__init__`` defines or re-exports.
    """
    graph, modules = import_graph(ROOT, [package])
    assert len(modules) >= 5, modules
    circles = [_describe(graph, modules, c) for c in import_circles(graph)]
    assert circles == [], "import circles (files importing each other):\n" + "\n".join(circles)


def test_the_runtime_imports_no_command():
    """``experiments/runtime/`` reaches neither the leaderboard nor the paper, directly or
    through other modules of ``experiments``."""
    graph, modules = import_graph(ROOT, ["experiments"])
    runtime = sorted(m for m in modules if m == RUNTIME or m.startswith(RUNTIME + "."))
    assert runtime, "experiments/runtime/ has no module"
    bad = [" -> ".join(chain) for m in runtime for w, chain in _reachable(graph, m).items()
           if any(w == c or w.startswith(c + ".") for c in COMMANDS)]
    assert bad == []


def _write(root: pathlib.Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


def test_the_circle_check_sees_circles_and_spares_a_re_exporting_package(tmp_path):
    _write(tmp_path, {
        "pk/__init__.py": "from .a import f\nfrom .b import g\nimport numpy\n",
        "pk/a.py": "from pk.b import g\n",          # pk.a -> pk.b, absolute
        "pk/b.py": "import os\n",
        "pk/sub/__init__.py": "",
        "pk/sub/c.py": "def f():\n    from ..sub import d\n",   # inside a function, relative
        "pk/sub/d.py": "from .e import x\n",
        "pk/sub/e.py": "import pk.sub.c\n",
        "pk/loop.py": "from . import name_in_init\n",     # imports the package back
    })
    graph, modules = import_graph(tmp_path, ["pk"])
    assert graph["pk"] == {"pk.a", "pk.b"}
    assert graph["pk.a"] == {"pk.b"} and graph["pk.b"] == set()
    assert graph["pk.sub.c"] == {"pk.sub.d"} and graph["pk.loop"] == {"pk"}
    assert import_circles(graph) == [["pk.sub.c", "pk.sub.d", "pk.sub.e"]]
    assert _circle_through(graph, ["pk.sub.c", "pk.sub.d", "pk.sub.e"]) == [
        "pk.sub.c", "pk.sub.d", "pk.sub.e", "pk.sub.c"]
    (tmp_path / "pk/b.py").write_text("from . import f\n")     # b imports pk back: a circle
    graph, _ = import_graph(tmp_path, ["pk"])
    assert import_circles(graph) == [["pk", "pk.a", "pk.b"], ["pk.sub.c", "pk.sub.d", "pk.sub.e"]]
    assert _circle_through(graph, ["pk", "pk.a", "pk.b"]) == ["pk", "pk.b", "pk"]


def test_the_runtime_check_follows_chains(tmp_path):
    _write(tmp_path, {"ex/__init__.py": "", "ex/runtime/__init__.py": "from . import store\n",
                      "ex/runtime/store.py": "from ex.util import x\n",
                      "ex/util.py": "def f():\n    import ex.paper.cli\n",
                      "ex/paper/__init__.py": "", "ex/paper/cli.py": ""})
    graph, _ = import_graph(tmp_path, ["ex"])
    assert _reachable(graph, "ex.runtime")["ex.paper.cli"] == [
        "ex.runtime", "ex.runtime.store", "ex.util", "ex.paper.cli"]
