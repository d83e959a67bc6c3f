"""Dask clusters: connecting a client (local or at an address) and checking its nodes.

The executor (:class:`.executor.Executor`) runs jobs on the client this module returns;
nothing here knows jobs, cells or plans: the modules every node must import (where the jobs'
functions live) are the caller's.

A Dask scheduler runs whatever any client sends it, so whoever can reach its port runs code as
the workers' user. Hence the address rule (:func:`check_address`), decided on the address as
written, before anything is contacted: ``tls://`` with the client's certificates
(``security=(CA, CERT, KEY)``, PEM files; a :class:`distributed.security.Security` requiring
encryption), or plain ``tcp://`` on loopback only (127.0.0.0/8, ``localhost``, ``::1``) unless
``insecure=True`` says the network is trusted. Then a handshake with a deadline
(:func:`_hello`) before the client, so that a port that is not a Dask scheduler, or speaks the
other protocol, is a ValueError naming the address rather than distributed's own failures (a
"3.07 EiB" allocation from an HTTP reply read as a frame length, or a client waiting forever).
"""
from __future__ import annotations

import ipaddress
import sys

#: the address schemes a client may use: plain TCP and TLS over TCP
SCHEMES = ("tcp", "tls")
#: host names taken as loopback without resolving them (anything else must be an IP literal)
LOOPBACK_NAMES = ("localhost",)

_WHY = ("a Dask scheduler runs whatever any client sends it, so anyone who can reach that "
        "port runs code as the workers' user, and tcp:// is neither encrypted nor "
        "authenticated")
