"""P3: "all the signals of the closed-loop system are semiglobally uniformly bounded".

Semiglobal boundedness says: for any bounded region of initial conditions,
design parameters exist that keep every signal bounded from there.  With the
gains fixed (the paper's), what can be measured is the fraction of runs from
boxes of growing radius that stay bounded: the run finished (status ``ok``)
and every signal stayed within its group's bound in ``claims.signal_bounds``
(:func:`flexlab.claims.run_claims.within_bounds`, the same check as a single run's P3).  The verdict:

- ``holds``: every run from every tested box stayed bounded;
- ``fails``: runs from the smallest tested box already leave the bound, so the
  fixed gains do not even keep the loop bounded near its start;
- ``inconclusive``: bounded up to some radius, not beyond it.  That is what
  semiglobal (not global) boundedness allows with fixed gains, so it neither
  confirms nor refutes the claim; the detail gives the radii.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from scipy.stats import binomtest

from flexlab.claims.claim import Claim, Verdict

if TYPE_CHECKING:
    import pandas as pd

STATEMENT = "all the signals of the closed-loop system are semiglobally uniformly bounded (Sec. 4)"


def wilson_interval(bounded: int, n: int) -> tuple[float, float]:
    """95% Wilson score interval of a binomial fraction bounded / n (scipy's ``binomtest``); NaN for n = 0."""
    if n == 0:
        return (math.nan, math.nan)
    ci = binomtest(bounded, n).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(ci.low), float(ci.high))


def judge_semiglobal(per_radius: pd.DataFrame, bounded_means: str) -> Claim:
    """Verdict of P3 from the per-radius table (columns radius, runs, bounded, fraction);
    ``bounded_means`` says what counted as bounded."""
    table = per_radius.sort_values("radius")
    fractions = {float(r): float(f) for r, f in zip(table["radius"], table["fraction"])}
    check = (f"initial plant states uniformly in boxes |x(0) - x0|_inf <= r, r in {sorted(fractions)}; "
             f"bounded = {bounded_means}")
    all_bounded = table["bounded"] == table["runs"]
    smallest = table.iloc[0]
    if all_bounded.all():
        verdict = Verdict.HOLDS
        detail = (f"all {int(table['runs'].sum())} runs stayed bounded, up to r = {table['radius'].max():g} "
                  "(with the fixed gains; larger regions untested)")
    elif not all_bounded.iloc[0]:
        verdict = Verdict.FAILS
        detail = (f"already at the smallest radius r = {smallest['radius']:g} only "
                  f"{int(smallest['bounded'])}/{int(smallest['runs'])} runs stayed bounded")
    else:
        last_ok = table["radius"][all_bounded.cummin()].max()
        first_bad = table[~all_bounded].iloc[0]
        verdict = Verdict.INCONCLUSIVE
        detail = (f"every run stayed bounded up to r = {last_ok:g}; at r = {first_bad['radius']:g}: "
                  f"{int(first_bad['bounded'])}/{int(first_bad['runs'])} runs stayed bounded. Fixed gains bounded "
                  "on a region only: semiglobal boundedness allows that, so this neither confirms nor refutes P3")
    return Claim(id="P3", statement=STATEMENT, check=check, verdict=verdict, value=fractions,
                 threshold="fraction bounded = 1 at every radius", detail=detail)
