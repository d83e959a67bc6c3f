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

import time
from dataclasses import dataclass, field

from .engine import Executor, run_cells
from .plan import Plan, estimate_wall, pending
from .store import Store, provenance, using
from .tasks import Objective, Scenarios, TaskSpec, heldout_scenarios, train_scenarios


def paper_ref(store: Store, spec: TaskSpec, bank: Scenarios, name: str) -> float:
    """The paper gains' cost on ``bank``: read from the store's ``refs``, else computed and
    stored once."""
    v = store.ref(spec.hash, bank.hash, name)
    if v is None:
        obj = Objective(spec, bank)
        g = obj.paper_gains()
        v = float(obj(g[None])[0])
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
    rows: list[dict]
    refs: dict[str, float]               # task name -> the paper gains' held-out cost
    policies: list[dict]                 # evaluate-agent rows of the plan's tasks
    prov: dict                           # this coordinator's provenance
    ran: int = 0                         # cells run by this call
    wall_s: float = 0.0                  # wall time of this call
    estimate_s: float | None = None      # the plan's estimate for the cells run (None: none)
    files: dict = field(default_factory=dict)

    @property
    def done(self) -> int:
        return sum(r["status"] == "done" for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r["status"] == "failed" for r in self.rows)

    @property
    def missing(self) -> int:
        return len(self.plan.cells) - self.done - self.failed

    def header_lines(self) -> list[str]:
        """The plan and provenance lines at the top of leaderboard.md."""
        p, plan = self.prov, self.plan
        stored = sorted({(r["version"], r["git_commit"] or "n/a",
                          "dirty" if r["git_dirty"] else "clean") for r in self.rows})
        return plan.describe() + [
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
            "one call per asked batch",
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
        refs = ensure_refs(st, {s.name: s for s in plan.tasks}, plan.seed)
        hashes = {s.hash for s in plan.tasks}
        return Results(plan, st.runs({c.id for c in plan.cells}),
                       {k: v["heldout"] for k, v in refs.items()},
                       [p for p in st.policies() if p["task_hash"] in hashes], provenance())


def run(plan: Plan, store, executor: Executor | None = None, progress=None,
        retry_failed: bool = False, log=None) -> Results:
    """Run the plan's cells the store does not hold (failed ones too with ``retry_failed``),
    storing each as it finishes, and return :func:`collect`'s results with this call's counts.

    ``store``: a :class:`Store` or a path; ``executor``: where cells run (default: serially
    here); ``progress(n_finished, n_todo, cell, result)`` is called after each stored cell;
    ``log(line)`` receives the coordinator's messages (default: the time model's on stderr,
    nothing else)."""
    t0 = time.perf_counter()
    with using(store) as st:
        ensure_refs(st, {s.name: s for s in plan.tasks}, plan.seed)
        model = plan.time_model(log)
        skip = st.done_ids() | (set() if retry_failed else st.failed_ids())
        todo = pending(plan.cells, skip, model.cell_s)
        if log is not None:
            log(f"{len(plan.cells) - len(todo)} cells already stored, {len(todo)} to run")
        prov = provenance()
        n = 0
        for cell, result in run_cells(todo, executor):
            st.put_result(cell, result, prov)
            n += 1
            if progress is not None:
                progress(n, len(todo), cell, result)
        res = collect(plan, st)
    workers = executor.workers if executor is not None else 1
    res.ran, res.wall_s = n, time.perf_counter() - t0
    res.estimate_s = estimate_wall([model.cell_s(c) for c in todo], workers) if todo else None
    return res
