"""Reaching a shared Dask cluster safely (``experiments/runtime/cluster.py``): the address rule
(plain tcp:// only on loopback unless --dask-insecure; tls:// with --dask-security) decided on
the parsed address before any connection; a port that is not a Dask scheduler, or speaks the
other protocol, is exit 2 naming the address; a plan through a real TLS scheduler and worker
equals the serial run, and a client without the cluster's certificates is refused.

Nothing here contacts an address off this machine: the rule's refusals run with
``distributed.Client`` and ``socket.connect`` replaced by functions that fail the test; servers
listen on 127.0.0.1 only."""
from __future__ import annotations

import os
import shutil
import socket
import threading

import pytest

from experiments.cli import main
from experiments.runtime import cluster
from tests.experiments import tls_helpers as T
from tests.experiments.lb_helpers import rows_of, table

pytest.importorskip("dask.distributed")

START_S = 300   # a cold scheduler and worker on a loaded 2-core machine
PLAN = ["--plan", "quick", "--tasks", "paper-step", "--optimizers", "random", "--runs", "2",
        "--budget", "30", "--quiet"]
REFUSED = ["tcp://0.0.0.0:8786", "tcp://10.1.2.3:8786", "tcp://example.org:8786",
           "example.org:8786"]
LOOPBACK = ["tcp://127.0.0.1:1", "tcp://127.8.9.10:1", "tcp://localhost:1", "tcp://[::1]:1",
            "localhost:1"]


class ConnectionTried(BaseException):
    """Raised by :func:`no_connection`'s guards: a BaseException, so that neither the CLI
    (ValueError: exit 2) nor the handshake's ``except Exception`` turns it into a message."""


@pytest.fixture
def no_connection(monkeypatch):
    """Any Dask client or socket connection in the test fails it."""
    import distributed

    def refuse(*a, **k):
        raise ConnectionTried(f"a connection was tried: {a[1:]!r}")

    monkeypatch.setattr(distributed.Client, "__init__", refuse)
    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "connect_ex", refuse)


def lb(tmp_path, *args):
    db = str(tmp_path / "s.db")
    rc = main(["leaderboard", *PLAN, "--store", db, "--out", str(tmp_path / "o"), *args])
    return rc, db


def no_runs(db) -> bool:
    return not os.path.exists(db) or table(db, "SELECT COUNT(*) FROM runs") == [(0,)]


# ------------------------------------------------------------------------------------------------
# the address rule, on the parsed address
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("address", REFUSED)
def test_plain_tcp_off_loopback_is_refused_before_any_connection(address, tmp_path, capsys,
                                                                   no_connection):
    rc, db = lb(tmp_path, "--dask", address)
    err = capsys.readouterr().err
    assert rc == 2, err
    full = address if "://" in address else f"tcp://{address}"
    assert f"--dask '{full}' refused" in err
    assert "anyone who can reach that port runs code as the workers' user" in err
    assert "--dask-security CA,CERT,KEY" in err and "--dask-insecure" in err
    assert "Traceback" not in err and no_runs(db)


@pytest.mark.parametrize("address", REFUSED)
def test_insecure_lets_plain_tcp_off_loopback_through_the_rule(address, no_connection):
    full = address if "://" in address else f"tcp://{address}"
    assert cluster.check_address(address, insecure=True) == full
    with pytest.raises(ValueError, match="refused"):
        cluster.check_address(address)


@pytest.mark.parametrize("address", LOOPBACK)
def test_loopback_passes_the_rule(address, no_connection):
    full = address if "://" in address else f"tcp://{address}"
    assert cluster.check_address(address) == full


@pytest.mark.parametrize("host, loopback", [
    ("127.0.0.1", True), ("127.255.0.3", True), ("::1", True), ("[::1]", True),
    ("localhost", True), ("LOCALHOST", True), ("0.0.0.0", False), ("128.0.0.1", False),
    ("::", False), ("10.1.2.3", False), ("localhost.example.org", False), ("", False)])
def test_is_loopback_reads_literals_and_never_resolves(host, loopback, no_connection):
    assert cluster.is_loopback(host) is loopback


def test_loopback_that_answers_nothing_fails_on_connecting_not_on_the_rule():
    with pytest.raises(ValueError) as e:
        cluster.connect_dask("tcp://127.0.0.1:1", timeout=0.5)
    msg = str(e.value)
    assert "nothing at 'tcp://127.0.0.1:1' answered as a Dask scheduler" in msg
    assert "refused:" not in msg and "ConnectionRefusedError" in msg


