"""`quadatt paper` as a library: ``run_paper(cfg, store, executor) -> PaperRun``.

The paper's work is three stages of the runtime's coordinator
(:mod:`experiments.runtime.coordinator`), the same loop as the leaderboard's: the Table 2
gains' references (the leaderboard's :func:`~experiments.leaderboard.pipeline.ref_stage`:
held-out bank and each run's training scenario), the Case 2/3 blocks the store does not hold
(:func:`.cases.blocks`, ``Store.put_block``) and the Case 1 cells it does not hold
(:func:`.cases.case1_cells`, in lockstep groups, each under its time limit; ``Store.put_result``),
on one executor, every result stored in one transaction as it comes back, under the store's
claim (one coordinator per store). :func:`collect_paper` is the same without running anything
(``--report-only``); :meth:`PaperRun.report` writes DIR/REPORT.md.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

from experiments.leaderboard import pipeline, timemodel
from experiments.runtime import coordinator
from experiments.runtime.executor import Executor
from experiments.runtime.provenance import provenance
from experiments.runtime.store import using

from . import cases

#: what every Dask node must import: the leaderboard's jobs and the blocks'
JOB_MODULES = pipeline.JOB_MODULES + ("experiments.paper.cases",)


@dataclass
class PaperRun:
    """The plan of a paper run and what the store holds for it."""

    cfg: cases.PaperConfig
    seed: int
    cells_by: dict            # Case 1 variant -> its cells
    specs: dict               # Case 1 variant -> its task spec
    refs: dict                # Case 1 variant -> {"heldout": cost, "train": {run: cost}}
    blocks_run: int = 0
    cells_run: int = 0
    wall_s: float = 0.0
    estimate_s: float | None = None   # Case 1's estimate for the cells run (None: none run)

    def report(self, store, out_dir: str, command: str) -> list[str]:
        """REPORT.md, the CSVs and figures in ``out_dir``; returns the file names."""
        from . import report

        with using(store) as st:
            return report.write_report(st, self.cfg, self.cells_by, self.specs, self.refs, out_dir,
                                  command, provenance())


def _case1(cfg: cases.PaperConfig, seed: int):
    cells_by = cases.case1_cells(cfg, seed)
    runs = {k: sorted({c.run for c in cs}) for k, cs in cells_by.items()}
    return cells_by, cases.case1_specs(cfg), runs


def collect_paper(cfg: cases.PaperConfig, store, seed: int = 0, case1=None) -> PaperRun:
    """The paper run's cells, specs and references, running no cell or block (``case1``:
    :func:`_case1`'s, when the caller has it)."""
    cells_by, specs, runs = case1 if case1 is not None else _case1(cfg, seed)
    with using(store) as st:
        refs = pipeline.ensure_refs(st, specs, seed, train_runs=runs)
    return PaperRun(cfg, seed, cells_by, specs, refs)


def block_stage(cfg: cases.PaperConfig, say=None) -> coordinator.Stage:
    """The coordinator's stage for the Case 2/3 blocks the store does not hold yet
    (``say(line)`` is told how many)."""
    def todo(st):
        held = st.block_keys()
        out = [b for b in cases.blocks(cfg) if b.key[0] not in held]
        if say is not None:
            say(f"Cases 2-3: {len(out)} blocks to simulate")
        return out

    def put(st, block, result):
        key, spec = block.key
        payload, wall = result
        st.put_block(key, block.case, block.setting.key, spec, payload, wall)

    return coordinator.Stage("Cases 2-3 blocks", cases.run_block, todo, put,
                             key=lambda b: f"block-{b.key[0]}")


def run_paper(cfg: cases.PaperConfig, store, executor: Executor | None = None, seed: int = 0,
              log=None, progress=None, cell_timeout="auto", lockstep: bool = True) -> PaperRun:
    """Compute the missing references, simulate the pending Case 2/3 blocks, run the pending
    Case 1 cells (``cell_timeout``: as the leaderboard's, :func:`~experiments.leaderboard.
    pipeline.cell_time_limit`), storing everything as it comes back under the store's claim
    (StoreBusy if another coordinator holds it); ``log(line)`` receives progress lines,
    ``progress(n, total, item, result)`` is told of each stored result."""
    executor = executor if executor is not None else Executor()
    t0 = time.perf_counter()
    case1 = cells_by, specs, runs = _case1(cfg, seed)
    cells = [c for cs in cells_by.values() for c in cs]
    model = replace(timemodel.time_model(sorted({c.task for c in cells}, key=lambda s: s.name),
                                         sorted({c.optimizer for c in cells}), log=log),
                    lockstep=lockstep)
    ran: list = []
    say = log if log is not None else (lambda line: None)
    stages = [pipeline.ref_stage(specs, seed, runs), block_stage(cfg, say),
              pipeline.cells_stage(cells, model, cell_timeout, ran=ran,
                                   log=lambda line: say(f"Case 1: {len(cells)} cells; "
                                                        + line))]
    with using(store) as st:
        done = coordinator.run(st, stages, executor, progress=progress, log=log)
        res = collect_paper(cfg, st, seed, case1)
    res.blocks_run, res.cells_run = done.stored["Cases 2-3 blocks"], done.stored["cells"]
    res.estimate_s = (timemodel.estimate_wall(model.jobs_s(ran), executor.workers) if ran
                      else None)
    res.wall_s = time.perf_counter() - t0
    return res
