"""A tuning job: search a controller's gains for the best tracking within an effort budget.

``+experiment=tune controller=<name>`` minimises the final-window max |s1| subject to max |u| <= ``tune.budget``
over the controller's own ``search`` space (declared in its option's YAML: key -> [low, high], log or linear),
with Optuna's TPE sampler (``tune.trials``, ``tune.seed``) and its ``constraints_func``: a trial over the
budget is infeasible, and TPE ranks it behind every feasible one.

Why Optuna (>= 4): TPE with constraints, a seeded sampler, and an RDB storage — the study lives in
``study.db`` (SQLite) in the job folder, so a job killed half-way resumes there (run it again with the same
``hydra.run.dir``) and only the missing trials run, exactly as they would have (:func:`search_one`).  The
search is repeated over ``tune.seeds`` seeds; each seed's best-so-far curve says whether it converged.  Not hydra-optuna-sweeper: its released versions pin
optuna < 3 and SQLAlchemy 1.3, have no constraints, and run one Hydra job (one loop build and library load)
per trial, where gains are runtime parameters and one built loop serves every trial (``loop.with_params``).

Every trial is a row, as a sweep's job is: the gains, every metric, the status; a trial that diverges or
fails is a result (its row says so), never a crash, and neither it nor one over the budget is ever chosen.
The job writes ``trials.parquet`` / ``trials.csv``, the best gains as a controller option
(``conf/controller/tuned_<name>.yaml``: ``hydra.searchpath=[file://<job>/conf] controller=tuned_<name>``
runs them as an ordinary run, with the same numbers), ``report.md`` and the tracking-vs-effort plot.
Nothing here knows Hydra.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from flexlab.claims import floor as accuracy
from flexlab.claims.crosscheck import crosscheck_sim
from flexlab.config.schema import FlexlabConfig, SearchRange, TuneConfig
from flexlab.config.validate import ConfigError, validate
from flexlab.jobs.phases import phase
from flexlab.jobs.tune import progress
from flexlab.metrics import compute_metrics
from flexlab.jobs.tune import studies
from flexlab.jobs.tune.refine import Refiner
from flexlab.runs import infolder, runfiles, testhook
from flexlab.runs.provenance import config_hash
from flexlab.sim import ClosedLoop, build_closed_loop
from flexlab.sim.integrate import Simulator

OBJECTIVE = "max_abs_s1_final"
EFFORT = "max_abs_u"
# What Optuna is told for a run that did not finish (it has no final window): worse than any finished run,
# and infeasible by far, so TPE never builds on it.
UNFINISHED_OBJECTIVE = 1e9
UNFINISHED_VIOLATION = 1e9
STUDY_FILE = "study.db"
TRIALS_PARQUET, TRIALS_CSV = "trials.parquet", "trials.csv"
CONSTRAINT_ATTR = "constraint"


@dataclass
class Search:
    """One seed's search: its trials' rows, its best, the best-so-far curve and whether it converged."""

    seed: int
    rows: list[dict]
    best: dict | None
    curve: list[float]  # best feasible objective after each trial (NaN before the first feasible one)
    improvement: float | None  # relative improvement of the best over the last quarter (None: no feasible trial)
    converged: bool
    restarts: int = 0  # sessions that found this search unfinished by an earlier one (killed, failed)
    interrupted: int = 0  # trials a dead process left running, marked failed and run again


@dataclass
class Tuning:
    """A finished search over every seed: its settings, every trial's row, the chosen one (None: no feasible
    trial), each seed's search, and the chosen trial's cross-check (with ``sim.crosscheck``)."""

    cfg: FlexlabConfig
    settings: TuneConfig
    search: dict[str, SearchRange]
    rows: list[dict]
    best: dict | None
    timings: dict[str, float] = field(default_factory=dict)
    searches: list[Search] = field(default_factory=list)
    confirmed: dict | None = None  # the best gains again at the cross-check's tolerances: value, floor

    @property
    def frame(self) -> pd.DataFrame:
        """Every trial as a row of a table (``trials.parquet``)."""
        return pd.DataFrame(self.rows)

    def best_gains(self) -> dict[str, float] | None:
        """The chosen trial's gains by name (None: no trial was feasible)."""
        return None if self.best is None else {name: self.best[gain_column(name)] for name in self.search}

    @property
    def floor(self) -> float:
        """The accuracy floor of the chosen objective: from its cross-check, else from the tolerances."""
        return self.confirmed["floor"] if self.confirmed else accuracy.tolerance_floor(self.cfg.sim)

    @property
    def converged(self) -> bool:
        """Every seed's search converged (the best stopped improving over its last quarter)."""
        return all(s.converged for s in self.searches)

    @property
    def trial_floor(self) -> float:
        """The accuracy floor of a trial (none is cross-checked but the chosen one): from the tolerances."""
        return accuracy.tolerance_floor(self.cfg.sim)

    def spread(self) -> dict | None:
        """The best objective of each seed's search: min, max and (max - min) / min, and whether every one is
        below the trials' floor (None: a seed found none)."""
        bests = [s.best["objective"] for s in self.searches if s.best is not None]
        if len(bests) != len(self.searches) or not bests:
            return None
        lo, hi = min(bests), max(bests)
        return {"min": lo, "max": hi, "relative": (hi - lo) / lo if lo > 0 else math.inf,
                "below_floor": hi < self.trial_floor}


