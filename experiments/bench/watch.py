"""A command's output as a user sees it: when each line came, and the longest silence.

:func:`watch` runs a command with stdout and stderr on one pipe and timestamps every line as
it arrives (a line ends at ``\\n`` or ``\\r``, so each redraw of a tqdm bar counts as output).
:class:`Watched` holds the wall time, the time to the first output, the longest gap between
two outputs (the start and the end of the command count as outputs), the lines, and the CPU
seconds of the command's processes (those it waited for: a pool's workers, helpers), which
other load on a shared machine does not inflate. Used by
the ``plan`` rows of ``quadatt bench`` and, from a shell, by
``python -m experiments.bench.watch -- CMD ...`` (prints one JSON line; ``--cold`` gives the
command an empty ``NUMBA_CACHE_DIR``).
"""
from __future__ import annotations

import json
import math
import os
import re
import resource
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

_EOL = re.compile(rb"[\r\n]")


@dataclass(frozen=True)
class Watched:
    """What :func:`watch` saw: seconds since the start of the command."""

    returncode: int
    wall_s: float
    first_s: float                     # the first output (the wall time if there was none)
    silence_s: float                   # longest gap between outputs, start and end included
    silence_after: str                 # the line before that gap ('' : the start)
    lines: list[tuple[float, str]] = field(default_factory=list)
    cpu_s: float = math.nan            # CPU seconds of the command and the children it waited for

    def summary(self) -> dict:
        return {"returncode": self.returncode, "wall_s": round(self.wall_s, 2),
                "first_output_s": round(self.first_s, 2),
                "longest_silence_s": round(self.silence_s, 2),
                "silence_after": self.silence_after, "lines": len(self.lines),
                "cpu_s": round(self.cpu_s, 2)}


def _gaps(times: list[float], texts: list[str], wall: float) -> tuple[float, str]:
    marks = [0.0] + times + [wall]
    names = [""] + texts
    gap, after = 0.0, ""
    for i in range(len(marks) - 1):
        if marks[i + 1] - marks[i] > gap:
            gap, after = marks[i + 1] - marks[i], names[i]
    return gap, after


def watch(cmd, env=None, timeout: float | None = None) -> Watched:
    """Run ``cmd`` (a list) and time its output lines; ``env`` entries are added to this
    process's environment (None values remove a variable). After ``timeout`` seconds the
    command is killed and ``subprocess.TimeoutExpired`` raised."""
    full = dict(os.environ)
    for k, v in (env or {}).items():
        if v is None:
            full.pop(k, None)
        else:
            full[k] = v
    full["PYTHONUNBUFFERED"] = "1"
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=full,
                            bufsize=0)
    lines: list[tuple[float, str]] = []
    pending = b""
    killer = threading.Timer(timeout, proc.kill) if timeout is not None else None
    if killer is not None:
        killer.start()
    try:
        while True:
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:
                break
            now = time.perf_counter() - t0
            parts = _EOL.split(pending + chunk)
            pending = parts.pop()
            lines += [(now, p.decode(errors="replace")) for p in parts if p.strip()]
    finally:
        if killer is not None:
            killer.cancel()
        if proc.poll() is None:
            proc.kill()
        rc = proc.wait()
        proc.stdout.close()
    wall = time.perf_counter() - t0
    if timeout is not None and wall >= timeout:
        raise subprocess.TimeoutExpired(cmd, timeout)
    if pending.strip():
        lines.append((wall, pending.decode(errors="replace")))
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    times = [t for t, _ in lines]
    gap, after = _gaps(times, [s for _, s in lines], wall)
    return Watched(rc, wall, times[0] if times else wall, gap, after, lines, cpu)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    cold = "--cold" in argv[: argv.index("--")] if "--" in argv else False
    cmd = argv[argv.index("--") + 1:] if "--" in argv else argv
    if not cmd:
        print("usage: python -m experiments.bench.watch [--cold] -- CMD [ARGS...]",
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        w = watch(cmd, env={"NUMBA_CACHE_DIR": cache} if cold else None)
    for t, line in w.lines:
        print(f"{t:7.2f}  {line}", file=sys.stderr)
    print(json.dumps({"cold": cold, **w.summary()}))
    return 0 if w.returncode == 0 else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
