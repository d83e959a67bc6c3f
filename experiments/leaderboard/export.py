"""Stored runs exported in the IOHprofiler format, for IOHanalyzer and iohinspector.

:func:`export_ioh` writes what IOH's own ``ioh.logger.Analyzer`` writes (ioh >= 0.3): one
folder per algorithm (``out_dir/<optimizer>/``), in it one ``IOHprofiler_f<id>_<name>.json``
per function and its data file ``data_f<id>_<name>/IOHprofiler_f<id>_DIM<d>.dat``: a header
line ``evaluations raw_y`` starting each run, then one line per improvement (the Analyzer's
``on_improvement`` trigger). No ioh package is needed to write it.

What is written:

* **function** ``<task>`` (id :func:`.ioh.function_id`, from the task spec's hash, so the same
  task spec has the same id in every export and in :func:`.ioh.task_problem`; a name shared
  by two specs in one export, e.g. quick and default horizons, gets the spec hash appended),
  dimension 12, minimised: one **run per stored cell** (``status == "done"``; failed cells
  are counted, not written), its rows the store's ``history`` -- ``(evaluation, new best
  training cost)`` -- exactly, and in the JSON ``evals`` (the cell's evaluations),
  ``best`` (evaluation, final training cost, best gains), ``instance = run + 1`` (runs of one
  index share their training scenarios, as IOH instances share a transformation);
* **run attributes** (IOH's float attributes, listed in ``run_attributes``): ``run``,
  ``optimizer_seed``, ``plan_seed``, ``budget``, ``heldout_cost`` (the final incumbent on the
  held-out bank); and beside them, as extra keys of each run (IOHanalyzer and iohinspector
  ignore unknown keys): ``cell_id``, ``train_seeds``, ``train_inertia``, ``heldout_curve``
  (the anytime held-out scores ``[(evaluation, held-out cost of the incumbent)]``);
* **experiment attributes** (IOH writes strings; readers such as iohinspector turn literals
  into numbers): ``task``, ``task_hash``, ``horizon``, ``train_gusts``, ``train_inertia``,
  ``heldout_gusts``, ``heldout_inertia``, ``heldout_hash``, ``version``; and as extra
  top-level keys of the JSON (structured, so not attributes): ``task_spec`` (the spec) and
  ``optimizer_identity`` (the cell's ``params``, the optimizer's identity);
* **held-out scores** -- function ``<task>/heldout`` (id + 30000), a one-shot problem: every
  run is ONE scoring of a final answer on the held-out bank, one row ``1 <held-out cost>``:
  one run per cell (its final incumbent; same instance and run attributes as above) and one
  run per ``evaluate-agent`` policy (store ``policies`` rows with ``status == "done"``; the
  algorithm ``agent:<agent spec>[:<mode>]``, run attributes ``seed``, ``plan_seed``,
  ``timesteps``, ``train_steps``, ``train_episodes``, ``heldout_episodes``; extra keys
  ``policy_id``, ``loaded_from``). So IOHanalyzer's fixed-budget view of this function at
  budget 1 compares optimizers' final answers and policies on the same bank. The anytime
  held-out curve is not a second IOH trace: IOHanalyzer takes the best-so-far of ``raw_y``,
  which on held-out scores would select on the test bank.

COCO: ``cocopp`` post-processes the ``bbob``-family suites it knows (it reads function ids
as BBOB function numbers, targets relative to a known optimum ``fopt``); our tasks have no
known optimum and are not BBOB functions, so a COCO export would have to fake both. We do not
write one (docs/plugins.md).
"""
from __future__ import annotations

import json
import os
import re
from collections import defaultdict

from .ioh import function_id, task_attributes
from .specs import TaskSpec

__all__ = ["export_ioh"]

FORMAT_VERSION = "0.3.22"   # the ioh version whose Analyzer output this layout follows
DIM = 12
RUN_ATTRIBUTES = ("run", "optimizer_seed", "plan_seed", "budget", "heldout_cost")
POLICY_ATTRIBUTES = ("seed", "plan_seed", "timesteps", "train_steps", "train_episodes",
                     "heldout_episodes")


def _safe(name: str) -> str:
    """A file-name-safe rendering of an algorithm or function name."""
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", name)


def _spec(row) -> TaskSpec:
    d = dict(row.task_spec)
    d["overrides"] = tuple(tuple(kv) for kv in d["overrides"])
    return TaskSpec(**d)


def _functions(rows) -> dict:
    """task_hash -> (TaskSpec, function name): the hash is appended where one name has
    several specs in this export. (Policies name their task by hash only: one whose task has
    no exported run is skipped, its spec is not in the store.)"""
    specs = {r.task_hash: _spec(r) for r in rows}
    names = defaultdict(set)
    for h, s in specs.items():
        names[s.name].add(h)
    return {h: (s, s.name if len(names[s.name]) == 1 else f"{s.name}-{h[:8]}")
            for h, s in specs.items()}


def _float_attrs(row, keys) -> dict:
    return {k: float(getattr(row, k)) for k in keys if getattr(row, k) is not None}


def _cell_run(row) -> dict:
    return {"instance": int(row.run) + 1, "evals": int(row.evaluations),
            "best": {"evals": int(row.history[-1][0]), "y": float(row.final_cost),
                     "x": [float(g) for g in row.best_gains]},
            **_float_attrs(row, RUN_ATTRIBUTES),
            "cell_id": row.cell_id, "heldout_hash": row.heldout_hash,
            "train_seeds": row.train_seeds,
            "train_inertia": row.train_inertia, "heldout_curve": row.heldout_curve}