def gain_column(name: str) -> str:
    """The table column of a searched gain: its config key, as a sweep's swept override."""
    return f"controller.{name}"


def search_space(cfg: FlexlabConfig) -> dict[str, SearchRange]:
    """The controller's declared search space; a ConfigError when it declares none."""
    space = dict(getattr(cfg.controller, "search", None) or {})
    if not space:
        raise ConfigError("controller.search", {}, f"controller '{cfg.controller.name}' declares no search space "
                          "(add `search: {<gain>: {low: ..., high: ..., log: ...}}` to its option)")
    return space


def check(cfg: FlexlabConfig, loop: ClosedLoop) -> dict[str, SearchRange]:
    """The search space, each name a runtime parameter this loop reads (so setting it changes the run)."""
    space = search_space(cfg)
    for name in space:
        if gain_column(name) not in loop.param_slices:
            raise ConfigError(f"controller.search.{name}", name, f"controller.{name} is not a number this loop "
                              "reads (e.g. a bandwidth that explicit gains override): tuning it would change nothing")
    return space


def trial_row(number: int, gains: dict[str, float], metrics: dict, budget: float) -> dict:
    """One trial as a row: gains, status, feasibility, the objective and the budget violation, the metrics."""
    finished = metrics["status"] == "ok" and metrics.get(OBJECTIVE) is not None \
        and math.isfinite(metrics[OBJECTIVE]) and metrics.get(EFFORT) is not None and math.isfinite(metrics[EFFORT])
    violation = float(metrics[EFFORT]) - budget if finished else math.nan
    row = {"trial": number, **{gain_column(k): float(v) for k, v in gains.items()}, "status": metrics["status"],
           "feasible": bool(finished and violation <= 0), "objective": float(metrics[OBJECTIVE]) if finished else math.nan,
           "budget_violation": violation}
    row.update({k: v for k, v in metrics.items() if k not in row})
    return row


def choose(rows: list[dict], floor: float = 0.0) -> dict | None:
    """The feasible, finished trial with the smallest objective; objectives below the accuracy ``floor`` are
    equals, and among equals the least effort wins (then the earliest); None if no trial is feasible."""
    feasible = [r for r in rows if r["feasible"]]
    return min(feasible, key=lambda r: (max(r["objective"], floor), r[EFFORT], r.get("seed", 0), r["trial"])) \
        if feasible else None


def best_so_far(rows: list[dict]) -> list[float]:
    """After each trial (in order), the best feasible objective so far; NaN before the first feasible one."""
    out, best = [], math.inf
    for r in rows:
        if r["feasible"]:
            best = min(best, r["objective"])
        out.append(best if math.isfinite(best) else math.nan)
    return out


