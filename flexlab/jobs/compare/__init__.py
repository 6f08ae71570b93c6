"""The comparison job (``comparison`` set): controller variants on one plant, judged on P6–P8.

:mod:`~flexlab.jobs.compare.comparison` runs the variants, measures their laws and robustness and
judges the claims; :mod:`~flexlab.jobs.compare.scenarios` does it once per scenario
(``comparison.scenarios``); :mod:`~flexlab.jobs.compare.report` and
:mod:`~flexlab.jobs.compare.scenarios_report` write the folders.
"""

from __future__ import annotations

from flexlab.config import ConfigError
from flexlab.config.errors import one_line
from flexlab.config.schema import FlexlabConfig
from flexlab.jobs.base import Job, JobKind, say
from flexlab.jobs.compare import comparison, scenarios
from flexlab.jobs.run import crosscheck_line


def variant_configs(job: Job, extra: list[str], gains: dict[str, dict[str, float]]) -> dict[str, FlexlabConfig]:
    """Each variant's config: this job's overrides, ``extra``, the variant's own, then its tuned gains."""
    return {v.label: job.compose([*job.overrides, *extra, *v.overrides,
                                  *comparison.gain_overrides(gains.get(v.label, {}))])
            for v in job.cfg.comparison.variants}


def run_comparison(job: Job) -> str:
    """Compose the variants, run them as one job and write the comparison folder; with
    ``comparison.scenarios``, once per scenario."""
    from flexlab.jobs.compare import report  # matplotlib: only a comparison job pays for it

    settings = job.cfg.comparison
    gains = comparison.read_tuned_gains(settings)
    if settings.scenarios:
        return run_scenarios(job, gains)
    compared = comparison.run(settings, variant_configs(job, [], gains))
    report.write(compared, job.folder, overrides=job.overrides)
    for label, o in compared.outcomes.items():
        m = o.metrics
        say(f"{label}: status={m['status']} max|s1|_final={m['max_abs_s1_final']:.4g} max|u|={m['max_abs_u']:.4g}")
        if o.crosscheck is not None:
            say(f"{label}: {crosscheck_line(o.crosscheck)}")
    for claim in compared.claims:
        say(f"{claim.id} {claim.verdict.value}: {claim.detail}")
    return "ok"


def run_scenarios(job: Job, gains: dict[str, dict[str, float]]) -> str:
    """The comparison in every scenario of ``comparison.scenarios``, every config composed first."""
    from flexlab.jobs.compare import scenarios_report  # matplotlib: only a comparison job pays for it

    configs = {}
    for scenario in job.cfg.comparison.scenarios:
        try:
            configs[scenario] = variant_configs(job, [f"scenario={scenario}"], gains)
        except Exception as err:  # noqa: BLE001 - a composition error names the scenario and the key
            line = one_line(err)
            if line is None:
                raise
            raise ConfigError("comparison.scenarios", scenario, line) from None
    result = scenarios.run(job.cfg.comparison, configs, gains)
    scenarios_report.write(result, job.folder, overrides=job.overrides)
    for scenario, compared in result.comparisons.items():
        say(f"{scenario}: " + " ".join(
            f"{label}={o.metrics['max_abs_s1_final'] if o.metrics['status'] == 'ok' else o.metrics['status']}"
            for label, o in compared.outcomes.items()))
    return "ok"


KIND = JobKind("compare", run_comparison, section="comparison", checks_parts=False)
