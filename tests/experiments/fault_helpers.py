"""Helpers of the fault tests (``tests/experiments/test_faults*.py``): the misbehaving plug-ins
of :mod:`tests.experiments.fault_plugins`, registered only inside :func:`plugins`, store
readers, and the processes of a real Dask cluster.

Workers import ``fault_plugins`` through ``Executor(preload=[...])`` / ``--preload``; importing
it registers ``fault-kill`` (SIGKILLs its own worker at its first ask),
``fault-hang`` (never returns from its first ask), ``fault-alloc`` (allocates 16 GiB at its
first ask, only under a memory limit), ``fault-slow`` (``random`` whose first ask sleeps 3 s)
and ``fault-hang-here`` (hangs in any process: for the serial time limit). All but the last
misbehave only in a worker process (a pool worker, a Dask worker): the coordinator's time
model probes every optimizer of a plan in its own process, where they behave as ``random``.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager

from tests.experiments.lb_helpers import rows_of  # noqa: F401  (the tests use F.rows_of)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODULE = "tests.experiments.fault_plugins"      # what workers import (--preload)
PLUGINS = ("fault-kill", "fault-hang", "fault-hang-here", "fault-alloc", "fault-slow")


@contextmanager
def plugins():
    """The misbehaving plug-ins registered in this process for the ``with`` block, then
    unregistered again (the optimizer tests iterate over every registered name: ``fault-hang``
    would hang them); a CLI run with ``--preload`` inside the block imports nothing new."""
    import importlib

    from optimizers import registry

    importlib.import_module(MODULE)
    try:
        yield
    finally:
        for name in PLUGINS:
            registry._REGISTRY.pop(name, None)
        sys.modules.pop(MODULE, None)


def small_plan(*opts, runs: int = 2, budget: int = 30):
    """The quick plan's paper-step (2 s horizon) with ``opts`` (default random + fault-slow)."""
    from experiments import leaderboard as L

    return L.build_plan("quick", tasks=["paper-step"], optimizers=list(opts) or
                        ["random", "fault-slow"], runs=runs, budget=budget)


# ------------------------------------------------------------------------------------------------
# processes
# ------------------------------------------------------------------------------------------------
def die_on_3(x):
    """An executor job: SIGKILLs its worker for x == 3, else returns x * x."""
    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return x * x


def sleep_then_pid(x):
    """An executor job: sleeps x seconds, returns the worker's pid."""
    time.sleep(x)
    return os.getpid()


def raises(x):
    raise KeyError(f"job {x} raised")


def alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


def spawned_children() -> list[int]:
    """Live children of this process that are multiprocessing spawn workers (a pool's)."""
    me = os.getpid()
    try:
        kids = [int(k) for t in os.listdir(f"/proc/{me}/task")
                for k in open(f"/proc/{me}/task/{t}/children").read().split()]
    except OSError:
        return []
    out = []
    for k in kids:
        try:
            cmd = open(f"/proc/{k}/cmdline", "rb").read()
        except OSError:
            continue
        if b"spawn_main" in cmd and alive(k):
            out.append(k)
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(pred, timeout: float, what: str, every: float = 0.05):
    """Poll ``pred()`` until truthy (returned) or fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes on loopback (random free ports),
    started from the venv's ``dask`` next to ``sys.executable``; :meth:`stop` ends each by
    its pid (SIGTERM, then SIGKILL) and is idempotent."""

    def __init__(self, tmp, workers: int = 2, nanny: bool = False):
        self.tmp, self.procs, self.logs = str(tmp), [], []
        dask = os.path.join(os.path.dirname(sys.executable), "dask")
        if not os.path.exists(dask):
            dask = shutil.which("dask")
        assert dask, "the dask CLI is not installed next to sys.executable"
        self.dask = dask
        self.env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get(
            "PYTHONPATH", "")}
        port = free_port()
        self.address = f"tcp://127.0.0.1:{port}"
        self._start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"])
        for k in range(workers):
            self._start(f"worker{k}", ["worker", self.address, "--host", "127.0.0.1",
                                       "--nthreads", "1", "--no-dashboard", "--name", f"w{k}"]
                        + ([] if nanny else ["--no-nanny"]))

    def _start(self, name, args):
        log = open(os.path.join(self.tmp, f"{name}.log"), "w")
        self.logs.append(log)
        self.procs.append(subprocess.Popen([self.dask, *args], cwd=ROOT, env=self.env,
                                           stdout=log, stderr=subprocess.STDOUT,
                                           preexec_fn=_die_with_parent))

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def client(self, n_workers: int, timeout: float = 300):
        c = wait_for(lambda: _try_client(self.address), timeout, "the scheduler", every=0.5)
        c.wait_for_workers(n_workers, timeout=timeout)
        return c

    def worker_pids(self, client) -> dict[str, int]:
        """``{address: pid}`` of the connected workers."""
        return client.run(os.getpid)

    def descendants(self) -> list[int]:
        """Every live process under the ones started here (a nanny's worker)."""
        out, todo = [], list(self.pids)
        while todo:
            pid = todo.pop()
            try:
                kids = open(f"/proc/{pid}/task/{pid}/children").read().split()
            except OSError:
                kids = []
            for k in map(int, kids):
                out.append(k)
                todo.append(k)
        return out

    def stop(self) -> list[int]:
        """End every process started here (and their children); return those still alive
        (empty)."""
        everyone = self.pids + self.descendants()
        for p in reversed(self.procs):           # workers first, the scheduler last
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in reversed(self.procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=20)
        for pid in everyone:
            if alive(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        for log in self.logs:
            log.close()
        time.sleep(0.1)
        return [pid for pid in everyone if alive(pid)]

    def log_text(self) -> str:
        out = []
        for f in sorted(os.listdir(self.tmp)):
            if f.endswith(".log"):
                with open(os.path.join(self.tmp, f)) as fh:
                    out.append(f"--- {f}\n" + fh.read()[-3000:])
        return "\n".join(out)


def _die_with_parent() -> None:
    """In the child before exec: SIGKILL it when the test process dies (Linux), so not even
    a SIGKILLed pytest leaves a cluster behind; the fixture stops it by pid otherwise."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG


def _try_client(address):
    from dask.distributed import Client

    try:
        return Client(address, timeout="2s", set_as_default=False)
    except (OSError, TimeoutError):
        return None


def lock_owner(db: str):
    """The JSON of ``db``'s coordinator lock file, or None."""
    try:
        with open(db + ".lock") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None