@pytest.mark.parametrize("address, tls, needle", [
    ("tls://10.1.2.3:8786", False, "is TLS: give the client's certificates, --dask-security"),
    ("tcp://127.0.0.1:8786", True, "plain tcp:// would not use the certificates; give "
                                   "tls://127.0.0.1:8786"),
    ("ws://127.0.0.1:8786", False, "scheme 'ws' is not allowed; allowed: tcp://, tls://"),
    ("inproc://127.0.0.1/1/2", False, "scheme 'inproc' is not allowed"),
    ("tcp://127.0.0.1:http", False, "is not a scheduler address"),
    ("   ", False, "give a scheduler address"),
])
def test_scheme_and_security_mismatches_are_refused(address, tls, needle, no_connection):
    with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(".", r"\.")):
        cluster.check_address(address, tls=tls)


def test_tls_rule_and_security_are_decided_before_connecting(tmp_path, capsys, no_connection):
    if not shutil.which("openssl"):
        pytest.skip("no openssl command to make test certificates")
    certs = ",".join(T.make_certs(tmp_path))
    rc, db = lb(tmp_path, "--dask", "tcp://127.0.0.1:1", "--dask-security", certs)
    err = capsys.readouterr().err
    assert rc == 2 and "plain tcp:// would not use the certificates" in err, err
    rc, db = lb(tmp_path, "--dask", "tls://127.0.0.1:1")
    err = capsys.readouterr().err
    assert rc == 2 and "'tls://127.0.0.1:1' is TLS: give the client's certificates" in err
    assert no_runs(db)
    with pytest.raises(ValueError, match="not a local cluster"):
        cluster.connect_dask(local=1, insecure=True)


def test_a_key_that_is_not_the_certificates_is_refused_before_connecting(tmp_path,
                                                                        no_connection):
    if not shutil.which("openssl"):
        pytest.skip("no openssl command to make test certificates")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    ca, cert, _ = T.make_certs(tmp_path / "a")
    _, _, other_key = T.make_certs(tmp_path / "b")
    with pytest.raises(ValueError, match="no TLS context from these files.*KEY_VALUES_MISMATCH"):
        cluster.connect_dask("tls://127.0.0.1:1", security=(ca, cert, other_key))


@pytest.mark.parametrize("value, needle", [
    ("a.pem,b.pem", "needs three PEM paths CA,CERT,KEY, got 'a.pem,b.pem' (2 path(s))"),
    ("a,b,c,d", "(4 path(s))"),
    ("<ca>,,<ca>", "needs three PEM paths"),
    ("<missing>,<ca>,<ca>", "CA '<missing>' cannot be read (No such file or directory)"),
    ("<ca>,<notpem>,<ca>", "CERT '<notpem>' is not a PEM file"),
    ("<ca>,<ca>,<dir>", "KEY '<dir>' cannot be read (Is a directory)"),
])
def test_bad_dask_security_exits_2_at_parsing(value, needle, tmp_path, capsys, no_connection):
    (tmp_path / "ca.pem").write_text("-----BEGIN CERTIFICATE-----\nx\n-----END CERTIFICATE-----\n")
    (tmp_path / "not.pem").write_text("hello\n")
    paths = {"<ca>": tmp_path / "ca.pem", "<notpem>": tmp_path / "not.pem", "<dir>": tmp_path,
             "<missing>": tmp_path / "missing.pem"}
    for k, v in paths.items():
        value, needle = value.replace(k, str(v)), needle.replace(k, str(v))
    rc, db = lb(tmp_path, "--dask", "tls://127.0.0.1:1", "--dask-security", value)
    err = capsys.readouterr().err
    assert rc == 2 and "error: argument --dask-security: " in err and needle in err, err
    assert not os.path.exists(db)                      # refused before the store is opened


# ------------------------------------------------------------------------------------------------
# a port that is not a Dask scheduler
# ------------------------------------------------------------------------------------------------
def test_a_server_answering_http_400_is_exit_2_naming_the_address(tmp_path, capsys):
    with T.plain_server(T.HTTP_400) as port:
        rc, db = lb(tmp_path, "--dask", f"tcp://127.0.0.1:{port}")
    out, err = capsys.readouterr()
    assert rc == 2, err
    assert f"nothing at 'tcp://127.0.0.1:{port}' answered as a Dask scheduler" in err
    assert "expected a dask scheduler speaking plain TCP" in err
    assert "Traceback" not in out + err and no_runs(db)


@pytest.mark.parametrize("reply", [b"", None, b"\x01" + b"\x00" * 7 + b"garbage"],
                         ids=["hangs-up", "silent", "short-frame"])
