"""The leaderboard as a library: ``run(plan, store=..., executor=...) -> Results``.

``run`` is the coordinator: the paper gains' references (:func:`ensure_refs`), the plan minus
the cells the store holds (:func:`.plan.pending`), the executor's results stored one
transaction per finished cell (:meth:`.store.Store.put_result`; workers never write), and the
stored rows of the plan read back into :class:`Results`. :func:`collect` is the same read
without running anything (``--report-only``). A notebook calls them as the CLI does::

    from experiments import leaderboard as lb
    plan = lb.build_plan("quick")
    with lb.Executor(workers=2) as ex:
        res = lb.run(plan, store="lb.db", executor=ex)
    res.report("lb-out")
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

from experiments.runtime.provenance import provenance
from experiments.runtime.store import PolicyRow, RunRow, Store, using

from .engine import Executor, run_cells
from .plan import Cell, Plan, estimate_wall, pending
from .tasks import Objective, Scenarios, TaskSpec, heldout_scenarios, train_scenarios


def paper_ref(store: Store, spec: TaskSpec, bank: Scenarios, name: str) -> float:
    """The paper gains' cost on ``bank``: read from the store's ``refs``, else computed and
    stored once."""
    v = store.ref(spec.hash, bank.hash, name)
    if v is None:
        obj = Objective(spec, bank)
        g = obj.paper_gains()
        v = float(obj(g[None])[0])
        if not store.readonly:      # a read-only store: computed, not stored
            store.put_ref(spec.hash, bank.hash, name, [float(x) for x in g], v)
    return v


def ensure_refs(store: Store, specs: dict[str, TaskSpec], plan_seed: int,
                train_runs: dict[str, list[int]] | None = None) -> dict[str, dict]:
    """The paper gains' cost per task: ``{key: {"heldout": cost, "train": {run: cost}}}``.

    ``heldout``: on the task's held-out bank (ref name ``paper``); with ``train_runs`` also on
    each listed run's training scenarios (ref names ``paper-train-R``, as ``quadatt paper``
    compares Case 1's runs against them); ``train`` is empty otherwise."""
    out = {}
    for key, spec in specs.items():
        ref = {"heldout": paper_ref(store, spec, heldout_scenarios(spec, plan_seed), "paper"),
               "train": {}}
        for r in (train_runs or {}).get(key, ()):
            ref["train"][r] = paper_ref(store, spec, train_scenarios(spec, plan_seed, r),
                                        f"paper-train-{r}")
        out[key] = ref
    return out


@dataclass
class Results:
    """What the store holds for a plan (its rows, whatever run wrote them)."""

    plan: Plan
    rows: list[RunRow]
    refs: dict[str, float]               # task name -> the paper gains' held-out cost
    policies: list[PolicyRow]            # evaluate-agent rows of the plan's tasks
    prov: dict                           # this coordinator's provenance
    ran: int = 0                         # cells run by this call
    wall_s: float = 0.0                  # wall time of this call
    estimate_s: float | None = None      # the plan's estimate for the cells run (None: none)
    files: dict = field(default_factory=dict)

    @property
    def done(self) -> int:
        return sum(r.status == "done" for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r.status == "failed" for r in self.rows)

    @property
    def missing(self) -> int:
        return len(self.plan.cells) - self.done - self.failed

    def header_lines(self) -> list[str]:
        """The plan and provenance lines at the top of leaderboard.md."""
        p, plan = self.prov, self.plan
        stored = sorted({(r.version, r.git_commit or "n/a",
                          "dirty" if r.git_dirty else "clean") for r in self.rows})
        return plan.describe() + [
            f"command: {plan.command()} (with your --store and --out)",
            f"quad-att-env {p['version']}, git {p['git_commit'] or 'n/a'}"
            + (" (dirty)" if p["git_dirty"] else ""),
            f"numpy {p['numpy']}, numba {p['numba']}, scipy {p['scipy']}, gymnasium "
            f"{p['gymnasium']}, stable-baselines3 {p['sb3']}, Python {p['python']}, "
            f"{p['platform']}",
            "held out: " + "; ".join(
                f"{s.name}: {s.heldout_gusts} gust seeds"
                + (f" x {s.heldout_inertia} inertia errors" if s.heldout_inertia else "")
                for s in plan.tasks),
            "robust: one Task.evaluate call per inertia variant and asked batch; other tasks: "
            "one call per asked batch (runs of one-point asks: one kernel call per round of "
            "their lockstep group, the same costs)",
            "runs recorded with: " + ("; ".join(" ".join(x) for x in stored) or "none")]

    def report(self, out_dir: str, with_figures: bool = True) -> dict:
        """runs.csv, summary.csv, leaderboard.md and the figures in ``out_dir``."""
        from .report import write_report

        self.files = write_report(self.rows, self.refs, out_dir, self.header_lines(),
                                  self.policies, {s.name: self.plan.seed for s in self.plan.tasks},
                                  with_figures=with_figures)
        return self.files


