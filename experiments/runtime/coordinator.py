"""The coordinator: the one loop that runs experiments, for every command that runs them.

A command describes its work as :class:`Stage` values (jobs of one kind: their function, how to
find the ones the store does not hold yet, how to keep a result) and calls :func:`run`: claim
the store (one coordinator per store, :meth:`Store.claim`), then stage after stage read what is
pending, run it on the :class:`~.executor.Executor` with its time limits and its fault rule,
and commit each result as it arrives (one transaction each), reporting each to ``progress``.
:func:`results` is the same loop without a store, yielding ``(item, result)``.

A stage may shape its items into jobs (a lockstep group runs several cells in one job): its
``unpack`` splits a job's result back into its items' results, and its ``on_fault`` may return
:class:`Resubmit` to run other jobs in place of one given up on (a group's cells one by one).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Resubmit:
    """What a stage's ``on_fault`` returns to run ``jobs`` in place of the job given up on
    (after the stage's other jobs; each of them under the stage's own rules)."""

    jobs: tuple
    note: str = ""          # what happened, for the executor's events


def _one(job, result):
    return [(job, result)]


@dataclass(frozen=True)
class Stage:
    """Jobs of one kind, and how their results are kept.

    ``fn(job) -> result`` runs on a worker (a module-level function: it is pickled by
    reference). ``pending(store) -> jobs``: what the store does not hold yet, read after the
    claim (and so never stale), in the order to submit them. ``commit(store, item, result)``
    keeps one item's result (one transaction). ``unpack(job, result) -> [(item, result)]``
    splits a job's result into its items' (default: the job is its one item). ``key(job)``
    names its Dask future; ``limit(job)`` its seconds (None: no limit); ``on_fault(job, fault)``
    the result of a job the executor gave up on, or a :class:`Resubmit` (None: the executor
    raises :class:`~.executor.JobFailed`). ``size(job)``: its items, for progress."""

    name: str
    fn: Callable
    pending: Callable
    commit: Callable
    unpack: Callable = _one
    key: Callable | None = None
    limit: Callable | None = None
    on_fault: Callable | None = None
    size: Callable = field(default=lambda job: 1)


@dataclass
class Ran:
    """What :func:`run` did: items stored per stage name, in order."""

    stored: dict[str, int] = field(default_factory=dict)


def results(stage: Stage, jobs, executor):
    """Yield ``(item, result)`` for ``jobs`` of ``stage`` as they finish on ``executor``
    (jobs resubmitted by its ``on_fault`` run after the others)."""
    todo = list(jobs)
    while todo:
        again: list = []
        for job, out in executor.map_unordered(stage.fn, todo, key=stage.key,
                                               time_limit=stage.limit,
                                               on_fault=stage.on_fault):
            if isinstance(out, Resubmit):
                again += out.jobs
                if out.note:
                    executor.events.append(out.note)
            else:
                yield from stage.unpack(job, out)
        todo = again


def run(store, stages, executor, progress=None, log=None) -> Ran:
    """Claim ``store`` and run each stage's pending jobs on ``executor``, committing every
    result as it arrives; ``progress(n, total, item, result)`` after each commit (``n``
    counts this stage's items); ``log(line)``: the claim's and the executor's messages (a
    stage's ``pending`` says what it found). StoreBusy if another coordinator holds the
    store."""
    say = log if log is not None else (lambda line: None)
    ran = Ran()
    with store.claim(log):
        for stage in stages:
            jobs = list(stage.pending(store))
            total = sum(stage.size(j) for j in jobs)
            ran.stored[stage.name] = 0
            told = len(executor.events)
            for item, result in results(stage, jobs, executor):
                stage.commit(store, item, result)
                ran.stored[stage.name] += 1
                for e in executor.events[told:]:
                    say(f"executor: {e}")
                told = len(executor.events)
                if progress is not None:
                    progress(ran.stored[stage.name], total, item, result)
    return ran