def test_a_server_that_is_not_dask_is_a_value_error_within_the_timeout(reply):
    got = []

    def connect():
        try:
            cluster.connect_dask(f"tcp://127.0.0.1:{port}", timeout=1.0)
        except ValueError as exc:
            got.append(str(exc))

    with T.plain_server(reply) as port:
        t = threading.Thread(target=connect, daemon=True)
        t.start()
        t.join(120)                     # a hang guard, far above the 1 s (+1 s) deadline
    assert not t.is_alive(), "connect_dask hung on a server that is not Dask"
    assert len(got) == 1 and f"nothing at 'tcp://127.0.0.1:{port}' answered" in got[0]


def test_a_tls_client_against_a_plain_server_is_a_value_error(tmp_path):
    if not shutil.which("openssl"):
        pytest.skip("no openssl command to make test certificates")
    certs = T.make_certs(tmp_path)
    with T.plain_server(T.HTTP_400) as port:
        with pytest.raises(ValueError) as e:
            cluster.connect_dask(f"tls://127.0.0.1:{port}", timeout=1.0, security=certs)
    msg = str(e.value)
    assert f"nothing at 'tls://127.0.0.1:{port}' answered as a Dask scheduler" in msg
    assert "SSL" in msg and "expected a dask scheduler speaking TLS" in msg


# ------------------------------------------------------------------------------------------------
# a real TLS cluster
# ------------------------------------------------------------------------------------------------
@pytest.fixture
def tls_cluster(tmp_path):
    """``(cluster, certs)``: a TLS scheduler and one worker on 127.0.0.1, with a fresh CA;
    every process stopped by pid at the end, also when the test fails."""
    if not shutil.which("openssl"):
        pytest.skip("no openssl command to make test certificates")
    (tmp_path / "certs").mkdir()
    (tmp_path / "cluster").mkdir()
    certs = T.make_certs(tmp_path / "certs")
    c = T.TLSCluster(tmp_path / "cluster", certs, workers=1)
    try:
        yield c, certs
    finally:
        assert c.stop() == []


def test_the_plan_through_a_tls_cluster_equals_the_serial_run(tls_cluster, tmp_path, capsys):
    c, certs = tls_cluster
    serial = str(tmp_path / "serial.db")
    assert main(["leaderboard", *PLAN, "--workers", "1", "--store", serial,
                 "--out", str(tmp_path / "o1")]) == 0
    c.client(1, START_S).close()
    db = str(tmp_path / "tls.db")
    assert main(["leaderboard", *PLAN, "--dask", c.address, "--dask-security", ",".join(certs),
                 "--store", db, "--out", str(tmp_path / "o2")]) == 0, c.log_text()
    out = capsys.readouterr().out
    assert f"running on Dask, 1 worker(s) on the scheduler {c.address}" in out
    assert len(rows_of(serial)) == 2 and rows_of(db) == rows_of(serial)


def test_a_tls_cluster_refuses_a_client_without_its_certificates(tls_cluster, tmp_path,
                                                                 capsys):
    c, _ = tls_cluster
    (tmp_path / "other").mkdir()
    other = ",".join(T.make_certs(tmp_path / "other", "other"))
    c.client(1, START_S).close()
    port = c.address.rsplit(":", 1)[1]
    cases = [                                          # (args, what the message says)
        (["--dask", c.address], [f"--dask '{c.address}' is TLS: give the client's "
                                 f"certificates, --dask-security CA,CERT,KEY"]),
        (["--dask", c.address, "--dask-security", other],
         [f"nothing at '{c.address}' answered as a Dask scheduler",
          "TLS certificate does not match", "expected a dask scheduler speaking TLS"]),
        (["--dask", f"tcp://127.0.0.1:{port}"],
         [f"nothing at 'tcp://127.0.0.1:{port}' answered as a Dask scheduler",
          "a TLS scheduler is tls:// with --dask-security"]),
    ]
    for args, needles in cases:
        rc, db = lb(tmp_path, *args)
        out, err = capsys.readouterr()
        assert rc == 2 and all(n in err for n in needles), (args, err)
        assert "Traceback" not in out + err and no_runs(db)
    with c.client(1, START_S) as ok:                   # the cluster itself is unharmed
        assert len(ok.scheduler_info()["workers"]) == 1


def test_a_tls_client_against_a_plain_dask_scheduler_is_exit_2(dask_cluster, tmp_path, capsys):
    if not shutil.which("openssl"):
        pytest.skip("no openssl command to make test certificates")
    plain = dask_cluster(workers=0)
    T.client_when_up(plain.address, None, START_S).close()
    certs = ",".join(T.make_certs(tmp_path))
    tls = plain.address.replace("tcp://", "tls://")
    rc, db = lb(tmp_path, "--dask", tls, "--dask-security", certs)
    out, err = capsys.readouterr()
    assert rc == 2, err
    assert f"nothing at '{tls}' answered as a Dask scheduler" in err and "SSL" in err
    assert "Traceback" not in out + err and no_runs(db)
    assert plain.stop() == []
