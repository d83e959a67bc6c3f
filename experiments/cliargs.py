"""What every ``quadatt`` command shares: argparse ``type=`` functions and the one error exit.

A ``type=`` function turns one command-line string into a value or raises
``argparse.ArgumentTypeError`` with a message that quotes the value and says what is allowed;
argparse prefixes it with ``argument --name:`` and exits with code 2 before any work starts.
Errors found after parsing (an unknown task, an unreachable cluster, a store of another
schema) go through :func:`fail`: the same ``PROG: error: ...`` line, the same exit code 2.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

EXIT_USAGE = 2


def fail(prog: str, msg: str) -> int:
    """Print ``PROG: error: MSG`` to stderr; return the usage exit code (2)."""
    print(f"{prog}: error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def check_dask(args) -> None:
    """The ``--dask`` address rule (:func:`experiments.runtime.cluster.check_address`: TLS with
    ``--dask-security``, plain tcp:// only on loopback or with ``--dask-insecure``), decided at
    once on the parsed address, before the kernel loads or anything is contacted; ValueError."""
    if not getattr(args, "dask", None):
        return
    try:
        from experiments.runtime.cluster import check_address
        check_address(args.dask, tls=args.dask_security is not None, insecure=args.dask_insecure)
    except ImportError:
        raise ValueError(f"--dask {args.dask!r} needs dask.distributed, which is not installed: "
                         "pip install 'quad-att-env[dist]'") from None


def _int(text: str, lowest: int) -> int:
    try:
        v = int(text)
    except (TypeError, ValueError):
        v = None
    if v is None or v < lowest:
        raise argparse.ArgumentTypeError(f"must be an integer >= {lowest}, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _int(text, 1)


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (seeds)."""
    return _int(text, 0)


def comma_list(text: str) -> list[str]:
    """``"a,b,,c"`` -> ``["a", "b", "c"]`` (see :class:`Names` for space-separated too)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"must be one or more comma-separated names, got "
                                         f"{text!r}")
    return items


class Names(argparse.Action):
    """``nargs="+"`` of :func:`comma_list` values, flattened and accumulated over repeats:
    ``--x a,b c --x d`` -> ``["a", "b", "c", "d"]``."""

    def __init__(self, option_strings, dest, **kw):
        kw.setdefault("nargs", "+")
        kw.setdefault("type", comma_list)
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        items = list(getattr(namespace, self.dest) or [])
        setattr(namespace, self.dest, items + [v for group in values for v in group])


def seed_list(text: str) -> tuple[int, ...]:
    """``"0,3,7"`` -> ``(0, 3, 7)``: comma-separated integers >= 0."""
    try:
        seeds = tuple(int(t) for t in text.split(","))
    except ValueError:
        seeds = ()
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"must be comma-separated integers >= 0, got {text!r}")
    return seeds


def float_list(text: str) -> list[float]:
    """A JSON list of numbers (``"[1, 2.5]"``)."""
    try:
        v = json.loads(text)
        if not isinstance(v, list) or not all(isinstance(x, (int, float)) and
                                              not isinstance(x, bool) for x in v):
            raise TypeError("not a list of numbers")
    except (ValueError, TypeError) as exc:
        raise argparse.ArgumentTypeError(f"must be a JSON list of numbers, got {text!r} "
                                         f"({exc})") from None
    return [float(x) for x in v]


def writable_dir(text: str) -> str:
    """A directory that exists or is created, and can be written."""
    try:
        os.makedirs(text, exist_ok=True)
        if not os.access(text, os.W_OK | os.X_OK):
            raise OSError("not writable")
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} cannot be written ({exc}); give a "
                                         f"writable directory") from None
    return text


def existing_file(text: str) -> str:
    """A path to an existing regular file."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a file")
    return text


def name_in(available, what: str):
    """A type function accepting only the names ``available()`` returns (read when the option
    is parsed, so building the parser imports nothing heavy)."""

    def check(text: str) -> str:
        names = list(available())
        if text not in names:
            raise argparse.ArgumentTypeError(f"unknown {what} {text!r}; allowed: {names}")
        return text

    check.__name__ = what.replace(" ", "_")
    return check


def time_limit(text: str):
    """``"auto"``, or seconds >= 0 (0: no limit)."""
    if text == "auto":
        return text
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be 'auto' or seconds >= 0 (0: no limit), got "
                                         f"{text!r}")
    return v


def memory_mb(text: str) -> int:
    """An integer >= 64 (MiB)."""
    return _int(text, 64)


def sweep_parser(prog: str, doc: str, dim: int, budget: int) -> argparse.ArgumentParser:
    """The parser of a sweep over optimizers (``python -m experiments.bench.bias`` and
    ``.suite``): optimizer names (default: all registered), ``--dim``, ``--budget`` and
    ``--seeds`` (seeds 0..S-1)."""
    ap = argparse.ArgumentParser(prog=prog, description=doc.split("\n")[0])
    ap.add_argument("names", nargs="*", help="optimizers (default: all registered)")
    ap.add_argument("--dim", type=positive_int, default=dim)
    ap.add_argument("--budget", type=positive_int, default=budget)
    ap.add_argument("--seeds", type=positive_int, default=10, help="seeds 0..S-1")
    return ap


def tls_files(text: str) -> tuple[str, str, str]:
    """``"CA,CERT,KEY"`` -> three paths of readable PEM files (a Dask client's TLS)."""
    from experiments.runtime.cluster import tls_files as check

    try:
        return check(text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--dask-security ")) from None


def add_executor_args(p: argparse.ArgumentParser, cell_timeout: bool = False) -> None:
    """``--workers N | --dask ADDRESS | --dask-local N``, ``--dask-security CA,CERT,KEY`` and
    ``--dask-insecure`` (how ``--dask`` may reach its scheduler), ``--preload MODULE`` and
    ``--cell-memory MB`` (the leaderboard and paper commands); ``--cell-timeout S`` where
    cells are timed."""
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=positive_int, default=None,
                    help="local processes (default 2; 1 = serial in this process)")
    ex.add_argument("--dask", metavar="ADDRESS", help="dask.distributed scheduler address")
    ex.add_argument("--dask-local", type=positive_int, metavar="N",
                    help="a local Dask cluster of N workers")
    p.add_argument("--dask-security", type=tls_files, metavar="CA,CERT,KEY", default=None,
                   help="PEM files of a TLS client (the cluster's CA, a certificate it signed, "
                        "its key) for --dask tls://HOST:PORT")
    p.add_argument("--dask-insecure", action="store_true",
                   help="allow plain --dask tcp:// to a host that is not loopback: whoever "
                        "reaches that port runs code as the workers' user (trusted networks "
                        "only)")
    p.add_argument("--preload", action=Names, metavar="MODULE", default=[],
                   help="modules imported here and by every worker before its first job "
                        "(plug-ins that register optimizers)")
    p.add_argument("--cell-memory", type=memory_mb, metavar="MB", default=None,
                   help="address-space limit of each pool worker process (a runaway cell gets "
                        "MemoryError and is stored failed, 'out of memory'); pool only")
    if cell_timeout:
        p.add_argument("--cell-timeout", type=time_limit, metavar="S", default="auto",
                       help="wall seconds after which a cell is stored failed ('timed out "
                            "after S s') and its worker replaced; default auto: a multiple of "
                            "the cell's estimate, with a floor (docs/leaderboard.md); 0: none")
