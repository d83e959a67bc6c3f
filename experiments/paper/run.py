"""`quadatt paper` as a library: ``run_paper(cfg, store, executor) -> PaperRun``.

The Case 2/3 blocks the store does not hold (:func:`.cases.blocks`) and the Case 1 cells it does
not hold (:func:`.cases.case1_cells`) go to the same :class:`~experiments.leaderboard.engine.
Executor` (one process pool for both); the coordinator stores every result as it comes back
(``Store.put_block``, ``Store.put_result``: one transaction each). The Table 2 gains'
references (held-out bank and each run's training scenario) come from the leaderboard's
:func:`~experiments.leaderboard.pipeline.ensure_refs`. :func:`collect_paper` is the same without
running anything (``--report-only``); :meth:`PaperRun.report` writes DIR/REPORT.md.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from experiments.leaderboard.engine import Executor, run_cells
from experiments.leaderboard.pipeline import ensure_refs
from experiments.leaderboard.plan import estimate_wall, pending, time_model
from experiments.runtime.provenance import provenance
from experiments.runtime.store import using

from . import cases as C


@dataclass
class PaperRun:
    """The plan of a paper run and what the store holds for it."""

    cfg: C.PaperConfig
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
        from . import report as R

        with using(store) as st:
            return R.write_report(st, self.cfg, self.cells_by, self.specs, self.refs, out_dir,
                                  command, provenance())


def collect_paper(cfg: C.PaperConfig, store, seed: int = 0) -> PaperRun:
    """The paper run's cells, specs and references, running no cell or block."""
    cells_by = C.case1_cells(cfg, seed)
    specs = C.case1_specs(cfg)
    runs = {k: sorted({c.run for c in cs}) for k, cs in cells_by.items()}
    with using(store) as st:
        refs = ensure_refs(st, specs, seed, train_runs=runs)
    return PaperRun(cfg, seed, cells_by, specs, refs)


def pending_blocks(cfg: C.PaperConfig, store) -> list[C.Block]:
    """The Case 2/3 blocks the store does not hold yet."""
    return [b for b in C.blocks(cfg) if store.get_block(b.key[0]) is None]


def run_paper(cfg: C.PaperConfig, store, executor: Executor | None = None, seed: int = 0,
              log=None) -> PaperRun:
    """Simulate the pending Case 2/3 blocks, run the pending Case 1 cells, store everything
    as it comes back; ``log(line)`` receives progress lines."""
    say = log if log is not None else (lambda line: None)
    executor = executor if executor is not None else Executor()
    t0 = time.perf_counter()
    with using(store) as st:
        todo_b = pending_blocks(cfg, st)
        say(f"Cases 2-3: {len(todo_b)} blocks to simulate")
        for block, (payload, wall) in executor.map_unordered(C.run_block, todo_b):
            key, spec = block.key
            st.put_block(key, block.case, block.setting.key, spec, payload, wall)
        n_cells, est = _run_case1(cfg, st, executor, seed, say)
        res = collect_paper(cfg, st, seed)
    res.blocks_run, res.cells_run, res.estimate_s = len(todo_b), n_cells, est
    res.wall_s = time.perf_counter() - t0
    return res


def _run_case1(cfg, st, executor: Executor, seed: int, say) -> tuple[int, float | None]:
    cells = [c for cs in C.case1_cells(cfg, seed).values() for c in cs]
    model = time_model(sorted({c.task for c in cells}, key=lambda s: s.name),
                       sorted({c.optimizer for c in cells}), log=say)
    todo = pending(cells, st.done_ids() | st.failed_ids(), model.cell_s)
    est = estimate_wall([model.cell_s(c) for c in todo], executor.workers)
    say(f"Case 1: {len(cells)} cells, {len(cells) - len(todo)} stored, {len(todo)} to run "
        f"(estimated {est / 60:.1f} min on {executor.workers} workers)")
    prov = provenance()
    for n, (cell, res) in enumerate(run_cells(todo, executor), 1):
        st.put_result(cell, res, prov)
        say(f"  [{n}/{len(todo)}] {cell.optimizer} run {cell.run} {cell.task.name}: "
            f"{res['status']} ({res['wall_s']:.1f} s)")
    return len(todo), (est if todo else None)
