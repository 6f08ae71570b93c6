"""Every number the README states about a result is in a committed report (reports/**/*.md, reports/bench).

The README's findings ("What it found") and its performance section are read at test time; each
number there (a decimal, a power of ten, a count of four or more digits) must equal, at the
README's precision, a number some committed report prints. A README that quotes a number no report
holds, or a report regenerated with other numbers, fails here. Statements the README once made without
a report behind them are listed and must not come back.
"""

from __future__ import annotations

import math
import re

import pytest

from tests.support import ROOT

SUPERSCRIPT = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻", "0123456789-")
# 4·10⁴, 1.2e-4, 0.1076, 2110 (and 1,355 written with a thousands comma); a minus sign may be U+2212.
NUMBER = re.compile(r"(?<![\w.])[-−+]?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:(?:·10[⁰¹²³⁴⁵⁶⁷⁸⁹⁻]+)|(?:e[-+]?\d+))?(?![\w.])")


def value_and_digits(token: str) -> tuple[float, int]:
    """The number a token means and its significant digits as written."""
    text = token.replace("−", "-").replace(",", "").lstrip("+")
    if "·10" in text:
        mantissa, power = text.split("·10")
        text = f"{mantissa}e{power.translate(SUPERSCRIPT)}"
    mantissa = re.split("e", text)[0].lstrip("-")
    digits = len(mantissa.replace(".", "").lstrip("0")) or 1
    return float(text), digits


def measured(token: str) -> bool:
    """A number that is a result (a decimal, a power of ten, four digits or more), not a count or a label."""
    text = token.replace(",", "")
    return "." in text or "e" in text or "·10" in text or len(text.lstrip("+-−")) >= 4


def section(readme: str, title: str) -> str:
    start = readme.index(f"## {title}\n")
    end = readme.find("\n## ", start + 1)
    return readme[start:end if end > 0 else None]


def report_numbers() -> list[float]:
    texts = [p.read_text() for p in sorted((ROOT / "reports").rglob("*.md"))]
    found = []
    for token in NUMBER.findall("\n".join(texts)):
        try:
            found.append(value_and_digits(token)[0])
        except ValueError:
            continue
    return found


def same_at(value: float, digits: int, other: float) -> bool:
    if other == 0 or value == 0:
        return other == value
    return math.isclose(float(f"{other:.{digits}g}"), value, rel_tol=1e-9)


def readme_findings() -> str:
    readme = (ROOT / "README.md").read_text()
    return section(readme, "What it found") + section(readme, "Performance")


def test_the_number_reader_reads_what_the_readme_writes():
    assert value_and_digits("4·10⁴") == (4e4, 1) and value_and_digits("1.4·10⁵") == (1.4e5, 2)
    assert value_and_digits("−0.853") == (-0.853, 3) and value_and_digits("1,355") == (1355.0, 4)
    assert value_and_digits("1.2e-4") == (1.2e-4, 2) and value_and_digits("0.0025") == (0.0025, 2)
    assert NUMBER.findall("at 0.1076 rad, 4·10⁴ N·m, P3 and c1, 1e4 bound") == ["0.1076", "4·10⁴", "1e4"]
    assert same_at(0.056, 2, 0.05604) and not same_at(0.057, 2, 0.05604)


def test_every_number_of_the_readmes_findings_is_in_a_committed_report():
    numbers = report_numbers()
    tokens = [t for t in NUMBER.findall(readme_findings()) if measured(t)]
    assert len(tokens) > 40  # the sections were found and read
    missing = []
    for token in tokens:
        value, digits = value_and_digits(token)
        if not any(same_at(abs(value), digits, abs(n)) for n in numbers):
            missing.append(token)
    assert not missing, f"README numbers in no committed report: {missing}"


@pytest.mark.parametrize("statement", [
    "about 25 minutes",        # the fair comparison (its provenance: 51 s; 25 min was the whole regeneration)
    "truly diverges",          # the ESO at 200 Hz with the bound lifted: in no report
    "best of all in nominal",  # the scenarios report bolds another variant there
    "second thread",           # a benchmark figure not in reports/bench
    "32 logged signals",
    "published to reports/baselines",  # that command publishes nothing without run.publish=true
    "sweeps/<date>_<time>_<run.name>/",  # real sweep folders end in _<pid>-<id>
])
def test_statements_no_report_supports_are_gone(statement):
    assert statement not in (ROOT / "README.md").read_text()
