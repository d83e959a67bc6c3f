"""What `quadatt paper` reruns: the plan of Cases 1-3 and the sensitivity settings.

Case 1 (Fig. 3, Table 2) is a set of leaderboard cells (``experiments.leaderboard.plan``
``make_cells``: task x optimizer x run with common training gusts and a held-out bank of 32
gust seeds), run by the leaderboard's engine and kept in its store. Cases 2 and 3 evaluate the
paper's gains (Tables 2, 5, 6) on gust seeds 0..N-1 with traces (for the per-sample eq. (51));
each (case, setting) block is stored as one row of the table ``paper_evals`` in the same SQLite
file, so a rerun or ``--report-only`` reads it back instead of simulating again.

A *setting* is a set of model options around the defaults as printed (no torque limits, tanh in
sig, zoh gust held 0.1 s, eq. (7)'s yaw term as printed, the ESO numbers of docs/model.md #17,
robustness per sample as eq. (51) prints it): the sensitivity tables recompute every verdict
of Cases 2 and 3 under each one. A failed episode records the channel that lost control and
when (:func:`lost_channel`, docs/model.md #26).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from experiments.leaderboard import plan, specs

PAPER_OPTIMIZERS = ("afoa", "foa", "iga")
CONTROLLERS = ("nftsmc-leso", "smc-leso", "ladrc")
OBSERVERS = ("leso", "eso")
CASE3_CHANNEL = "roll"   # docs/model.md #20
CASE2_CHANNEL = "pitch"  # docs/model.md #21


@dataclass(frozen=True)
class PaperConfig:
    name: str
    runs: int                    # Case 1 runs per optimizer
    budget: int                  # Case 1 evaluations per run (G_s x T_max = 2000)
    horizon: float | None        # Case 1 horizon (None: 10 s, docs/model.md #18)
    seeds2: int                  # Case 2 gust seeds per amplitude
    amplitudes: tuple[float, ...]
    seeds3: int                  # Case 3 gust seeds
    uniform_limits: tuple[float, ...]   # N m, the uniform torque-limit sweep
    case1_extra: bool            # Case 1 sensitivity cells (mean cost, torque-limited)
    more_seeds: int              # a setting with this many seeds (0: none)
    label: str


def _grid(n):
    return tuple(float(f"{a:.4g}") for a in np.logspace(-2, 2, n))


CONFIGS = {
    "quick": PaperConfig("quick", runs=2, budget=60, horizon=2.0, seeds2=3,
                         amplitudes=_grid(5), seeds3=3, uniform_limits=(1.0, 5.0),
                         case1_extra=False, more_seeds=0,
                         label="QUICK (smoke test): Case 1 with 2 runs, budget 60 and 2 s "
                               "horizons; 3 gust seeds in Cases 2-3; 5 amplitudes; a reduced "
                               "sensitivity grid. Not the paper's settings: no verdict of a quick "
                               "report is a result."),
    "full": PaperConfig("full", runs=10, budget=2000, horizon=None, seeds2=10,
                        amplitudes=_grid(13), seeds3=10,
                        uniform_limits=(0.5, 1.0, 2.0, 3.0, 5.0, 10.0),
                        case1_extra=True, more_seeds=30,
                        label="full: Case 1 with the paper's settings (G_s = 20, T_max = 100: "
                              "2000 evaluations, 10 s), 10 paired runs per optimizer; 10 gust "
                              "seeds in Cases 2-3; 13 amplitudes on [0.01, 100]"),
}


def get_config(quick: bool, runs: int | None = None) -> PaperConfig:
    cfg = CONFIGS["quick" if quick else "full"]
    if runs is not None:
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
            raise ValueError(f"runs must be an integer >= 1, got {runs!r}")
        cfg = PaperConfig(**{**cfg.__dict__, "runs": runs})
    return cfg


# ------------------------------------------------------------------------------------------------
# Case 1: leaderboard cells
# ------------------------------------------------------------------------------------------------
def case1_optimizers() -> tuple[list[str], list[str]]:
    """(the paper's three, our other AFOA/FOA readings found by name prefix)."""
    import optimizers

    names = optimizers.available()
    ours = [n for n in names if n.startswith(("afoa", "foa")) and n not in PAPER_OPTIMIZERS]
    return [n for n in PAPER_OPTIMIZERS if n in names], ours


MEAN_WEIGHTS = (1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0)


def case1_specs(cfg: PaperConfig) -> dict[str, specs.TaskSpec]:
    """The Case 1 task (the leaderboard's ``paper-step``) and, in the full plan, two
    sensitivity variants: the channel-mean cost and the assumed torque limits (docs/model.md #7)."""
    out = {"main": specs.TASKS["paper-step"]}
    if cfg.case1_extra:
        out["mean"] = specs.TaskSpec(
            "paper-step-mean", "paper-step", overrides=(("weights", MEAN_WEIGHTS),),
            description="Case 1 with the channel mean of the ITSEs as the cost (weights 1/3)")
        out["limited"] = specs.TASKS["paper-step-limited"]
    if cfg.horizon is not None:
        out = {k: s.with_horizon(cfg.horizon) for k, s in out.items()}
    return out


def case1_cells(cfg: PaperConfig, seed: int = 0) -> dict[str, list]:
    """Cells per Case 1 variant (``main``: every AFOA/FOA reading and IGA; the sensitivity
    variants: the paper's three)."""
    paper, ours = case1_optimizers()
    out = {}
    for key, spec in case1_specs(cfg).items():
        names = paper + ours if key == "main" else paper
        out[key] = plan.make_cells([spec], names, cfg.runs, cfg.budget, seed)
    return out


# ------------------------------------------------------------------------------------------------
# settings of Cases 2 and 3
# ------------------------------------------------------------------------------------------------
ESO_PRINTED = (0.5, 0.25, 0.01)   # (alpha1, alpha2, delta) of eq. (54), docs/model.md #17
CASES = ("case2", "case3")


@dataclass(frozen=True)
class Setting:
    """Model options of one sensitivity row (``torque_limit`` as SimConfig takes it).

    ``robustness``: "per-sample" is eq. (51) as printed, a Pearson correlation over the
    samples, so it is the baseline; "continuous" is ours (the integral form with the
    integrator's weights, docs/model.md #22). ``cases``: the cases the setting changes (the ESO
    options touch only Case 2, the roll/pitch-only limit sweep is drawn for Case 3).
    """

    key: str
    label: str
    torque_limit: object = None
    sig: str = "tanh"
    gust: str = "zoh"
    yaw: str = "printed"
    hold: float = 0.1           # s, zoh gust hold time (docs/model.md #3)
    eso: tuple[float, float, float] = ESO_PRINTED
    seeds_factor: float = 1.0   # seeds = round(factor x the case's seeds)
    robustness: str = "per-sample"
    metric_only: bool = False   # same simulations as the baseline, another metric form
    cases: tuple[str, ...] = CASES
    extra: dict = field(default_factory=dict)

    def sim_json(self) -> dict:
        tl = self.torque_limit
        if isinstance(tl, (tuple, list, np.ndarray)):
            tl = [float(x) for x in tl]
        return {"torque_limit": tl, "sig": self.sig, "gust": self.gust, "yaw": self.yaw,
                "hold": float(self.hold), "eso": [float(x) for x in self.eso]}

    def overrides(self) -> dict:
        from quad_att_env import GustSpec

        tl = self.torque_limit
        if isinstance(tl, list):
            tl = tuple(tl)
        a1, a2, delta = self.eso
        return {"torque_limit": tl, "sig": self.sig,
                "gust": GustSpec(law=self.gust, yaw=self.yaw, hold=self.hold),
                "eso_alpha1": a1, "eso_alpha2": a2, "eso_delta": delta}

    def n_seeds(self, base: int) -> int:
        return max(1, int(round(self.seeds_factor * base)))


def limit_assumptions() -> str:
    """How the derived torque limits are obtained, with what is assumed (docs/model.md #6, #7)."""
    from quad_att_env import PAPER_PARAMS

    lim = PAPER_PARAMS.paper_torque_limit
    return (f"{lim[0]:.3f}, {lim[1]:.3f}, {lim[2]:.3f} N m from Table 1's m and l with an "
            f"assumed thrust-to-weight ratio {PAPER_PARAMS.thrust_to_weight:g} and an assumed "
            f"k_M/k_T = {PAPER_PARAMS.yaw_moment_ratio:g} m (Table 1's k_M is unusable)")


def _limit_settings(cfg: PaperConfig) -> tuple[list[Setting], tuple]:
    from quad_att_env import PAPER_PARAMS

    lim = [float(x) for x in PAPER_PARAMS.paper_torque_limit]
    rp = (lim[0], lim[1], math.inf)
    out = [Setting("paper-limit", "assumed torque limits (" + limit_assumptions() + ")",
                   torque_limit="paper"),
           Setting("rp-limit", f"assumed limits on roll and pitch only ({lim[0]:.3f}, "
                               f"{lim[1]:.3f}, inf N m)", torque_limit=rp)]
    out += [Setting(f"uniform-{u:g}", f"uniform limit {u:g} N m on all channels",
                    torque_limit=float(u)) for u in cfg.uniform_limits]
    out += [Setting(f"rp-uniform-{u:g}", f"limit {u:g} N m on roll and pitch only, yaw free",
                    torque_limit=(float(u), float(u), math.inf), cases=("case3",))
            for u in cfg.uniform_limits]
    return out, rp


def settings(cfg: PaperConfig) -> list[Setting]:
    """Baseline first, then one change at a time, then the combinations the brief names."""
    limits, rp = _limit_settings(cfg)
    out = [
        Setting("printed", "as printed (no torque limit, tanh, zoh gust held 0.1 s, yaw as "
                           "printed, the ESO of docs/model.md #17, robustness per sample as "
                           "eq. (51))"),
        Setting("continuous", "robustness in our continuous form (docs/model.md #22)",
                robustness="continuous", metric_only=True),
        Setting("hold-0.25", "zoh gust held 0.25 s instead of 0.1 s", hold=0.25),
        Setting("eso-alpha", "ESO alpha1 = 0.75, alpha2 = 0.5 (printed reading 0.5, 0.25)",
                eso=(0.75, 0.5, ESO_PRINTED[2]), cases=("case2",)),
        Setting("eso-delta", "ESO delta = 0.1 (printed reading 0.01)",
                eso=(ESO_PRINTED[0], ESO_PRINTED[1], 0.1), cases=("case2",)),
        Setting("eso-linear", "ESO alpha1 = alpha2 = 1: fal is linear, the ESO is the LESO",
                eso=(1.0, 1.0, ESO_PRINTED[2]), cases=("case2",)),
    ]
    out += limits + [
        Setting("signed-yaw", "yaw gust signed with eq. (1)'s rotor pattern", yaw="signed"),
        Setting("paper-limit+signed", "assumed torque limits + signed yaw gust",
                torque_limit="paper", yaw="signed"),
        Setting("sign", "sig with sign(x) instead of tanh(x)", sig="sign"),
        Setting("rp-limit+sign", "roll/pitch limits + sig with sign(x)", torque_limit=rp,
                sig="sign"),
        Setting("filtered", "filtered (Ornstein-Uhlenbeck) gust law", gust="filtered"),
    ]
    if cfg.seeds3 >= 6:
        out.append(Setting("first-3-seeds", "only the first 3 gust seeds", seeds_factor=0.0,
                           metric_only=True, extra={"n": 3}))
    if cfg.more_seeds:
        out.append(Setting(f"seeds-{cfg.more_seeds}", f"{cfg.more_seeds} gust seeds",
                           seeds_factor=cfg.more_seeds / cfg.seeds3))
    return out


def source_of(s: Setting, all_settings: list[Setting]) -> Setting:
    """The setting whose simulations a metric-only setting reads."""
    if not s.metric_only:
        return s
    for t in all_settings:
        if not t.metric_only and t.sim_json() == s.sim_json() and t.seeds_factor == 1.0:
            return t
    raise AssertionError(f"no simulated setting for {s.key}")


# ------------------------------------------------------------------------------------------------
# Case 2 and Case 3 evaluations
# ------------------------------------------------------------------------------------------------
def lost_channel(res) -> str | None:
    """The channel that lost control (docs/model.md #26) in a failed run: the one whose error
    or rate is largest against its bound at the last recorded step; None if the run finished."""
    from quad_att_env.metrics import ERROR_BOUND, ERROR_RATE_BOUND
    from quad_att_env.params import CHANNELS

    tr = res.traces
    if not (res.diverged or getattr(res, "lost", False)) or len(tr["t"]) == 0:
        return None
    e = np.abs(tr["reference"][-1] - tr["angle"][-1]) / ERROR_BOUND
    w = np.abs(tr["rate"][-1]) / ERROR_RATE_BOUND
    score = np.maximum(np.where(np.isfinite(e), e, np.inf), np.where(np.isfinite(w), w, np.inf))
    return CHANNELS[int(np.argmax(score))]


def _episode_record(res, channel: str) -> dict:
    from quad_att_env.metrics import from_traces
    from quad_att_env.params import CHANNELS

    m = res.metrics[channel]
    # a failed run (numerical guard or loss of control, docs/model.md #26) has no Table 3
    # metrics: its traces stop at t_div, so RMSE and MeanE would describe a short, early run
    failed = bool(res.diverged or getattr(res, "lost", False))
    rec = {"diverged": failed, "lost": bool(getattr(res, "lost", False)), "t_div": res.t_div,
           "channel": lost_channel(res),
           **{k: float(m[k]) for k in ("itse", "rmse", "me", "mean_e", "mae", "robustness",
                                       "max_abs_u", "tv_u")},
           "peak_u": [float(res.metrics[c]["max_abs_u"]) for c in CHANNELS]}
    rec["robustness_ps"] = (float(from_traces(res.traces)[channel]["robustness"])
                            if not failed and len(res.traces["t"]) > 2 else math.nan)
    return rec


def run_case3(setting: Setting, n_seeds: int) -> dict:
    """Per controller, per gust seed 0..n-1: the roll metrics of Case 3 with Tables 2/5/6."""
    import quad_att_env as qa

    out = {}
    for c in CONTROLLERS:
        task = qa.make_task("paper-cosine", controller=c, **setting.overrides())
        g = qa.paper_gains(c)
        out[c] = [_episode_record(task.simulate(g, seed=s), CASE3_CHANNEL)
                  for s in range(n_seeds)]
    return {"seeds": list(range(n_seeds)), "controllers": out}


def run_case2(setting: Setting, n_seeds: int, amplitudes) -> dict:
    """Per observer and amplitude, per gust seed: pitch metrics of Case 2 (Table 2 gains)."""
    import quad_att_env as qa

    g = qa.paper_gains("nftsmc-leso")
    out = {}
    for o in OBSERVERS:
        out[o] = []
        for a in amplitudes:
            task = qa.make_task("paper-step", observer=o, amplitude=float(a),
                                **setting.overrides())
            out[o].append([_episode_record(task.simulate(g, seed=s), CASE2_CHANNEL)
                           for s in range(n_seeds)])
    return {"seeds": list(range(n_seeds)), "amplitudes": [float(a) for a in amplitudes],
            "observers": out}


# ------------------------------------------------------------------------------------------------
# the stored blocks of Cases 2 and 3 (the store's ``paper_evals`` table)
# ------------------------------------------------------------------------------------------------
#: what an episode record holds (2: the channel that lost control); part of a block's key
RECORD_VERSION = 2


def eval_key(case: str, setting: Setting, n_seeds: int, amplitudes=None) -> tuple[str, dict]:
    import quad_att_env

    spec = {"case": case, "sim": setting.sim_json(), "n_seeds": n_seeds,
            "amplitudes": None if amplitudes is None else [float(a) for a in amplitudes],
            "version": quad_att_env.__version__, "record": RECORD_VERSION}
    return specs.digest(spec), spec


def get_eval(store, key: str):
    """The stored payload of the block ``key`` (:func:`eval_key`), or None."""
    return store.get_block(key)


def put_eval(store, key, case, setting: Setting, spec, payload, wall_s) -> None:
    store.put_block(key, case, setting.key, spec, payload, wall_s)


@dataclass(frozen=True)
class Block:
    """One Case 2/3 block to simulate: a job for the executor (picklable)."""

    case: str                    # "case2" | "case3"
    setting: Setting
    n_seeds: int
    amplitudes: tuple[float, ...] | None = None

    @property
    def key(self) -> tuple[str, dict]:
        return eval_key(self.case, self.setting, self.n_seeds, self.amplitudes)


def blocks(cfg: PaperConfig) -> list[Block]:
    """Every simulated block of the config's settings (metric-only settings read another's)."""
    out = []
    for s in settings(cfg):
        if s.metric_only:
            continue
        if "case3" in s.cases:
            out.append(Block("case3", s, s.n_seeds(cfg.seeds3)))
        if "case2" in s.cases:
            out.append(Block("case2", s, s.n_seeds(cfg.seeds2), cfg.amplitudes))
    return out


def run_block(block: Block) -> tuple[dict, float]:
    """(payload, wall seconds) of one block (worker side: returns, never writes)."""
    t0 = time.perf_counter()
    if block.case == "case3":
        payload = run_case3(block.setting, block.n_seeds)
    else:
        payload = run_case2(block.setting, block.n_seeds, block.amplitudes)
    return payload, time.perf_counter() - t0
