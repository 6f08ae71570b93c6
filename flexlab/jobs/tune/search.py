"""A tuning job: search a controller's gains for the best tracking within an effort budget.

``+experiment=tune controller=<name>`` minimises the final-window max |s1| subject to max |u| <= ``tune.budget``
over the controller's own ``search`` space (declared in its option's YAML: key -> [low, high], log or linear),
with Optuna's TPE sampler (``tune.trials``, ``tune.seed``) and its ``constraints_func``: a trial over the
budget is infeasible, and TPE ranks it behind every feasible one.

Why Optuna (>= 4): TPE with constraints, a seeded sampler, and an RDB storage — the study lives in
``study.db`` (SQLite) in the job folder, so a job killed half-way resumes there (run it again with the same
``hydra.run.dir``) and only the missing trials run.  Not hydra-optuna-sweeper: its released versions pin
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

from flexlab.config.schema import FlexlabConfig, SearchRange, TuneConfig
from flexlab.config.validate import ConfigError, validate
from flexlab.metrics import compute_metrics
from flexlab.runs import infolder, runfiles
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
class Tuning:
    """A finished search: its settings, every trial's row, the chosen one (None: no feasible trial)."""

    cfg: FlexlabConfig
    settings: TuneConfig
    search: dict[str, SearchRange]
    rows: list[dict]
    best: dict | None
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def frame(self) -> pd.DataFrame:
        """Every trial as a row of a table (``trials.parquet``)."""
        return pd.DataFrame(self.rows)

    def best_gains(self) -> dict[str, float] | None:
        """The chosen trial's gains by name (None: no trial was feasible)."""
        return None if self.best is None else {name: self.best[gain_column(name)] for name in self.search}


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


def choose(rows: list[dict]) -> dict | None:
    """The feasible, finished trial with the smallest objective (the earliest on a tie); None if there is none."""
    feasible = [r for r in rows if r["feasible"]]
    return min(feasible, key=lambda r: (r["objective"], r["trial"])) if feasible else None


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
    """Search (or resume searching) ``cfg.tune.trials`` trials; the study is kept in ``folder/study.db``."""
    import optuna  # slow to import: only a tuning job pays for it

    settings = cfg.tune
    evaluator = evaluator or Evaluator(cfg)
    search, budget = evaluator.search, settings.budget
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    infolder.makedirs(Path(folder))
    storage = optuna.storages.RDBStorage(f"sqlite:///{Path(folder).absolute() / STUDY_FILE}")
    # Optuna 5 takes a trial's constraint from Trial.set_constraint; Optuna 4 from the sampler's constraints_func.
    native = hasattr(optuna.trial.Trial, "set_constraint")
    with warnings.catch_warnings():  # constraints_func is experimental in Optuna 4
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(
            seed=settings.seed, n_startup_trials=settings.startup_trials,
            **({} if native else {"constraints_func": lambda t: t.user_attrs[CONSTRAINT_ATTR]}))
    study = optuna.create_study(study_name=study_name(cfg), storage=storage, sampler=sampler,
                                direction="minimize", load_if_exists=True)
    if not study.trials and settings.start_from_option:
        start = option_gains(cfg, search)
        if start is not None:
            study.enqueue_trial(start)

    def objective(trial) -> float:
        gains = {name: trial.suggest_float(name, r.low, r.high, log=r.log) for name, r in search.items()}
        row = trial_row(trial.number, gains, evaluator(gains), budget)
        trial.set_user_attr("row", runfiles.jsonable(row))
        finished = math.isfinite(row["objective"])
        violation = row["budget_violation"] if finished else UNFINISHED_VIOLATION
        trial.set_user_attr(CONSTRAINT_ATTR, [violation])
        if native:
            trial.set_constraint("budget", violation)
        return row["objective"] if finished else UNFINISHED_OBJECTIVE

    start = time.perf_counter()
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    remaining = settings.trials - len(done)
    if remaining > 0:
        study.optimize(objective, n_trials=remaining)
    rows = [_row(t) for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE][:settings.trials]
    timings = {"loop build + integrator": evaluator.build_time_s, f"{remaining} trials": time.perf_counter() - start}
    return Tuning(cfg, settings, search, rows, choose(rows), timings)


def study_name(cfg: FlexlabConfig) -> str:
    """The study a config continues: its hash with ``tune.trials`` left out (asking for more trials goes on)."""
    same = dataclasses.replace(cfg, tune=dataclasses.replace(cfg.tune, trials=0))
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


def _row(trial) -> dict:
    """A stored trial's row, NaN where JSON kept null."""
    return {k: (math.nan if v is None and k in ("objective", "budget_violation") else v)
            for k, v in trial.user_attrs["row"].items()}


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
    """The search in one line: trials by status, how many kept the budget, the chosen gains and their numbers."""
    counts = pd.Series([r["status"] for r in tuning.rows]).value_counts().to_dict()
    feasible = sum(r["feasible"] for r in tuning.rows)
    head = f"{len(tuning.rows)} trials ({', '.join(f'{n} {s}' for s, n in counts.items())}; {feasible} within budget)"
    if tuning.best is None:
        return f"{head}; no trial finished within max|u| <= {tuning.settings.budget:g}"
    gains = ", ".join(f"{k}={v:.4g}" for k, v in tuning.best_gains().items())
    return (f"{head}; best trial {tuning.best['trial']}: {gains}: max|s1|_final={tuning.best[OBJECTIVE]:.4g} "
            f"max|u|={tuning.best[EFFORT]:.4g}")


__all__ = ["Evaluator", "Tuning", "check", "choose", "pareto_front", "run", "search_space", "summary_line",
           "trial_row", "tuned_option"]
