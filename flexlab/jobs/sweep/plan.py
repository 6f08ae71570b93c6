"""The jobs a sweep defines now: each one's overrides, validated config and config hash.

Composed exactly as the launcher composes them (Hydra's ``load_sweep_config``
on the sweep's config and the job's overrides).  Used before the sweep starts
(every job is validated) and by its report, which compares each job folder's
recorded config hash with the one the sweep defines for that job now: a
folder holding another configuration's result (a different grid run into the
same folder) is ``stale``, not a result of this sweep.
"""

from __future__ import annotations

import copy
import math
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from hydra import initialize_config_dir
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra._internal.defaults_list import Overrides, create_defaults_list
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import ChoiceSweep, Override, RangeSweep
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

import flexlab.config as flexlab_config
from flexlab.config.errors import one_line
from flexlab.registry import load_builtins
from flexlab.registry.budget import SWEEP_JOB_FLOOR_S, check_time
from flexlab.runs import runfiles
from flexlab.runs.provenance import config_hash
from flexlab.system import resolve

BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
PLANNED_SWEEPER = "hydra_plugins.flexlab_launch.PlannedSweeper"  # the basic sweeper's jobs, composed once (the default)


@dataclass(frozen=True)
class PlannedJob:
    """One job the sweep defines: its overrides and config hash, or why its config is invalid."""
    overrides: list[str]
    config_hash: str | None  # None: the configuration is invalid (see error)
    error: str | None = None  # one line naming the key


@contextmanager
def config_loader() -> Iterator:
    """Hydra's config loader: the running application's (in a callback), else one on flexlab's ``conf/``.

    The built-in kinds are registered first (as :func:`flexlab.config.compose` does): their schemas are what
    the options' defaults name, and a re-render in a fresh process had found none (every job "stale")."""
    load_builtins()
    if GlobalHydra.instance().is_initialized():
        yield GlobalHydra.instance().config_loader()
        return
    with initialize_config_dir(config_dir=str(flexlab_config.CONF_DIR), version_base="1.3"):
        yield GlobalHydra.instance().config_loader()


def _without_hydra(cfg: DictConfig) -> DictConfig:
    with read_write(cfg), open_dict(cfg):
        del cfg["hydra"]  # as Hydra does before it calls the task function
    return cfg


class JobComposer:
    """Each job's config as Hydra's ``load_sweep_config`` makes it (without the ``hydra`` node), cheaply.

    Hydra composes a job in two stages (``ConfigLoaderImpl._load_configuration_impl``): the defaults
    list that the group overrides choose is merged into one config, then the value overrides are
    applied in order.  A sweep over values repeats the first stage, the slow one, for every job; here it is
    done once per distinct set of group overrides, and each job only copies it and applies its values.
    The first job of each such set is also composed by Hydra in full and compared: if the two differ
    (a Hydra whose internals changed), every job of that set is composed in full.
    """

    def __init__(self, loader, sweep_cfg: DictConfig):
        self.loader, self.sweep_cfg = loader, sweep_cfg
        self.name = sweep_cfg.hydra.job.config_name
        self.hydra_overrides = list(OmegaConf.to_container(sweep_cfg.hydra.overrides.hydra))
        self._bases: dict[tuple[str, ...], DictConfig | None] = {}  # None: compose in full
        self._repo = None  # the config repository on the sweep's search path (the same for every job)

    def full(self, overrides: list[str]) -> DictConfig:
        """Hydra's own composition of the job."""
        return _without_hydra(self.loader.load_sweep_config(self.sweep_cfg, list(overrides)))

    def compose(self, overrides: list[str]) -> DictConfig:
        """The job's config, as Hydra's composition would give it, from the cached base of its group overrides when that base is exact."""
        if self._repo is None:
            parsed, self._repo = self.loader._parse_overrides_and_create_caching_repo(
                self.name, self.hydra_overrides + list(overrides))
        else:
            parsed = OverridesParser.create().parse_overrides(self.hydra_overrides + list(overrides))
        repo = self._repo
        values = [o for o in Overrides(repo, parsed).config_overrides if not o.is_hydra_override()]
        chosen = {id(o) for o in values}
        key = tuple(o.input_line for o in parsed if id(o) not in chosen)
        if key not in self._bases:
            base = self._base(parsed, repo)
            self._bases[key] = base if self._apply(base, values) == OmegaConf.to_container(
                self.full(overrides), resolve=False) else None
        base = self._bases[key]
        return self.full(overrides) if base is None else self._apply(base, values, container=False)

    def _base(self, parsed, repo) -> DictConfig:
        defaults = create_defaults_list(repo=repo, config_name=self.name, overrides_list=parsed,
                                        prepend_hydra=True, skip_missing=False)
        base = self.loader._compose_config_from_defaults_list(defaults=defaults.defaults, repo=repo)
        OmegaConf.set_struct(base, True)
        return _without_hydra(base)

    @staticmethod
    def _apply(base: DictConfig, values, container: bool = True):
        cfg = copy.deepcopy(base)
        ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
        return OmegaConf.to_container(cfg, resolve=False) if container else cfg


