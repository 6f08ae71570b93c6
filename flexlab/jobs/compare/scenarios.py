"""The same comparison in several scenarios (``comparison.scenarios``): one comparison per scenario option.

Every scenario's variants are composed by the caller and checked before the first simulation; each
scenario is then a complete comparison (:func:`flexlab.jobs.compare.comparison.run`), and
:mod:`flexlab.jobs.compare.scenarios_report` writes them and says who wins where.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from flexlab.config.schema import ComparisonConfig, FlexlabConfig
from flexlab.config.validate import ConfigError
from flexlab.jobs.compare import comparison
from flexlab.jobs.compare.comparison import Comparison
from flexlab.jobs.phases import announce


@dataclass
class ScenarioComparison:
    """The same comparison in several scenarios: one :class:`Comparison` per scenario option."""

    settings: ComparisonConfig
    comparisons: dict[str, Comparison]
    gains: dict[str, dict[str, float]]  # tuned gains each variant ran with (empty: its option's)
    timings: dict[str, float] = field(default_factory=dict)


def run(settings: ComparisonConfig, configs: dict[str, dict[str, FlexlabConfig]],
                  gains: dict[str, dict[str, float]] | None = None) -> ScenarioComparison:
    """The comparison once per scenario (``configs``: scenario -> variant label -> config); every config is
    checked before the first simulation."""
    for scenario, variants in configs.items():
        try:
            comparison.check_variants(variants)
        except ConfigError as err:
            raise ConfigError(f"scenario '{scenario}', {err.key}", err.value, err.allowed) from None
    timings, comparisons = {}, {}
    for k, (scenario, variants) in enumerate(configs.items(), 1):
        start = time.perf_counter()
        announce(f"scenario {scenario} ({k}/{len(configs)}): comparing {', '.join(variants)}",
                 next(iter(variants.values())).run.progress)
        comparisons[scenario] = comparison.run(settings, variants)
        timings[f"scenario {scenario}"] = time.perf_counter() - start
    return ScenarioComparison(settings, comparisons, dict(gains or {}), timings)
