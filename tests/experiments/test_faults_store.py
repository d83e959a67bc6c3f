"""The store's faults: another program's SQLite file, a file that is not SQLite, a truncated or
corrupted store, a newer schema, a read-only file system, a full disk during a commit - each
exit 2 with a message naming the file, its bytes unchanged; two coordinators on one store (the
second refused, a dead one's lock taken over); --check-store, --merge, --backup."""
from __future__ import annotations

import os
import shutil
import signal
import sqlite3
import subprocess
import sys

import pytest

from experiments.cli import main
from experiments.runtime import store
from experiments.runtime.store import storage
from tests.experiments import fault_helpers as F
from tests.experiments.lb_helpers import beside, digest, table

ROOT = F.ROOT
# one cell of the quick plan; MORE adds a second run of the same task (its refs are stored)
ONE = ["--plan", "quick", "--tasks", "paper-step", "--optimizers", "random", "--budget", "10",
       "--workers", "1", "--quiet"]
MORE = [*ONE, "--runs", "2"]


def lb(*args) -> int:
    return main(["leaderboard", *args])




@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A finished store of ONE (run 1 of 1), checkpointed and closed."""
    d = tmp_path_factory.mktemp("base")
    db = str(d / "base.db")
    assert lb(*ONE, "--runs", "1", "--store", db, "--out", str(d / "o")) == 0
    assert beside(db) == []
    return db


def copy_of(base, tmp_path, name="s.db") -> str:
    dst = str(tmp_path / name)
    shutil.copy(base, dst)
    return dst


# ------------------------------------------------------------------------------------------------
# files that are not (usable) stores: refused before anything is written
# ------------------------------------------------------------------------------------------------
def _foreign(path, base):
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE t (x INTEGER)")
    con.execute("INSERT INTO t VALUES (42)")
    con.commit()
    con.close()


def _garbage(path, base):
    with open(path, "wb") as fh:
        fh.write(b"not a database, just some bytes\n" * 100)


def _truncated(path, base):
    shutil.copy(base, path)
    os.truncate(path, os.path.getsize(path) // 2)


def _corrupted(path, base):
    shutil.copy(base, path)
    with open(path, "r+b") as fh:               # scribble over a b-tree page's cell pointers
        fh.seek(2 * 4096 + 8)
        fh.write(b"\xff" * 200)


def _newer(path, base):
    shutil.copy(base, path)
    con = sqlite3.connect(path)
    con.execute("UPDATE schema SET version = ?", (store.SCHEMA_VERSION + 1,))
    con.commit()
    con.close()


@pytest.mark.parametrize("make, needle", [
    (_foreign, "an SQLite database of another program (tables ['t']"),
    (_garbage, "is not an SQLite file"),
    (_truncated, "is damaged (SQLite"),
    (_corrupted, "is damaged (SQLite"),
    (_newer, f"has schema version [{store.SCHEMA_VERSION + 1}]; this quad-att-env reads and "
             f"writes only version {store.SCHEMA_VERSION}; upgrade quad-att-env"),
], ids=["foreign", "garbage", "truncated", "corrupted", "newer-schema"])
@pytest.mark.parametrize("mode", ["run", "report-only", "merge-into"])
def test_a_file_that_is_not_a_usable_store_exits_2_untouched(base, tmp_path, capsys, make,
                                                             needle, mode):
    db = str(tmp_path / "x.db")
    make(db, base)
    before = digest(db)
    args = {"run": [*ONE, "--store", db, "--out", str(tmp_path / "o")],
            "report-only": [*ONE, "--store", db, "--out", str(tmp_path / "o"), "--report-only"],
            "merge-into": ["--store", db, "--merge", base]}[mode]
    assert lb(*args) == 2
    err = capsys.readouterr().err
    assert needle in err and repr(db) in err and "not changed" in err
    assert digest(db) == before and beside(db) == []          # no byte, no journal, no lock


def test_a_damaged_store_given_to_merge_is_refused_and_the_target_is_untouched(base, tmp_path,
                                                                             capsys):
    bad, target = str(tmp_path / "bad.db"), copy_of(base, tmp_path, "t.db")
    _truncated(bad, base)
    before = digest(target), digest(bad)
    assert lb("--store", target, "--merge", bad) == 2
    assert "is damaged" in capsys.readouterr().err
    assert (digest(target), digest(bad)) == before


def test_check_store_reports_integrity_and_consistency(base, tmp_path, capsys):
    db = copy_of(base, tmp_path)
    assert lb("--check-store", "--store", db) == 0
    assert "1 runs, integrity ok, every run consistent" in capsys.readouterr().out
    con = sqlite3.connect(db)                   # a tampered identity and an incomplete run
    con.execute("UPDATE runs SET budget = budget + 1")
    con.commit()
    con.close()
    assert lb("--check-store", "--store", db) == 1
    out = capsys.readouterr().out
    assert "its cell id does not match its spec" in out
    assert "done, but 10 evaluations of a budget of 11" in out and "1 problem(s)" not in out
    bad = str(tmp_path / "c.db")
    _corrupted(bad, base)
    before = digest(bad)
    assert lb("--check-store", "--store", bad) == 1
    assert "SQLite integrity_check:" in capsys.readouterr().out
    assert digest(bad) == before


# ------------------------------------------------------------------------------------------------
# read-only and full file systems (a tmpfs in a private mount namespace), and the commit hook
# ------------------------------------------------------------------------------------------------
def _unshare_ok() -> bool:
    if shutil.which("unshare") is None:
        return False
    r = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                       capture_output=True, timeout=60)
    return r.returncode == 0


needs_mount = pytest.mark.skipif(not _unshare_ok(), reason="needs unshare -rm and tmpfs mounts")


def in_tmpfs(tmp_path, setup: str, args, size="4m"):
    """Run ``quadatt leaderboard ARGS`` with the store on a fresh tmpfs at tmp_path/m in a
    private mount namespace (gone with it); ``setup`` (sh) prepares it. Returns (rc, stdout,
    stderr, sha256 of the store before, after) - the store is $M/s.db."""
    m = tmp_path / "m"
    m.mkdir()
    py = " ".join([sys.executable, "-m", "experiments.cli", "leaderboard", *args])
    script = (f"set -e; M={m}; mount -t tmpfs -o size={size} tmpfs $M; {setup}; "
              f"sha256sum $M/s.db > {tmp_path}/before; set +e; "
              f"{py} --store $M/s.db > {tmp_path}/stdout 2> {tmp_path}/stderr; "
              f"echo $? > {tmp_path}/rc; sha256sum $M/s.db > {tmp_path}/after; "
              f"ls $M > {tmp_path}/ls")
    r = subprocess.run(["unshare", "-rm", "sh", "-c", script], cwd=ROOT, timeout=900,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr

    def read(n):
        return (tmp_path / n).read_text()

    return (int(read("rc")), read("stdout"), read("stderr"), read("before").split()[0],
            read("after").split()[0], read("ls").split())


@needs_mount
def test_a_store_on_a_read_only_file_system_exits_2_untouched(base, tmp_path):
    rc, out, err, before, after, files = in_tmpfs(
        tmp_path, f"cp {base} $M/s.db; mount -o remount,ro $M",
        [*MORE, "--out", str(tmp_path / "o")])
    assert rc == 2 and "read-only" in err and "s.db" in err, err
    assert before == after and files == ["s.db"]
    # --report-only reads it as it is
    again = tmp_path / "again"
    again.mkdir()
    rc, out, err, before, after, files = in_tmpfs(
        again, f"cp {base} $M/s.db; mount -o remount,ro $M",
        [*ONE, "--runs", "1", "--out", str(tmp_path / "o2"), "--report-only"])
    assert rc == 0, err
    assert before == after and "1 done, 0 failed, 0 missing of 1 cells" in out


@needs_mount
def test_a_full_disk_during_a_commit_exits_2_and_overwrites_nothing(base, tmp_path):
    # fill the tmpfs, then free 40 KiB: the lock (1 page) and the WAL index (32 KiB) fit, the
    # WAL frames of the next cell's commit do not
    setup = (f"cp {base} $M/s.db; dd if=/dev/zero of=$M/fill bs=4096 2>/dev/null || true; "
             f"truncate -s -40K $M/fill")
    rc, out, err, before, after, files = in_tmpfs(tmp_path, setup,
                                                  [*MORE, "--out", str(tmp_path / "o")])
    assert rc == 2, (out, err)
    assert "1 cells already stored, 1 to run" in out            # it failed storing a cell
    assert "the disk is full" in err and "s.db" in err and "finished cells are kept" in err
    assert before == after and sorted(files) == ["fill", "s.db"]


def test_a_failed_commit_exits_2_keeps_what_was_stored_and_a_rerun_completes(base, tmp_path,
                                                                           monkeypatch, capsys):
    db = copy_of(base, tmp_path)
    before = digest(db)

    def full(db_):
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(storage, "_commit", full)   # the documented test hook
    assert lb(*MORE, "--store", db, "--out", str(tmp_path / "o")) == 2
    err = capsys.readouterr().err
    assert f"store {db!r}: the disk is full (database or disk is full)" in err
    assert "the write was rolled back" in err and "finished cells are kept" in err
    assert digest(db) == before and beside(db) == []
    monkeypatch.undo()
    assert lb(*MORE, "--store", db, "--out", str(tmp_path / "o")) == 0
    assert table(db, "SELECT COUNT(*), SUM(status = 'done') FROM runs") == [(2, 2)]


# ------------------------------------------------------------------------------------------------
# one coordinator per store
# ------------------------------------------------------------------------------------------------
def _coordinator(db, out, *extra):
    """A coordinator in its own process, its plan long enough (300 tiny cells, tens of seconds)
    to outlive what a test does beside it; the tests kill it at the end. (With 30 cells it
    could finish and release its lock while a reader ran beside it.)"""
    return subprocess.Popen([sys.executable, "-m", "experiments.cli", "leaderboard", *ONE,
                             "--runs", "300", "--store", db, "--out", out, *extra], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def test_a_second_coordinator_is_refused_naming_the_first_and_readers_go_on(base, tmp_path,
                                                                          capsys):
    db = copy_of(base, tmp_path)
    first = _coordinator(db, str(tmp_path / "o1"))
    try:
        owner = F.wait_for(lambda: F.lock_owner(db), 300, "the first coordinator's lock")
        assert owner["pid"] == first.pid
        F.wait_for(lambda: first.poll() is not None or table(
            db, "SELECT COUNT(*) FROM runs")[0][0] >= 2, 300, "a run stored by the first")
        assert first.poll() is None, first.stderr.read()
        assert lb(*MORE, "--store", db, "--out", str(tmp_path / "o2")) == 2
        err = capsys.readouterr().err
        assert f"store {db!r} is being written by another coordinator: pid {first.pid} on host "\
               f"{owner['host']}, started {owner['started']}" in err
        assert "--report-only" in err
        # a reader is never refused and never blocks the writer
        assert lb(*ONE, "--runs", "30", "--store", db, "--out", str(tmp_path / "o3"),
                  "--report-only") == 0
        assert F.lock_owner(db) == owner
        n = table(db, "SELECT COUNT(*) FROM runs")[0][0]
        F.wait_for(lambda: first.poll() is not None or table(
            db, "SELECT COUNT(*) FROM runs")[0][0] > n, 300, "the writer to go on")
    finally:
        first.kill()
        first.wait(60)
    assert not F.alive(first.pid)


def test_a_dead_coordinators_lock_is_taken_over(base, tmp_path, capsys):
    db = copy_of(base, tmp_path)
    first = _coordinator(db, str(tmp_path / "o1"))
    try:
        owner = F.wait_for(lambda: F.lock_owner(db), 300, "the first coordinator's lock")
        os.kill(first.pid, signal.SIGKILL)
    finally:
        first.wait(60)
    assert first.returncode == -signal.SIGKILL and not F.alive(first.pid)
    assert F.lock_owner(db) == owner                           # left behind, stale
    assert lb(*MORE, "--store", db, "--out", str(tmp_path / "o2")) == 0
    out = capsys.readouterr().out
    assert f"took over the lock {db + '.lock'!r} of pid {first.pid} on {owner['host']} " \
           f"(started {owner['started']}): that process is gone" in out
    assert F.lock_owner(db) is None and beside(db) == []        # released at the end
    assert table(db, "PRAGMA integrity_check") == [("ok",)]


def test_a_coordinator_that_lost_its_lock_writes_nothing(base, tmp_path):
    st = store.Store(copy_of(base, tmp_path))
    try:
        with st.claim():
            with open(st.path + ".lock", "w") as fh:            # another process took it over
                fh.write('{"pid": 1, "host": "elsewhere", "started": "then"}')
            with pytest.raises(store.StoreError, match="lost its lock"):
                st.put_ref("t", "h", "x", [1.0], 2.0)
        assert st.ref("t", "h", "x") is None
    finally:
        st.close()


# ------------------------------------------------------------------------------------------------
# merges and backups
# ------------------------------------------------------------------------------------------------
def test_merge_adds_the_other_stores_cells_and_refuses_differing_results(base, tmp_path,
                                                                       capsys):
    a, b = copy_of(base, tmp_path, "a.db"), str(tmp_path / "b.db")
    assert lb(*MORE, "--store", b, "--out", str(tmp_path / "ob")) == 0       # runs 0 and 1
    assert lb("--store", a, "--merge", b) == 0
    assert f"merged {b} into {a}: 1 runs, 0 references, 0 policies, 0 paper blocks" in \
        capsys.readouterr().out
    rows = lambda db: {r[0]: r[1:] for r in table(                           # noqa: E731
        db, "SELECT cell_id, status, final_cost, heldout_cost, history FROM runs")}
    assert rows(a) == rows(b) and len(rows(a)) == 2
    assert lb("--store", a, "--merge", b) == 0                               # idempotent
    assert ": 0 runs, 0 references" in capsys.readouterr().out and rows(a) == rows(b)
    # a cell both hold as done with another result: refused, ours kept
    con = sqlite3.connect(b)
    con.execute("UPDATE runs SET final_cost = final_cost * 2 WHERE run = 1")
    con.commit()
    con.close()
    before = rows(a)
    assert lb("--store", a, "--merge", b) == 1
    out = capsys.readouterr().out
    assert "refused: run " in out and "columns ['final_cost']" in out
    assert rows(a) == before


def test_backup_is_a_consistent_copy_and_never_overwrites(base, tmp_path, capsys):
    db, copy = copy_of(base, tmp_path), str(tmp_path / "copy.db")
    assert lb("--store", db, "--backup", copy) == 0
    assert table(copy, "SELECT * FROM runs") == table(db, "SELECT * FROM runs")
    before = digest(copy)
    assert lb("--store", db, "--backup", copy) == 2
    assert "exists" in capsys.readouterr().err and digest(copy) == before
