"""The shape of experiments/: only the store speaks SQL (in its package, only storage.py), and
functions stay short.

Scanned statically over every ``.py`` under ``experiments/``. Files another branch is
rewriting right now are listed in PENDING with the rule they still break; a listed file that
no longer breaks it fails the test, so the list only shrinks (the integrator empties it at
merge).
"""
from __future__ import annotations

import ast
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
STORE = "experiments/runtime/store/storage.py"
STORE_PACKAGE = "experiments/runtime/store/"
SQL = re.compile(r"\b(SELECT|INSERT|CREATE TABLE|PRAGMA)\b")
MAX_LINES = 60
#: rule -> files allowed to break it until their rewrite lands (being split, see branch report)
PENDING = {
    "sql": set(),
    "length": set(),
}


def _files():
    files = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "experiments").rglob("*.py"))
    assert STORE in files and len(files) >= 15
    return files


def sql_in(path: pathlib.Path) -> list[str]:
    """SQL keywords in string literals, ``.execute(`` calls and ``.db`` (a store's connection)
    attributes of one file."""
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            found += [f"{node.lineno}: {m}" for m in SQL.findall(node.value)]
        elif isinstance(node, ast.Attribute) and node.attr in ("execute", "executemany", "db"):
            found.append(f"{node.lineno}: .{node.attr}")
    return found


def long_functions(path: pathlib.Path) -> list[str]:
    tree = ast.parse(path.read_text())
    return [f"{n.name} ({n.end_lineno - n.lineno + 1} lines)" for n in ast.walk(tree)
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
            and n.end_lineno - n.lineno + 1 > MAX_LINES]


@pytest.mark.parametrize("rule, check", [("sql", sql_in), ("length", long_functions)])
def test_rule_holds_outside_the_pending_files(rule, check):
    allowed = PENDING[rule] | ({STORE} if rule == "sql" else set())
    bad = {f: check(ROOT / f) for f in _files() if f not in allowed}
    assert {f: v for f, v in bad.items() if v} == {}
    for f in PENDING[rule]:
        assert check(ROOT / f), f"{f} no longer breaks {rule!r}: remove it from PENDING"


def test_the_env_package_keeps_the_ceiling_too():
    """The 60-line ceiling holds in the core's env package (quad_att_env/env/) as well."""
    files = sorted((ROOT / "quad_att_env" / "env").glob("*.py"))
    assert len(files) >= 5
    assert {f.name: long_functions(f) for f in files if long_functions(f)} == {}


def test_the_store_is_where_the_sql_is():
    assert len(sql_in(ROOT / STORE)) >= 10
    rest = [f for f in _files() if f.startswith(STORE_PACKAGE) and f != STORE]
    assert len(rest) >= 5                         # schema, rows, lock, errors, recognize, ...
    assert {f: sql_in(ROOT / f) for f in rest if sql_in(ROOT / f)} == {}


def test_the_checks_see_what_they_look_for(tmp_path):
    p = tmp_path / "m.py"
    p.write_text('def f(store):\n    q = "SELECT x FROM t"\n    return store.db.execute(q)\n'
                 + "def g():\n" + "    pass\n" * MAX_LINES)
    assert sql_in(p) == ["2: SELECT", "3: .execute", "3: .db"]
    assert long_functions(p) == [f"g ({MAX_LINES + 1} lines)"]
