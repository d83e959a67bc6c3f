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