def collect(plan: Plan, store) -> Results:
    """The plan's stored rows and references, running no cell (``store``: a Store or path)."""
    with using(store) as st:
        return _results(plan, st, ensure_refs(st, {s.name: s for s in plan.tasks}, plan.seed),
                        provenance())


def _results(plan: Plan, st, refs: dict, prov: dict) -> Results:
    """The plan's stored rows and policies with its references ``refs`` and provenance."""
    hashes = {s.hash for s in plan.tasks}
    return Results(plan, st.runs({c.id for c in plan.cells}),
                   {k: v["heldout"] for k, v in refs.items()},
                   [p for p in st.policies() if p.task_hash in hashes], prov)


#: the default per-cell time limit: this many times the cell's estimate (CPU seconds, idle
#: cores) ...
TIMEOUT_FACTOR = 10.0
#: ... and never less than this (a loaded machine; a fresh worker loading or compiling the
#: kernel, which took 7 min of wall time at a load average of 7 on 2 cores)
TIMEOUT_FLOOR_S = 600.0


def cell_time_limit(model, cell_timeout="auto"):
    """``cell -> seconds`` for :func:`.engine.run_cells`: ``"auto"`` (TIMEOUT_FACTOR x the
    cell's estimate, at least TIMEOUT_FLOOR_S), a number of seconds for every cell, or None /
    0 (no limit)."""
    if cell_timeout == "auto":
        return lambda c: max(TIMEOUT_FLOOR_S, TIMEOUT_FACTOR * model.cell_s(c))
    if not cell_timeout:
        return None
    if isinstance(cell_timeout, bool) or not isinstance(cell_timeout, (int, float)) \
            or not cell_timeout > 0:
        raise ValueError(f"cell_timeout must be 'auto', seconds > 0 or None, got "
                         f"{cell_timeout!r}")
    return float(cell_timeout)


def run(plan: Plan, store, executor: Executor | None = None, progress=None,
        retry_failed: bool = False, log=None, cell_timeout="auto",
        lockstep: bool = True) -> Results:
    """Run the plan's cells the store does not hold (failed ones too with ``retry_failed``),
    storing each as it finishes, and return :func:`collect`'s results with this call's counts.

    ``store``: a :class:`Store` or a path; it is claimed for this call (StoreBusy if another
    coordinator writes it). ``executor``: where cells run (default: serially here);
    ``cell_timeout``: see :func:`cell_time_limit` (a cell past it is stored failed, "timed
    out after N s"); ``progress(n_finished, n_todo, cell, result)`` is called after each
    stored cell; ``log(line)`` receives the coordinator's messages (default: the time
    model's on stderr, nothing else); ``lockstep``: the cells of sequential optimizers run in
    groups, several runs' asks in one kernel call (:mod:`.lockstep`; the same stored numbers,
    a group timed as the sum of its cells' limits)."""
    t0 = time.perf_counter()
    with using(store) as st, st.claim(log):
        refs = ensure_refs(st, {s.name: s for s in plan.tasks}, plan.seed)
        model = replace(plan.time_model(log), lockstep=lockstep)
        limit = cell_time_limit(model, cell_timeout)
        skip = st.done_ids() | (set() if retry_failed else st.failed_ids())
        todo = pending(plan.cells, skip, model.cell_s)
        if log is not None:
            log(f"{len(plan.cells) - len(todo)} cells already stored, {len(todo)} to run")
        prov = provenance()
        n_stored = 0
        told = len(executor.events) if executor is not None else 0
        for cell, result in run_cells(todo, executor, time_limit=limit, lockstep=lockstep,
                                      seconds=model.job_s):
            st.put_result(cell, result, prov)     # an executor yields each cell once
            n_stored += 1
            if executor is not None and log is not None:
                for e in executor.events[told:]:
                    log(f"executor: {e}")
                told = len(executor.events)
            if progress is not None:
                progress(n_stored, len(todo), cell, result)
        res = _results(plan, st, refs, prov)
    workers = executor.workers if executor is not None else 1
    res.ran, res.wall_s = n_stored, time.perf_counter() - t0
    res.estimate_s = estimate_wall(model.jobs_s(todo), workers) if todo else None
    return res


