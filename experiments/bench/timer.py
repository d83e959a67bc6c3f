"""The one timer of ``quadatt bench``: rows from a list of cases, subject and baseline interleaved.

A :class:`Case` is one row: a name, a unit, a ``setup`` (run once, untimed, after which the
subject and its baseline are warm) returning what to time, and the target. :func:`measure`
times every case of the command in one loop, repetition by repetition and inside it subject,
baseline, subject, baseline, ..., so machine noise (shared cores) hits both sides; a row's
ratio is the median of the repetitions' paired ratios, its value and baseline the medians of
each side. A new row is one more :class:`Case` in a section's list.

Kinds of rows:

* ``"speedup"``: ratio = baseline time / subject time (>= ``target`` is ok);
* ``"cost"``: ratio = subject time / baseline time (<= ``target`` is ok);
* ``"static"``: ``setup`` returns a :class:`Static` (a check, or a figure measured its own way,
  e.g. in fresh processes); ok when the value is at most ``limit``;
* a ``"speedup"`` or ``"cost"`` row whose ``setup`` returns an :class:`Interleaved`: its two
  sides timed inside one call, in alternating pieces;
* :class:`Derived`: a row computed from other rows' measurements (by their keys).

``limit`` bounds the value itself (e.g. 100 us/eval), ``target`` the ratio; a row shows the one
it has.
"""
from __future__ import annotations

import math
import os
import statistics
import time
from dataclasses import dataclass, field
from typing import Callable

KINDS = ("speedup", "cost", "static")


class Skip(Exception):
    """Raised by a case's setup when the case cannot run here (the row says why)."""


@dataclass(frozen=True)
class Timed:
    """A function to time. The row's value is per item: ``per`` items (episodes, steps,
    evaluations) per call. ``before`` runs untimed before every call (a fresh state);
    ``self_timed``: ``fn`` returns the seconds to count (it times only part of its work)."""

    fn: Callable[[], object]
    per: float = 1.0
    before: Callable[[], object] | None = None
    self_timed: bool = False

    def once(self) -> tuple[float, float]:
        """(wall seconds, process CPU seconds) of one call."""
        if self.before is not None:
            self.before()
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = self.fn()
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        if self.self_timed:
            wall = cpu = float(out)
        return wall, cpu


@dataclass(frozen=True)
class Interleaved:
    """A subject and its baseline timed inside one call, piece by piece: ``fn()`` runs both,
    alternating short pieces of each, and returns (subject seconds, baseline seconds), each
    for ``per`` items; ``before`` runs untimed before every call. For rows whose two sides
    each take a second or more: a shared machine's slow phases last about that long, and
    pieces a tenth as long fall on both sides alike, where two whole calls in turn may not.
    :meth:`pair` makes the two :class:`Timed` that :func:`measure` times."""

    fn: Callable[[], tuple[float, float]]
    per: float = 1.0
    before: Callable[[], object] | None = None

    def pair(self) -> tuple[Timed, Timed]:
        """(subject, baseline): the subject's call runs ``fn`` and keeps the baseline's
        seconds, which the baseline's call (right after it, in :func:`measure`) returns."""
        kept: list[float] = []

        def subject() -> float:
            s, b = self.fn()
            kept[:] = [b]
            return s

        return (Timed(subject, self.per, self.before, self_timed=True),
                Timed(lambda: kept[0], self.per, self_timed=True))


@dataclass(frozen=True)
class Static:
    """A figure not timed by :func:`measure` (a check, a fresh-process probe)."""

    value: float
    baseline: float | None = None
    ratio: float | None = None


@dataclass(frozen=True)
class Case:
    """One row. ``setup()`` returns ``(subject, baseline)`` Timed (baseline may be None), an
    :class:`Interleaved` or, for kind ``"static"``, a :class:`Static`; it may raise
    :class:`Skip`. ``inner``: subject/baseline pairs per repetition; ``quick``: also run by
    ``--quick``."""

    key: str
    name: str
    unit: str
    setup: Callable[[], object]
    kind: str = "speedup"
    target: float | None = None
    limit: float | None = None
    inner: int = 1
    quick: bool = True

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown case kind {self.kind!r}; allowed: {list(KINDS)}")


@dataclass(frozen=True)
class Derived:
    """A row computed from the measurements of other rows: ``fn({key: Measured}) -> value``."""

    key: str
    name: str
    unit: str
    fn: Callable[[dict], float]
    needs: tuple[str, ...] = ()
    quick: bool = True


