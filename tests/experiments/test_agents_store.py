"""The store's policies table: a policy row's distribution columns round-trip, and a store
written before they existed still opens (read-only: as it is, the new columns None; for
writing: upgraded in place, its old rows kept) and merges."""
from __future__ import annotations

import dataclasses
import hashlib
import os

import pytest

from experiments.runtime import store as S
from experiments.runtime.store import schema
from tests.experiments.lb_helpers import table, v1_store

NEW = ["heldout_median", "heldout_q25", "heldout_q75", "lost_share", "peak_torque",
       "base_heldout_cost", "base_heldout_median", "base_lost_share", "wilcoxon_p", "wins"]
POLICY_COLUMNS = [c for c, _ in schema.POLICY_COLUMNS]


def _old_store(path):
    """A store as an earlier quad-att-env wrote it: marker, schema 1, every table, and the
    policies table without the distribution columns, holding one row."""
    v1_store(path, "INSERT INTO policies (policy_id, agent, mode, task, heldout_hash, "
                   "heldout_cost, heldout_episodes, status) VALUES ('old', 'm:f', 'gains', "
                   "'paper-step', 'h', 0.5, 32, 'done')")


def _digest(path) -> str:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def _row(pid, **kw):
    return {"policy_id": pid, "agent": "m:g", "mode": "residual", "task": "paper-step",
            "heldout_hash": "h", "heldout_cost": 0.25, "heldout_episodes": 32, "status": "done",
            "heldout_median": 0.2, "heldout_q25": 0.1, "heldout_q75": 0.3, "lost_share": 0.0625,
            "peak_torque": [1.5, 0.25, 0.125], "base_heldout_cost": 0.5,
            "base_heldout_median": 0.45, "base_lost_share": 0.125, "wilcoxon_p": 0.0031,
            "wins": 27, **kw}


def test_a_policy_row_round_trips_every_column(tmp_path):
    with S.Store(str(tmp_path / "s.db")) as st:
        st.put_policy(_row("p"))
        st.put_policy(_row("z", mode="residual", wilcoxon_p=None, wins=0, peak_torque=None))
        got = {p.policy_id: p for p in st.policies()}
    assert dataclasses.asdict(got["p"]) == {**dict.fromkeys(POLICY_COLUMNS), **_row("p")}
    assert isinstance(got["p"], S.PolicyRow) and got["p"] == S.PolicyRow(**_row("p"))
    assert got["z"].wilcoxon_p is None and got["z"].peak_torque is None
    assert table(str(tmp_path / "s.db"), "SELECT peak_torque, typeof(wins) FROM policies "
                                         "WHERE policy_id='p'") == [("[1.5, 0.25, 0.125]",
                                                                     "integer")]


def test_an_old_store_opens_read_only_as_it_is(tmp_path):
    db = str(tmp_path / "old.db")
    _old_store(db)
    assert S.inspect(db) == "upgrade"
    before = _digest(db)
    with S.Store(db, readonly=True) as st:
        (p,) = st.policies()
        assert st.schema_version() == 1
    assert (p.policy_id, p.heldout_cost, p.status) == ("old", 0.5, "done")
    assert all(getattr(p, c) is None for c in NEW)
    assert _digest(db) == before                     # a reader added nothing
    with S.Store(db, readonly=True) as st, pytest.raises(S.StoreError, match="read-only"):
        st.put_policy(_row("x"))


def test_an_old_store_is_upgraded_in_place_for_writing(tmp_path):
    db = str(tmp_path / "old.db")
    _old_store(db)
    with S.Store(db) as st:
        st.put_policy(_row("new"))
        got = {p.policy_id: p for p in st.policies()}
    cols = [c[1] for c in table(db, "PRAGMA table_info(policies)")]
    assert cols == POLICY_COLUMNS                    # the old ones first, the new appended
    assert got["old"].heldout_cost == 0.5 and all(getattr(got["old"], c) is None for c in NEW)
    assert got["new"].peak_torque == [1.5, 0.25, 0.125] and got["new"].wins == 27
    assert S.inspect(db) == "ours"
    size, mtime = os.path.getsize(db), os.stat(db).st_mtime_ns
    S.Store(db).close()                              # an upgraded store: opening writes nothing
    assert (os.path.getsize(db), os.stat(db).st_mtime_ns) == (size, mtime)
    assert table(db, "SELECT version FROM schema") == [(S.SCHEMA_VERSION,)]


def test_an_old_store_merges_into_a_new_one(tmp_path):
    old, new = str(tmp_path / "old.db"), str(tmp_path / "new.db")
    _old_store(old)
    with S.Store(old, readonly=True) as other, S.Store(new) as st:
        st.put_policy(_row("p"))
        got = st.merge_from(other)
        pols = {p.policy_id: p for p in st.policies()}
    assert got["policies"] == 1 and not got["conflicts"]
    assert set(pols) == {"old", "p"} and all(getattr(pols["old"], c) is None for c in NEW)
    assert pols["p"].wilcoxon_p == 0.0031
    # the other way: opening the old store to write upgrades it, then it takes the row
    with S.Store(new, readonly=True) as other, S.Store(old) as st:
        assert st.merge_from(other)["policies"] == 1
        assert {p.policy_id: p.wins for p in st.policies()} == {"old": None, "p": 27}
