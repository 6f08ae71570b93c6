"""A result in a few lines, for a notebook's cell: a short ``repr``, markdown and HTML with status, headline
metrics and verdicts.

A run's full record is its folder's ``report.md``; this is what a reader wants to see after
``flexlab.run(...)`` or ``flexlab.load(...)`` in a cell: which run, did it finish, how well it tracked, at
what effort, and what the claims came to.
"""

from __future__ import annotations

import html
from typing import Any, Iterable

from flexlab.report.markdown import fmt, table

HEADLINE = (("max_abs_s1_final", "final-window max |s1| [rad]"), ("rms_s1_final", "final-window RMS s1 [rad]"),
            ("max_abs_u", "max |u| [N m]"), ("fraction_bounded", "fraction bounded"))


def headline(metrics: dict[str, Any]) -> list[tuple[str, str, Any]]:
    """(key, label, value) of the headline metrics the result has."""
    return [(key, label, metrics[key]) for key, label in HEADLINE if key in metrics]


def verdicts(claims: Iterable) -> list[tuple[str, str]]:
    """(claim id, verdict) of each judged claim (Claim objects or their dicts)."""
    return [(c["id"], c["verdict"]) if isinstance(c, dict) else (c.id, c.verdict.value) for c in claims]


def short_repr(kind: str, name: str, status: str, metrics: dict[str, Any], claims: Iterable) -> str:
    """``RunOutcome(paper: ok, max_abs_s1_final=0.074, ..., P1=holds P3=inconclusive)``: one line."""
    parts = [f"{key}={fmt(value)}" for key, _, value in headline(metrics)]
    judged = " ".join(f"{i}={v}" for i, v in verdicts(claims))
    return f"{kind}({name}: {status}" + "".join(f", {p}" for p in parts) + (f", {judged}" if judged else "") + ")"


def markdown(title: str, status: str, metrics: dict[str, Any], claims: Iterable) -> str:
    """The title, status, headline metrics and verdicts as markdown."""
    lines = [f"**{title}**: status `{status}`", "",
             table(["metric", "value"], [(label, value) for _, label, value in headline(metrics)])]
    judged = verdicts(claims)
    if judged:
        lines += ["", table(["claim", "verdict"], judged)]
    return "\n".join(lines) + "\n"


def as_html(title: str, status: str, metrics: dict[str, Any], claims: Iterable) -> str:
    """The same as :func:`markdown`, as HTML (every text escaped)."""
    def rows(pairs) -> str:
        return "".join(f"<tr><td>{html.escape(str(a))}</td><td>{html.escape(fmt(b))}</td></tr>" for a, b in pairs)

    out = (f"<p><b>{html.escape(title)}</b>: status <code>{html.escape(status)}</code></p>"
           f"<table><tr><th>metric</th><th>value</th></tr>{rows((l, v) for _, l, v in headline(metrics))}</table>")
    judged = verdicts(claims)
    if judged:
        out += f"<table><tr><th>claim</th><th>verdict</th></tr>{rows(judged)}</table>"
    return out