@dataclass
class Measured:
    """A case's measurements: per call wall and CPU seconds of subject and baseline."""

    case: Case
    subject: Timed | None = None
    base: Timed | None = None
    static: Static | None = None
    skipped: str | None = None
    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    base_wall: list[float] = field(default_factory=list)

    def value(self) -> float:
        if self.static is not None:
            return self.static.value
        return _convert(statistics.median(self.wall), self.subject.per, self.case.unit)

    def baseline(self) -> float | None:
        if self.static is not None:
            return self.static.baseline
        if self.base is None:
            return None
        return _convert(statistics.median(self.base_wall), self.base.per, self.case.unit)

    def ratio(self) -> float | None:
        """Median of the paired ratios (per item), speed-up or cost as the kind says."""
        if self.static is not None:
            s = self.static
            return s.ratio if s.ratio is not None or s.baseline is None or not s.value \
                else s.baseline / s.value
        if self.base is None:
            return None
        pairs = [(b / self.base.per) / (w / self.subject.per)
                 for w, b in zip(self.wall, self.base_wall)]
        r = statistics.median(pairs)
        return r if self.case.kind == "speedup" else 1.0 / r

    def cores(self) -> float:
        """Median process CPU time / wall time of the subject's calls."""
        return statistics.median(c / w for c, w in zip(self.cpu, self.wall))


def _convert(seconds: float, per: float, unit: str) -> float:
    """Seconds per call to the unit: '<time>/<item>' or '<items>/s'."""
    scale = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}
    head, _, tail = unit.partition("/")
    if tail == "s" and head not in scale:
        return per / seconds
    if head not in scale:
        raise ValueError(f"no time unit in {unit!r}")
    return seconds / per * scale[head]


def _row(m: Measured) -> dict:
    c = m.case
    name = f"{c.name}: SKIPPED ({m.skipped})" if m.skipped else c.name
    if m.skipped:
        return {"name": name, "value": math.nan, "unit": c.unit, "baseline": None,
                "ratio": None, "target": None, "ok": None}
    value, ratio = m.value(), m.ratio()
    if c.target is not None:
        ok = ratio is not None and (ratio >= c.target if c.kind == "speedup"
                                    else ratio <= c.target)
        target = c.target
    elif c.limit is not None:
        ok, target = bool(value <= c.limit), c.limit
    else:
        ok = target = None
    return {"name": name, "value": value, "unit": c.unit, "baseline": m.baseline(),
            "ratio": ratio, "target": target, "ok": ok}


def measure(cases, repeats: int = 5, quick: bool = False, say=print) -> list[dict]:
    """One row per case of ``cases`` (Case and Derived entries; with ``quick`` those marked
    quick), in order; see the module docstring."""
    cases = [c for c in cases if c.quick or not quick]
    got: dict[str, Measured] = {}
    t0 = time.perf_counter()
    for c in cases:
        if isinstance(c, Derived):
            continue
        m = got[c.key] = Measured(c)
        try:
            out = c.setup()
        except Skip as e:
            m.skipped = str(e)
            continue
        if c.kind == "static":
            m.static = out
        else:
            m.subject, m.base = out.pair() if isinstance(out, Interleaved) else out
            m.subject.once()  # warm: compiled code, caches
            if m.base is not None:
                m.base.once()
    say(f"# set-up and warm-up {time.perf_counter() - t0:.1f} s; load average "
        + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    timed = [m for m in got.values() if m.subject is not None]
    for r in range(repeats):
        for m in timed:
            for _ in range(m.case.inner):
                w, cpu = m.subject.once()
                m.wall.append(w)
                m.cpu.append(cpu)
                if m.base is not None:
                    m.base_wall.append(m.base.once()[0])
        say(f"# repetition {r + 1}/{repeats} done")
    say("# load average after the runs " + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    rows = []
    for c in cases:
        if isinstance(c, Derived):
            there = all(k in got and got[k].subject is not None for k in c.needs)
            rows.append({"name": c.name if there else f"{c.name}: SKIPPED", "unit": c.unit,
                         "value": c.fn(got) if there else math.nan, "baseline": None,
                         "ratio": None, "target": None, "ok": None})
        else:
            rows.append(_row(got[c.key]))
    return rows