def convergence(curve: list[float], tol: float, floor: float) -> tuple[float | None, bool]:
    """(relative improvement of the best over the last quarter of trials, converged): converged when it is at
    most ``tol``, or when the best was already below the accuracy ``floor`` as the quarter began."""
    if not curve or math.isnan(curve[-1]):
        return None, False
    before = curve[len(curve) - 1 - max(1, len(curve) // 4)] if len(curve) > 1 else math.nan
    if math.isnan(before):  # the first feasible trial came in the last quarter
        return math.inf, False
    improvement = (before - curve[-1]) / before if before > 0 else 0.0
    return improvement, improvement <= tol or before < floor


def pareto_front(rows: list[dict]) -> list[dict]:
    """Finished trials no other finished trial beats on both effort (max |u|) and tracking, by effort."""
    done = sorted((r for r in rows if r["status"] == "ok" and math.isfinite(r.get("objective", math.nan))),
                  key=lambda r: (r[EFFORT], r["objective"]))
    front, best = [], math.inf
    for r in done:
        if r["objective"] < best:
            front.append(r)
            best = r["objective"]
    return front


class Evaluator:
    """One built loop and its simulator; :meth:`__call__` runs a set of gains and measures it."""

    def __init__(self, cfg: FlexlabConfig, loop: ClosedLoop | None = None):
        start = time.perf_counter()
        self.cfg = cfg
        self.loop = loop if loop is not None else build_closed_loop(cfg)
        self.search = check(cfg, self.loop)
        self.simulator = Simulator(self.loop, cfg.sim)
        self.build_time_s = time.perf_counter() - start

    def params(self, gains: dict[str, float]) -> np.ndarray:
        """The loop's runtime-parameter vector with these gains set."""
        return self.loop.with_params({gain_column(k): v for k, v in gains.items()})

    def __call__(self, gains: dict[str, float]) -> dict:
        p = self.params(gains)
        result = self.simulator.run(p, self.loop.start_for(p))
        return compute_metrics(result, self.cfg, self.loop.layout)


def run(cfg: FlexlabConfig, folder: Path, evaluator: Evaluator | None = None) -> Tuning:
    """Search (or resume searching) ``cfg.tune.trials`` trials with each of ``tune.seeds`` seeds; the studies
    are kept in ``folder/study.db``; the chosen trial is cross-checked with ``sim.crosscheck``."""
    settings = cfg.tune
    folder = Path(folder)
    storage_path = folder / STUDY_FILE
    studies.check(storage_path, study_name(cfg))  # a damaged or foreign study.db: one line, before any trial
    with phase("tuning: building and compiling the closed loop", cfg.run.progress):
        evaluator = evaluator or Evaluator(cfg)
    infolder.makedirs(folder)
    storage = studies.open_storage(storage_path)
    starts = start_trials(cfg, evaluator.search)
    start = time.perf_counter()
    try:
        searches = [search_one(cfg, storage, seed, evaluator, starts)
                    for seed in range(settings.seed, settings.seed + settings.seeds)]
    finally:
        studies.close(storage)
    ran = time.perf_counter() - start
    rows = [r for s in searches for r in s.rows]
    floor = accuracy.tolerance_floor(cfg.sim)
    best = choose(rows, floor)
    refined = f" + {settings.refine_trials} refinement" if settings.refine_trials else ""
    timings = {"loop build + integrator": evaluator.build_time_s,
               f"{settings.seeds} x ({settings.trials}{refined}) trials (those still to run)": ran}
    confirmed = None
    if best is not None and cfg.sim.crosscheck is not None:
        start = time.perf_counter()
        confirmed = confirm(cfg, evaluator, {name: best[gain_column(name)] for name in evaluator.search}, best)
        timings[f"cross-check of the chosen trial ({cfg.sim.crosscheck})"] = time.perf_counter() - start
    return Tuning(cfg, settings, evaluator.search, rows, best, timings, searches, confirmed)


def search_one(cfg: FlexlabConfig, storage, seed: int, evaluator: Evaluator, starts: list[dict]) -> Search:
    """One seed's study, resumed exactly: trial k is drawn by a sampler seeded with (seed, k) from the k
    finished trials before it, so a study killed and resumed draws what an uninterrupted one draws.  The job's
    folder lock means no other process runs this study: a trial found RUNNING was left by a dead process; it
    is marked failed and its parameters are run again as the next trial."""
    import optuna  # slow to import: only a tuning job pays for it

    settings, search = cfg.tune, evaluator.search
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name=f"{study_name(cfg)}-seed{seed}", storage=storage,
                                sampler=sampler(seed, 0, settings), direction="minimize", load_if_exists=True)
    state = optuna.trial.TrialState
    stale = [t for t in study.trials if t.state == state.RUNNING]
    for t in stale:
        study._storage.set_trial_state_values(t._trial_id, state=state.FAIL)
    done = [t for t in study.trials if t.state == state.COMPLETE]
    planned = study.user_attrs.get("planned", 0)
    restarts = study.user_attrs.get("restarts", 0) + int(bool(stale) or len(done) < min(planned, settings.trials))
    interrupted = study.user_attrs.get("interrupted", 0) + len(stale)
    study.set_user_attr("restarts", restarts)
    study.set_user_attr("interrupted", interrupted)
    study.set_user_attr("planned", max(planned, settings.trials))
    retry = [dict(t.params) for t in stale if set(t.params) == set(search)]

    def objective(trial) -> float:
        return run_trial(trial, index, seed, evaluator, settings.budget, refined=False)

    report = progress.reporter(f"{cfg.controller.name} (seed {seed})", settings.trials,
                               lambda rows: choose(rows, accuracy.tolerance_floor(cfg.sim)), cfg.run.progress)
    for index in range(len(done), settings.trials):
        waiting = any(t.state == state.WAITING for t in study.get_trials(deepcopy=False))
        fixed = starts[index] if index < len(starts) else retry.pop(0) if retry else None
        if fixed is not None and not waiting:
            study.enqueue_trial(fixed)
        study.sampler = sampler(seed, index, settings)
        study.optimize(objective, n_trials=1, callbacks=[report])
    rows = [studies.stored_row(t) for t in study.trials if t.state == state.COMPLETE][:settings.trials]
    if settings.refine_trials:
        rows += refine_one(cfg, storage, seed, evaluator, rows)
    curve = best_so_far(rows)
    improvement, converged = convergence(curve, settings.converged_tol, accuracy.tolerance_floor(cfg.sim))
    return Search(seed, rows, choose(rows, accuracy.tolerance_floor(cfg.sim)), curve, improvement, converged,
                  restarts, interrupted)


def run_trial(trial, index: int, seed: int, evaluator: Evaluator, budget: float, refined: bool) -> float:
    """Run one Optuna trial's gains as trial ``index`` of ``seed``'s search: its row kept in the trial, the
    budget as its constraint; the objective Optuna minimises."""
    gains = {name: trial.suggest_float(name, r.low, r.high, log=r.log) for name, r in evaluator.search.items()}
    testhook.reached(f"trial:{index}")
    row = {"seed": seed, **trial_row(index, gains, evaluator(gains), budget), "refined": refined}
    trial.set_user_attr("row", runfiles.jsonable(row))
    finished = math.isfinite(row["objective"])
    violation = row["budget_violation"] if finished else UNFINISHED_VIOLATION
    trial.set_user_attr(CONSTRAINT_ATTR, [violation])
    if hasattr(trial, "set_constraint"):
        trial.set_constraint("budget", violation)
    return row["objective"] if finished else UNFINISHED_OBJECTIVE


def refine_one(cfg: FlexlabConfig, storage, seed: int, evaluator: Evaluator, rows: list[dict]) -> list[dict]:
    """``tune.refine_trials`` CMA-ES trials from the best admissible of ``rows`` (seed ``seed``'s search), in
    their own study (``<study>-seed<k>-refine<trials>``: the start depends on how many trials came before);
    numbered after them and marked ``refined``.  None when no trial was admissible.  Resumed exactly: the
    finished trials' proposals are asked again and told their recorded rows."""
    import optuna  # slow to import: only a tuning job pays for it

    settings = cfg.tune
    start = choose(rows, accuracy.tolerance_floor(cfg.sim))
    if start is None:
        return []
    name = f"{study_name(cfg)}-seed{seed}-refine{settings.trials}"
    study = optuna.create_study(study_name=name, storage=storage, direction="minimize", load_if_exists=True,
                                sampler=optuna.samplers.RandomSampler(seed=0))  # every trial is enqueued
    state = optuna.trial.TrialState
    for t in study.trials:
        if t.state == state.RUNNING:  # left by a dead process: its proposal is asked again below
            study._storage.set_trial_state_values(t._trial_id, state=state.FAIL)
    done = [studies.stored_row(t) for t in study.trials if t.state == state.COMPLETE]
    refiner = Refiner({k: start[gain_column(k)] for k in evaluator.search}, evaluator.search,
                      int(np.random.SeedSequence([seed, settings.trials, 1]).generate_state(1)[0]))
    report = progress.reporter(f"{cfg.controller.name} (seed {seed}, refinement)", settings.refine_trials,
                               lambda r: choose(r, accuracy.tolerance_floor(cfg.sim)), cfg.run.progress)
    out = []
    for k in range(settings.refine_trials):
        gains = refiner.ask()
        if k >= len(done):
            index = settings.trials + k
            if not any(t.state == state.WAITING for t in study.get_trials(deepcopy=False)):
                study.enqueue_trial(gains)
            study.optimize(lambda trial: run_trial(trial, index, seed, evaluator, cfg.tune.budget, refined=True),
                           n_trials=1, callbacks=[report])
            done.append(studies.stored_row(study.trials[-1]))
        refiner.tell(done[k])
        out.append(done[k])
    return out


def sampler(seed: int, index: int, settings: TuneConfig):
    """TPE for trial ``index`` of the study with ``seed``: its random state from (seed, index) alone."""
    import optuna  # slow to import: only a tuning job pays for it

    state = int(np.random.SeedSequence([seed, index]).generate_state(1)[0])
    native = hasattr(optuna.trial.Trial, "set_constraint")  # Optuna 5; Optuna 4 takes the sampler's constraints_func
    with warnings.catch_warnings():  # constraints_func is experimental in Optuna 4
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(
            seed=state, n_startup_trials=settings.startup_trials,
            **({} if native else {"constraints_func": lambda t: t.user_attrs[CONSTRAINT_ATTR]}))


def start_trials(cfg: FlexlabConfig, search: dict[str, SearchRange]) -> list[dict[str, float]]:
    """The trials every seed's search begins with: the option's own gains (``tune.start_from_option``), then
    ``tune.start_from`` (e.g. a smaller budget's best), each inside the search space, none twice."""
    out = []
    if cfg.tune.start_from_option and (own := option_gains(cfg, search)) is not None:
        out.append(own)
    for gains in cfg.tune.start_from:
        point = {name: float(gains[name]) for name in search if name in gains}
        if len(point) == len(search) and all(search[k].low <= v <= search[k].high for k, v in point.items()) \
                and point not in out:
            out.append(point)
    return out


def confirm(cfg: FlexlabConfig, evaluator: Evaluator, gains: dict[str, float], best: dict) -> dict:
    """The chosen gains run again by ``sim.crosscheck`` at 100 x tighter tolerances: its objective, and the
    accuracy floor that difference gives the chosen objective."""
    second_sim = crosscheck_sim(cfg.sim)
    second_cfg = dataclasses.replace(cfg, sim=second_sim)
    p = evaluator.params(gains)
    metrics = compute_metrics(Simulator(evaluator.loop, second_sim).run(p, evaluator.loop.start_for(p)), second_cfg,
                              evaluator.loop.layout)
    value = metrics.get(OBJECTIVE)
    return {"integrator": second_sim.integrator, "rtol": second_sim.rtol, "status": metrics["status"],
            "objective": value, "max_abs_u": metrics.get(EFFORT),
            "floor": accuracy.crosscheck_floor(best["objective"], value, second_sim)}


def study_name(cfg: FlexlabConfig) -> str:
    """The study a config continues: its hash with ``tune.trials``, the seeds, the refinement and the
    convergence mark left out (asking for more trials or seeds goes on); each seed's study is
    ``<name>-seed<k>``, its refinement's ``<name>-seed<k>-refine<trials>``."""
    same = dataclasses.replace(cfg, tune=dataclasses.replace(cfg.tune, trials=0, seed=0, seeds=1, converged_tol=0.05,
                                                             refine_trials=0))
    return f"tune-{config_hash(same)}"


def option_gains(cfg: FlexlabConfig, search: dict[str, SearchRange]) -> dict[str, float] | None:
    """The option's own values of the searched gains, when each is one number inside its range (trial 0)."""
    out = {}
    for name, r in search.items():
        value = cfg.controller
        for part in name.split("."):
            value = getattr(value, part)
        if isinstance(value, (list, tuple)):
            if len(set(value)) != 1:
                return None
            value = value[0]
        if not r.low <= float(value) <= r.high:
            return None
        out[name] = float(value)
    return out


def tuned_option(tuning: Tuning) -> dict:
    """The best gains as a complete controller option: the searched controller with those gains, for this plant."""
    cfg = tuning.cfg
    tree = dataclasses.asdict(cfg.controller)
    for name, value in tuning.best_gains().items():
        node = tree
        *parents, leaf = name.split(".")
        for part in parents:
            node = node[part]
        node[leaf] = float(value)
    tree["tuned_for"] = cfg.plant.name
    return {"defaults": [f"{cfg.controller.name}_schema", "_self_"], **tree}


def with_gains(cfg: FlexlabConfig, gains: dict[str, float]) -> FlexlabConfig:
    """``cfg`` with the controller's gains set (one number serves every joint), validated again."""
    def put(node, dotted: str, value: float):
        head, _, rest = dotted.partition(".")
        inner = float(value) if not rest else put(getattr(node, head), rest, value)
        return dataclasses.replace(node, **{head: inner})

    controller = cfg.controller
    for name, value in gains.items():
        controller = put(controller, name, value)
    return validate(dataclasses.replace(cfg, controller=controller))


def gain_overrides(gains: dict[str, float]) -> list[str]:
    """The gains as command-line overrides (``controller.c1=12.477...``, every digit kept)."""
    return [f"{gain_column(k)}={float(v)!r}" for k, v in gains.items()]


def option_name(cfg: FlexlabConfig) -> str:
    """The controller option the tuned gains are written as (``tuned_<controller>``)."""
    return f"tuned_{cfg.controller.name}"


def summary_line(tuning: Tuning) -> str:
    """The search in one line: trials by status, how many kept the budget, the chosen gains and their numbers,
    the effort they used, the seeds' spread and whether every search converged."""
    counts = pd.Series([r["status"] for r in tuning.rows]).value_counts().to_dict()
    feasible = sum(r["feasible"] for r in tuning.rows)
    seeds = f"{len(tuning.searches)} seed{'s' if len(tuning.searches) != 1 else ''}"
    head = (f"{len(tuning.rows)} trials over {seeds} ({', '.join(f'{n} {s}' for s, n in counts.items())}; "
            f"{feasible} within budget)")
    if tuning.best is None:
        return f"{head}; no trial finished within max|u| <= {tuning.settings.budget:g}"
    gains = ", ".join(f"{k}={v:.4g}" for k, v in tuning.best_gains().items())
    refined = " (CMA-ES refinement)" if tuning.best.get("refined") else ""
    return (f"{head}; best: seed {tuning.best.get('seed', tuning.settings.seed)} trial {tuning.best['trial']}{refined}: "
            f"{gains}: max|s1|_final={objective_text(tuning)} max|u|={tuning.best[EFFORT]:.4g} "
            f"({effort_used(tuning)}); {'converged' if tuning.converged else 'NOT converged'}")


def objective_text(tuning: Tuning) -> str:
    """The chosen objective, or ``< floor`` when it is below what the integrator resolves."""
    return accuracy.shown(tuning.best["objective"], tuning.floor, lambda v: f"{v:.4g}")


def effort_used(tuning: Tuning) -> str:
    """The chosen trial's effort against the budget (``8.4 of 155 N m, 5 %``)."""
    used = tuning.best[EFFORT]
    return f"uses {used:.3g} of {tuning.settings.budget:g} N m, {100 * used / tuning.settings.budget:.0f} %"


__all__ = ["Evaluator", "Search", "Tuning", "best_so_far", "check", "choose", "convergence", "pareto_front", "run", "search_space", "summary_line",
           "trial_row", "tuned_option"]