def _write(folder, fid, fname, algorithm, info, exp_attrs, run_attrs, runs, lines,
           extra) -> str:
    """One IOHprofiler JSON + .dat pair (``runs`` and the per-run ``lines`` in order)."""
    data_dir = f"data_f{fid}_{_safe(fname)}"
    dat = f"{data_dir}/IOHprofiler_f{fid}_DIM{DIM}.dat"
    os.makedirs(os.path.join(folder, data_dir), exist_ok=True)
    with open(os.path.join(folder, dat), "w") as f:
        for rows in lines:
            f.write("evaluations raw_y\n")
            f.writelines(f"{int(n)} {float(y)!r}\n" for n, y in rows)
    meta = {"version": FORMAT_VERSION, "suite": "quadatt", "function_id": fid,
            "function_name": fname, "maximization": False,
            "algorithm": {"name": algorithm, "info": info},
            "experiment_attributes": [{k: str(v)} for k, v in exp_attrs.items()],
            "run_attributes": list(run_attrs), "attributes": ["evaluations", "raw_y"],
            "scenarios": [{"dimension": DIM, "path": dat, "runs": runs}], **extra}
    path = os.path.join(folder, f"IOHprofiler_f{fid}_{_safe(fname)}.json")
    with open(path, "w") as f:
        json.dump(meta, f, indent=1)
    return path


def export_ioh(rows, out_dir, policies=()) -> dict:
    """Write ``rows`` (``Store.runs()``) and ``policies`` (``Store.policies()``) to
    ``out_dir`` in the IOHprofiler format; see the module docstring. Returns ``{"files":
    [json paths], "runs": n, "policies": n, "skipped": [reasons]}``."""
    rows = list(rows)
    done = [r for r in rows if r.status == "done"]
    skipped = [f"{r.optimizer} on {r.task} run {r.run}: {r.status}"
               for r in rows if r.status != "done"]
    funcs = _functions(done)
    groups = defaultdict(list)           # (optimizer, task_hash) -> rows
    for r in sorted(done, key=lambda r: (r.optimizer, r.task_hash, r.run)):
        groups[(r.optimizer, r.task_hash)].append(r)
    os.makedirs(out_dir, exist_ok=True)
    files = []
    for (opt, th), rs in groups.items():
        spec, fname = funcs[th]
        folder = os.path.join(out_dir, _safe(opt))
        exp = {**task_attributes(spec),
               "heldout_hash": ",".join(sorted({r.heldout_hash for r in rs})),
               "version": ",".join(sorted({r.version for r in rs}))}
        extra = {"task_spec": spec.to_json(),
                 "optimizer_identity": json.loads(rs[0].params)}
        runs = [_cell_run(r) for r in rs]
        files.append(_write(folder, function_id(spec), fname, opt, "quad-att-env leaderboard",
                            exp, RUN_ATTRIBUTES, runs, [r.history for r in rs], extra))
        held = [{**run, "evals": 1, "best": {**run["best"], "evals": 1,
                                             "y": float(r.heldout_cost)}}
                for run, r in zip(runs, rs)]
        files.append(_write(folder, function_id(spec, heldout=True), f"{fname}/heldout", opt,
                            "final incumbent on the held-out bank", exp, RUN_ATTRIBUTES, held,
                            [[(1, r.heldout_cost)] for r in rs], extra))
    banks = defaultdict(set)
    for r in done:
        banks[r.task_hash].add(r.heldout_hash)
    n_pol = _export_policies(policies, funcs, banks, out_dir, files, skipped)
    return {"files": files, "runs": len(done), "policies": n_pol, "skipped": skipped}


def _export_policies(policies, funcs, banks, out_dir, files, skipped) -> int:
    groups = defaultdict(list)           # (algorithm, task_hash) -> policy rows
    for p in policies:
        if p.status != "done":
            skipped.append(f"policy {p.agent} on {p.task}: {p.status}")
        elif p.task_hash not in funcs:
            skipped.append(f"policy {p.agent} on {p.task}: no stored run of task spec "
                           f"{p.task_hash} in this export")
        elif p.heldout_hash not in banks[p.task_hash]:
            skipped.append(f"policy {p.agent} on {p.task}: scored on held-out bank "
                           f"{p.heldout_hash}, the runs on {sorted(banks[p.task_hash])}")
        else:
            algo = f"agent:{p.agent}" + (f":{p.mode}" if p.mode else "")
            groups[(algo, p.task_hash)].append(p)
    n = 0
    for (algo, th), ps in sorted(groups.items()):
        spec, fname = funcs[th]
        ps = sorted(ps, key=lambda p: p.policy_id)
        runs = [{"instance": 1, "evals": 1,
                 "best": {"evals": 1, "y": float(p.heldout_cost), "x": []},
                 **_float_attrs(p, POLICY_ATTRIBUTES), "policy_id": p.policy_id,
                 "loaded_from": p.loaded_from} for p in ps]
        exp = {**task_attributes(spec), "heldout_hash": ps[0].heldout_hash,
               "version": ",".join(sorted({p.version for p in ps}))}
        files.append(_write(os.path.join(out_dir, _safe(algo)), function_id(spec, heldout=True),
                            f"{fname}/heldout", algo, "evaluate-agent policy on the held-out "
                            "bank", exp, POLICY_ATTRIBUTES, runs,
                            [[(1, p.heldout_cost)] for p in ps],
                            {"task_spec": spec.to_json(), "agent": ps[0].agent,
                             "mode": ps[0].mode}))
        n += len(ps)
    return n