_DO = ("use TLS (--dask tls://HOST:PORT --dask-security CA,CERT,KEY), or give --dask-insecure "
       "if the network is trusted; plain tcp:// is accepted without it only on loopback "
       "(127.0.0.0/8, localhost, ::1)")


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback IP literals (127.0.0.0/8, ::1); a name is never
    resolved (what it resolves to may change, and resolving contacts a DNS server)."""
    if host.lower().rstrip(".") in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_address(address: str, tls: bool = False, insecure: bool = False) -> str:
    """``address`` with its scheme (``tcp://`` when it has none), if a client may send jobs
    there: ``tls://`` needs ``tls`` (the client's certificates), ``tcp://`` refuses them and
    needs a loopback host or ``insecure``. Else ValueError. Contacts nothing."""
    from distributed.comm.addressing import parse_address, parse_host_port

    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"--dask {address!r}: give a scheduler address, tls://HOST:PORT "
                         f"or tcp://HOST:PORT")
    scheme, loc = parse_address(address.strip(), strict=False)
    if scheme not in SCHEMES:
        raise ValueError(f"--dask {address!r}: scheme {scheme!r} is not allowed; allowed: "
                         f"{', '.join(s + '://' for s in SCHEMES)}")
    try:
        host, _ = parse_host_port(loc, default_port=8786)
    except ValueError as exc:
        raise ValueError(f"--dask {address!r} is not a scheduler address ({exc}); give "
                         f"{scheme}://HOST:PORT") from None
    full = f"{scheme}://{loc}"
    if scheme == "tls" and not tls:
        raise ValueError(f"--dask {full!r} is TLS: give the client's certificates, "
                         f"--dask-security CA,CERT,KEY (PEM files: the cluster's CA, a "
                         f"certificate it signed and that certificate's key)")
    if scheme == "tcp" and tls:
        raise ValueError(f"--dask-security was given with --dask {full!r}: plain tcp:// would "
                         f"not use the certificates; give tls://{loc}")
    if scheme == "tcp" and not insecure and not is_loopback(host):
        raise ValueError(f"--dask {full!r} refused: {_WHY}; {_DO}")
    return full


def tls_files(paths) -> tuple[str, str, str]:
    """``(CA, CERT, KEY)``: three readable PEM files (the cluster's CA, the client's
    certificate and its private key); else ValueError naming the path."""
    paths = [str(p).strip() for p in paths]
    if len(paths) != 3 or not all(paths):
        raise ValueError(f"--dask-security needs three PEM paths CA,CERT,KEY, got "
                         f"{','.join(paths)!r} ({len(paths)} path(s))")
    for what, path in zip(("CA", "CERT", "KEY"), paths):
        try:
            with open(path, "rb") as fh:
                head = fh.read(1 << 16)
        except OSError as exc:
            raise ValueError(f"--dask-security {what} {path!r} cannot be read "
                             f"({exc.strerror or exc}); give a readable PEM file") from None
        if b"-----BEGIN " not in head:
            raise ValueError(f"--dask-security {what} {path!r} is not a PEM file (no "
                             f"'-----BEGIN' line)")
    return tuple(paths)


def _security(security):
    """A :class:`distributed.security.Security` from ``(CA, CERT, KEY)`` (or the one given),
    checked by building its client TLS context; None stays None."""
    if security is None:
        return None
    from distributed.security import Security

    if not isinstance(security, Security):
        ca, cert, key = tls_files(security)
        security = Security(tls_ca_file=ca, tls_client_cert=cert, tls_client_key=key,
                            require_encryption=True)
    try:
        args = security.get_connection_args("client")
    except (OSError, ValueError) as exc:       # ssl.SSLError: a key that is not the cert's
        raise ValueError(f"--dask-security: no TLS context from these files "
                         f"({type(exc).__name__}: {exc}); give the CA, a certificate it "
                         f"signed and that certificate's key") from None
    if args["ssl_context"] is None:
        raise ValueError("--dask-security: the Security object has no client certificate "
                         "and key (tls_client_cert, tls_client_key)")
    return security


def connect_dask(address=None, local=None, timeout: float = 3.0, *, security=None,
                 insecure: bool = False, modules=()):
    """A dask.distributed Client (no cluster code of ours) on a local cluster of ``local``
    workers, or at ``address`` under the rule of :func:`check_address` (``security``: CA,
    CERT and KEY paths or a ``Security``; ``insecure``: plain tcp:// off loopback), checked
    by :func:`check_cluster` for ``modules``. ValueError naming the address if refused,
    unreachable, not a Dask scheduler, or a failed TLS handshake within ``timeout`` s."""
    what = f"--dask {address!r}" if address else f"--dask-local {local!r}"
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ValueError(f"{what} needs dask.distributed, which is not installed: pip install "
                         "'quad-att-env[dist]'") from None
    if local is not None:
        if security is not None or insecure:
            raise ValueError(f"{what}: --dask-security and --dask-insecure are for a "
                             f"scheduler at an address (--dask), not a local cluster")
        cluster = LocalCluster(n_workers=local, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster)
    address = check_address(address, tls=security is not None, insecure=insecure)
    security = _security(security)
    _hello(address, security, timeout)
    try:
        client = Client(address, timeout=f"{timeout}s", security=security)
    except Exception as exc:  # the handshake passed; whatever the start raised
        _close_half_started(exc, Client, timeout)
        raise ValueError(f"{address!r} answered the handshake but no Dask client could start "
                         f"there within {timeout:g} s ({_said(exc)}); give the address of "
                         f"a dask scheduler (not a worker)") from None
    try:
        check_cluster(client, modules)
    except ValueError as exc:
        client.close()
        raise ValueError(f"Dask cluster {address!r}: {exc}") from None
    return client


def _said(exc: BaseException, limit: int = 300) -> str:
    text = f"{type(exc).__name__}: {exc}"
    cause = exc.__cause__ or exc.__context__
    if cause is not None and str(cause) not in text:
        text += f" <- {type(cause).__name__}: {cause}"
    return text if len(text) <= limit else text[:limit] + "..."


def _hello(address: str, security, timeout: float) -> None:
    """Connect to ``address`` and exchange distributed's handshake (connecting within
    ``timeout`` s, the reply within 1 s more: distributed waits for it forever), then hang up;
    ValueError naming the address if that fails. Run in its own thread and event loop (the
    caller may be in one: a notebook)."""
    import asyncio
    import concurrent.futures

    from distributed.comm import connect

    args = (security.get_connection_args("client") if security is not None else {})

    async def hello():
        comm = await connect(address, timeout=timeout, **args)
        comm.abort()

    def run():
        asyncio.run(asyncio.wait_for(hello(), timeout + 1.0))

    with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="dask-hello") as pool:
        try:
            pool.submit(run).result()
        except (asyncio.TimeoutError, TimeoutError) as exc:
            raise ValueError(f"nothing at {address!r} answered as a Dask scheduler within "
                             f"{timeout + 1:g} s ({_said(exc) if str(exc) else 'no reply'}); "
                             f"{_expected(address)}") from None
        except Exception as exc:  # what the peer's bytes made distributed raise
            raise ValueError(f"nothing at {address!r} answered as a Dask scheduler "
                             f"({_said(exc)}); {_expected(address)}") from None


def _expected(address: str) -> str:
    if address.startswith("tls://"):
        return ("expected a dask scheduler speaking TLS that trusts these certificates "
                "(--dask-security CA,CERT,KEY signed by its CA); a plain scheduler is "
                "tcp://")
    return ("expected a dask scheduler speaking plain TCP there (`dask scheduler`); a TLS "
            "scheduler is tls:// with --dask-security CA,CERT,KEY")


def _close_half_started(exc: BaseException, client_cls, timeout: float) -> None:
    """A ``Client(...)`` that raised leaves its half-started instance (an IO loop, perhaps a
    comm) to the garbage collector, whose ``__del__`` may block at exit: close it now."""
    tb = exc.__traceback__
    while tb is not None:
        me = tb.tb_frame.f_locals.get("self")
        if isinstance(me, client_cls):
            try:
                me.close(timeout=timeout)
            except Exception as err:  # closing what never started
                print(f"closing the half-started Dask client: {_said(err)}", file=sys.stderr)
            return
        tb = tb.tb_next


def check_cluster(client, modules=()) -> None:
    """The scheduler (which unpickles the task graph) and every worker must import
    ``modules`` (the caller's jobs' modules) and the same quad_att_env version; else
    ValueError."""
    import quad_att_env

    modules = tuple(modules)

    def probe():  # nested: cloudpickle ships it by value
        import importlib

        try:
            for m in modules:
                importlib.import_module(m)
            import quad_att_env as q
            return q.__version__
        except Exception as exc:  # reported, not raised: the check names the failing node
            return f"error: {type(exc).__name__}: {exc}"

    try:
        seen = {"scheduler": client.run_on_scheduler(probe), **client.run(probe)}
    except Exception as exc:
        raise ValueError(f"cannot probe the cluster ({type(exc).__name__}: {exc})") from None
    bad = {k: v for k, v in seen.items() if v != quad_att_env.__version__}
    if bad:
        raise ValueError(f"nodes {bad} do not run quad_att_env {quad_att_env.__version__} with "
                         f"{', '.join(modules)} importable; start the scheduler and workers "
                         f"from this checkout (or install it there)")