def planned_overrides(multirun_yaml: Path) -> list[list[str]] | None:
    """The job list of the sweep whose ``multirun.yaml`` this is (None: no file, or another sweeper)."""
    if not Path(multirun_yaml).exists():
        return None
    return sweep_plan(runfiles.read_yaml(multirun_yaml))


def sweep_plan(cfg: dict) -> list[list[str]] | None:
    """The jobs (override lists) Hydra's basic sweeper makes of a sweep config, in its order."""
    hydra_cfg = cfg.get("hydra", {})
    sweeper = hydra_cfg.get("sweeper", {}) or {}
    if sweeper.get("_target_") not in (BASIC_SWEEPER, PLANNED_SWEEPER):
        return None
    params = [f"{k}={v}" for k, v in (sweeper.get("params") or {}).items()]
    arguments = params + list(hydra_cfg.get("overrides", {}).get("task", []))
    overrides = OverridesParser.create().parse_overrides(arguments)
    check_size(overrides, (cfg.get("run") or {}).get("time_budget_s"))
    return BasicSweeper.split_arguments(overrides, None)[0]


def sweep_length(override: Override) -> int:
    """How many values one override sweeps (1: not a sweep), counted without listing a range's values."""
    if not override.is_sweep_override():
        return 1
    value = override.value()
    if isinstance(value, RangeSweep) and value.start is not None and value.stop is not None:
        return max(0, math.ceil((value.stop - value.start) / value.step))
    if isinstance(value, ChoiceSweep):
        return len(value.list)
    return sum(1 for _ in override.sweep_string_iterator())  # a glob: as many as the options it matches


def check_size(overrides: list[Override], budget_s) -> None:
    """Refuse, before Hydra lists its jobs, a sweep whose number of jobs alone exceeds ``run.time_budget_s``."""
    if budget_s is None or isinstance(budget_s, str):  # an interpolation: the job's validation checks it
        return
    sweeps = [o for o in overrides if o.is_sweep_override()]
    if sweeps:
        lengths = [sweep_length(o) for o in sweeps]
        widest = sweeps[lengths.index(max(lengths))]
        product = f" ({' × '.join(map(str, lengths))})" if len(lengths) > 1 else ""
        value = widest.input_line.partition("=")[2] if widest.input_line else f"{max(lengths)} values"
        check_time(float(budget_s), widest.get_key_element(), value, math.prod(lengths),
                   f"sweep jobs{product}", SWEEP_JOB_FLOOR_S)


def planned_jobs(sweep_cfg: DictConfig) -> list[PlannedJob] | None:
    """Every job of the sweep, in Hydra's order (None: another sweeper, whose jobs are not known in advance)."""
    plan = sweep_plan(OmegaConf.to_container(sweep_cfg, resolve=False))
    return None if plan is None else plan_jobs(sweep_cfg, plan)


# This process's valid jobs by (sweep config, overrides): the callback plans the sweep before it
# starts, the sweeper checks each batch, the report's stale check needs the hashes again.
_PLANNED: dict[tuple[str, tuple[str, ...]], PlannedJob] = {}


def plan_jobs(sweep_cfg: DictConfig, job_overrides, strict: bool = False) -> list[PlannedJob]:
    """The config hash (or the one-line error) of each job of ``sweep_cfg`` given by its overrides.

    ``strict``: an override that cannot be composed raises, as Hydra's own check of a batch does;
    otherwise it is that job's error like any invalid value.  A valid job is composed once per process.
    """
    jobs, sweep = [], OmegaConf.to_yaml(sweep_cfg)
    with config_loader() as loader:
        composer = JobComposer(loader, sweep_cfg)
        for overrides in job_overrides:
            if (known := _PLANNED.get((sweep, tuple(overrides)))) is not None:
                jobs.append(known)
                continue
            composed = composer.compose(list(overrides)) if strict else None
            try:
                typed = flexlab_config.to_typed(composed if strict else composer.compose(list(overrides)))
                if typed.comparison is None:
                    resolve(typed)  # the combination checks a single run makes before any work
                jobs.append(PlannedJob(list(overrides), config_hash(typed)))
                _PLANNED[(sweep, tuple(overrides))] = jobs[-1]
            except Exception as err:  # noqa: BLE001 - a configuration error becomes the job's one line
                line = one_line(err)
                if line is None:
                    raise
                jobs.append(PlannedJob(list(overrides), None, line))
    return jobs


def expected_hashes(sweep_dir: Path) -> dict[int, str | None] | None:
    """Job number -> the config hash the sweep in ``sweep_dir`` defines for it (from its ``multirun.yaml``)."""
    multirun = runfiles.SweepFolder(Path(sweep_dir)).multirun
    if not multirun.exists():
        return None
    jobs = planned_jobs(OmegaConf.load(multirun))
    return None if jobs is None else {n: job.config_hash for n, job in enumerate(jobs)}
