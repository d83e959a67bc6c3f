"""Dask clusters: connecting a client (local or at an address) and checking its nodes.

The executor (:class:`.executor.Executor`) runs jobs on the client this module returns;
nothing here knows jobs, cells or plans: the modules every node must import (where the jobs'
functions live) are the caller's.
"""
from __future__ import annotations


def connect_dask(address=None, local=None, timeout: float = 3.0, modules=()):
    """A dask.distributed Client (no cluster code of ours); ValueError if unreachable."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        what = f"--dask {address!r}" if address else f"--dask-local {local!r}"
        raise ValueError(f"{what} needs dask.distributed, which is not installed: pip install "
                         "'quad-att-env[dist]'") from None
    if local is not None:
        cluster = LocalCluster(n_workers=local, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster)
    try:
        client = Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(f"Dask scheduler {address!r} is unreachable within {timeout:g} s "
                         f"({type(exc).__name__}: {exc}); give a reachable "
                         f"tcp://host:port") from None
    try:
        check_cluster(client, modules)
    except ValueError as exc:
        client.close()
        raise ValueError(f"Dask cluster {address!r}: {exc}") from None
    return client


def check_cluster(client, modules=()) -> None:
    """The scheduler (which unpickles the task graph) and every worker must import
    ``modules`` (where the jobs' functions live) and the same quad_att_env version; else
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
