"""Helpers of the Dask security tests (``tests/experiments/test_dask_security.py``): a test CA
and certificates made with the ``openssl`` command, a plain TCP server on 127.0.0.1 that is
not Dask, and a TLS ``dask scheduler`` + ``dask worker`` (the processes of
:class:`tests.experiments.fault_helpers.Cluster`, with TLS flags)."""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import threading
from contextlib import contextmanager

from tests.experiments import fault_helpers as F

HTTP_400 = b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"


def make_certs(d, name: str = "test") -> tuple[str, str, str]:
    """``(CA, CERT, KEY)`` PEM paths in ``d``: a fresh self-signed CA and a certificate it
    signed for 127.0.0.1 / localhost, usable by servers and clients alike."""
    openssl = shutil.which("openssl")
    assert openssl, "no openssl command (the caller skips)"
    d = str(d)
    ca, ca_key = os.path.join(d, "ca.pem"), os.path.join(d, "ca.key")
    cert, key = os.path.join(d, "cert.pem"), os.path.join(d, "key.pem")
    csr, ext = os.path.join(d, "req.csr"), os.path.join(d, "ext.cnf")
    with open(ext, "w") as fh:
        fh.write("subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n"
                 "extendedKeyUsage=serverAuth,clientAuth\n")

    def run(*args):
        subprocess.run([openssl, *args], check=True, capture_output=True, timeout=120)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", ca_key, "-out", ca,
        "-days", "2", "-subj", f"/CN={name}-ca")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", csr,
        "-subj", "/CN=127.0.0.1")
    run("x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key, "-CAcreateserial",
        "-out", cert, "-days", "2", "-extfile", ext)
    return ca, cert, key


@contextmanager
def plain_server(reply: bytes | None):
    """A TCP server on 127.0.0.1 (yields its port) that reads a request and answers
    ``reply`` then hangs up (``b""``: hangs up at once; None: never answers)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    conns = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:             # closed: the test is over
                return
            conns.append(c)
            if reply is None:
                continue
            try:
                if reply:
                    c.recv(4096)
                    c.sendall(reply)
            except OSError:
                pass
            c.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        yield srv.getsockname()[1]
    finally:
        srv.close()
        for c in conns:
            c.close()
        t.join(10)


class TLSCluster(F.Cluster):
    """A ``dask scheduler`` on ``tls://127.0.0.1:PORT`` and ``workers`` ``dask worker``
    processes (no nanny), every one with ``--tls-ca-file/--tls-cert/--tls-key``, started as
    ``python -m distributed.cli.dask_*`` from the repository root; stopped by pid
    (:meth:`F.Cluster.stop`)."""

    def __init__(self, tmp, certs, workers: int = 1):
        self.tmp, self.procs, self.logs = str(tmp), [], []
        self.dask = sys.executable
        self.env = {**os.environ, "PYTHONPATH": F.ROOT + os.pathsep + os.environ.get(
            "PYTHONPATH", "")}
        self.certs = certs
        tls = ["--tls-ca-file", certs[0], "--tls-cert", certs[1], "--tls-key", certs[2]]
        port = F.free_port()
        self.address = f"tls://127.0.0.1:{port}"
        self._start("scheduler", ["-m", "distributed.cli.dask_scheduler", "--host",
                                  "127.0.0.1", "--port", str(port), "--protocol", "tls",
                                  "--no-dashboard", *tls])
        for k in range(workers):
            self._start(f"worker{k}", ["-m", "distributed.cli.dask_worker", self.address,
                                       "--host", "127.0.0.1", "--nthreads", "1",
                                       "--no-dashboard", "--no-nanny", "--name", f"w{k}",
                                       *tls])

    def client(self, n_workers: int, timeout: float = 300):
        from distributed.security import Security

        sec = Security(tls_ca_file=self.certs[0], tls_client_cert=self.certs[1],
                       tls_client_key=self.certs[2], require_encryption=True)
        c = client_when_up(self.address, sec, timeout)
        c.wait_for_workers(n_workers, timeout=timeout)
        return c


def client_when_up(address: str, security=None, timeout: float = 300):
    """A Client of the scheduler at ``address`` once it accepts one (polled)."""
    from dask.distributed import Client

    def attempt():
        try:
            return Client(address, timeout="2s", security=security, set_as_default=False)
        except (OSError, TimeoutError):
            return None

    return F.wait_for(attempt, timeout, f"the scheduler at {address}", every=0.5)