# ------------------------------------------------------------------------------------------------
# the store's own consistency (quadatt leaderboard --check-store)
# ------------------------------------------------------------------------------------------------
def check_store(path: str) -> tuple[list[str], int]:
    """``(problems, n_runs)`` of the store at ``path``: SQLite's ``integrity_check``, then
    every run: its cell id recomputed from its stored spec, scenarios, optimizer, budget,
    seeds and version; a ``done`` run complete (costs finite, evaluations = budget, its
    history ending at the final cost, its held-out curve at the held-out cost). StoreError if
    the file is not a store (not SQLite, another program's, another schema version)."""
    with Store(path, readonly=True, quick_check=False) as st:
        problems = [f"SQLite integrity_check: {r}" for r in st.integrity() if r != "ok"]
        if problems:
            return problems, 0
        rows = st.runs()
    for r in rows:
        problems += [f"run {r.cell_id} ({r.task}, {r.optimizer}, run {r.run}): {p}"
                     for p in row_problems(r)]
    return problems, len(rows)


def row_problems(r: RunRow) -> list[str]:
    """What is wrong with one stored run (empty: nothing)."""
    try:
        cell = _cell_of(r)
    except (TypeError, ValueError, KeyError) as exc:
        return [f"its identity columns cannot be read ({type(exc).__name__}: {exc})"]
    out = []
    if cell.task.hash != r.task_hash:
        out.append(f"task_hash {r.task_hash} is not its task spec's ({cell.task.hash})")
    if cell.heldout.hash != r.heldout_hash:
        out.append(f"heldout_hash {r.heldout_hash} is not its plan seed's bank "
                   f"({cell.heldout.hash})")
    if cell.train != train_scenarios(cell.task, cell.plan_seed, cell.run):
        out.append(f"its training scenarios are not run {cell.run}'s of its plan seed")
    if cell.id != r.cell_id:
        out.append(f"its cell id does not match its spec (recomputed {cell.id})")
    if r.status == "done":
        out += _incomplete(r)
    elif r.status != "failed":
        out.append(f"status {r.status!r} is neither done nor failed")
    return out


def _cell_of(r: RunRow) -> Cell:
    spec = dict(r.task_spec)
    spec["overrides"] = tuple(tuple(kv) for kv in spec["overrides"])
    task = TaskSpec(**spec)
    inertia = (None if r.train_inertia is None
               else tuple(tuple(float(x) for x in v) for v in r.train_inertia))
    return Cell(task, r.optimizer, r.params, int(r.run), int(r.budget),
                int(r.plan_seed), int(r.optimizer_seed),
                Scenarios(tuple(int(g) for g in r.train_seeds), inertia),
                heldout_scenarios(task, int(r.plan_seed)), r.version)


def _incomplete(r: RunRow) -> list[str]:
    out = []
    for c in ("final_cost", "heldout_cost"):
        v = getattr(r, c)
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            out.append(f"done, but {c} is {v!r}")
    if r.evaluations != r.budget:
        out.append(f"done, but {r.evaluations} evaluations of a budget of {r.budget}")
    hist, curve = r.history or [], r.heldout_curve or []
    if not hist or hist[-1][1] != r.final_cost:
        out.append("done, but its history does not end at its final cost")
    if not curve or curve[-1] != [r.budget, r.heldout_cost]:
        out.append("done, but its held-out curve does not end at (budget, held-out cost)")
    if not r.best_gains:
        out.append("done, but it has no best gains")
    return out
