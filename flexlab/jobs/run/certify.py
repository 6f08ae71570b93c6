"""An observer certificate (``run.mode: certify``): the observer-design claims from the model alone.

P1, P2a and P2b say whether the observer the config designs is stable and how fast its error decays;
they need the plant's nominal model and the observer gain, not a simulation, so this job builds no
closed loop and writes no time series: ``claims.json``, its report and the config.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from flexlab.claims import Claim, judge_design
from flexlab.config.schema import FlexlabConfig
from flexlab.report.claims_report import certificate_report
from flexlab.report.run_report import config_yaml
from flexlab.runs import runfiles


@dataclass
class CertifyOutcome:
    """A ``run.mode: certify`` run: the observer design claims and their timing."""

    cfg: FlexlabConfig
    claims: list[Claim]
    timings: dict[str, float] = field(default_factory=dict)


def certify(cfg: FlexlabConfig) -> CertifyOutcome:
    """P1, P2a, P2b from the model alone (no closed loop is built, nothing is simulated)."""
    start = time.perf_counter()
    claims = judge_design(cfg)
    return CertifyOutcome(cfg, claims, {"claims": time.perf_counter() - start})


def write_certificate(outcome: CertifyOutcome, folder: Path, overrides: Sequence[str] = ()) -> runfiles.RunFolder:
    """Write claims.json, the certificate report and the config into ``folder``."""
    run = runfiles.RunFolder(Path(folder))
    runfiles.write_json(run.claims, [c.to_dict() for c in outcome.claims])
    runfiles.write_text(run.config, config_yaml(outcome.cfg))
    runfiles.write_text(run.report, certificate_report(outcome.cfg, outcome.claims, outcome.timings, overrides))
    return run
