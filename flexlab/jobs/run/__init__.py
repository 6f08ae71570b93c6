"""One run: a simulation judged on the paper's claims (the default job), or an observer certificate.

:mod:`~flexlab.jobs.run.simulate` runs and writes one simulation, :mod:`~flexlab.jobs.run.readback`
reads a finished one back (``flexlab.load``), :mod:`~flexlab.jobs.run.certify` judges the observer
design without simulating (``run.mode: certify``).  The comparison, tuning and Monte Carlo jobs are
made of these runs.
"""

from __future__ import annotations

from flexlab.jobs.base import Job, JobKind, say
from flexlab.jobs.run import certify, simulate
from flexlab.runs import runfiles


def verdicts_line(claims) -> str:
    """'P1=fails P2a=fails ...': the claims in one line."""
    return " ".join(f"{c.id}={c.verdict.value}" for c in claims)


def crosscheck_line(cc) -> str:
    """'cross-check bdf rtol 1e-11: metrics disagreeing: none; fragile verdicts: P4'."""
    return (f"cross-check {cc.integrator} rtol {cc.rtol:g}: metrics disagreeing: {', '.join(cc.disagreeing) or 'none'}; "
            f"fragile verdicts: {', '.join(cc.fragile) or 'none'}"
            + (f"; unconfirmed (cross-check {cc.status}): {', '.join(cc.unconfirmed)}" if cc.unconfirmed else ""))


def run_simulation(job: Job) -> str:
    """Simulate, judge, write the run folder; the run's status (ok, diverged, failed)."""
    cfg = job.cfg
    figures_to = runfiles.RunFolder(job.folder).figures if job.fork_figures else None
    outcome = simulate.execute(cfg, figures_to=figures_to)
    simulate.write(outcome, job.folder, overrides=job.overrides, fork_figures=job.fork_figures)
    m = outcome.metrics
    say(f"{cfg.run.name}: status={m['status']} max|s1|_final={m['max_abs_s1_final']:.4g} "
        f"rms(s1)_final={m['rms_s1_final']:.4g} max|u|={m['max_abs_u']:.4g}")
    say(f"{cfg.run.name}: {verdicts_line(outcome.claims)}")
    if outcome.crosscheck is not None:
        say(f"{cfg.run.name}: {crosscheck_line(outcome.crosscheck)}")
    return m["status"]


def run_certificate(job: Job) -> str:
    """Judge the observer design from the model alone and write the certificate."""
    certified = certify.certify(job.cfg)
    certify.write_certificate(certified, job.folder, overrides=job.overrides)
    say(f"{job.cfg.run.name}: {verdicts_line(certified.claims)}")
    return "ok"


SIMULATE = JobKind("simulate", run_simulation, forks_figures=True)
CERTIFY = JobKind("certify", run_certificate, section="run.mode", value="certify")
