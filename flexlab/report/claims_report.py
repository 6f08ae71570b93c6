"""Markdown for judged claims: the verdict table every report opens with, and
the observer-design section that shows the numbers behind P1 and P2.

Everything here is read from the claims' ``value``/``detail``/``evidence``;
nothing is recomputed, so the report cannot disagree with ``claims.json``.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from flexlab.claims.claim import Claim, Verdict
from flexlab.config.schema import FlexlabConfig
from flexlab.report.markdown import fmt, table
from flexlab.report.run_report import configuration_section

VERDICT_MARK = {Verdict.HOLDS: "holds", Verdict.FAILS: "**fails**", Verdict.INCONCLUSIVE: "*inconclusive*",
                Verdict.NOT_APPLICABLE: "not applicable"}


def verdict_cell(c: Claim, mark: str | None = None) -> str:
    """The verdict (as ``mark`` writes it; VERDICT_MARK by default), and when it changes with the numerics
    (sim.crosscheck) what the second run says."""
    x, mark = c.crosscheck, VERDICT_MARK[c.verdict] if mark is None else mark
    if c.fragile:
        return f"{mark}, **fragile**: {x['verdict']} with {x['integrator']} rtol {x['rtol']:g}"
    if c.unconfirmed:
        return f"{mark}, *unconfirmed*: {x['integrator']} rtol {x['rtol']:g} failed"
    return mark


def verdict_table(claims: Sequence[Claim]) -> str:
    """One row per claim: id, verdict (marked fragile when a cross-check disagrees), value, threshold, the
    robustness of its formula when some claim has one (trajectory claims, the user's specs), detail."""
    if not any(c.spec is not None for c in claims):
        return table(["claim", "verdict", "value", "threshold", "detail"],
                     [(c.id, verdict_cell(c), c.value, c.threshold, c.detail) for c in claims])
    return table(["claim", "verdict", "value", "threshold", "robustness", "detail"],
                 [(c.id, verdict_cell(c), c.value, c.threshold, c.robustness, c.detail) for c in claims])


def crosscheck_section(cc) -> str:
    """The run against its repetition by a second integrator (sim.crosscheck): metrics, then verdicts."""
    if cc is None:
        return ""
    second = f"{cc.integrator} rtol {cc.rtol:g}"
    fragile = ", ".join(cc.fragile) or "none"
    lines = ["## Cross-check", "",
             f"The run repeated by `{cc.integrator}` at 100 x tighter tolerances (rtol {cc.rtol:g}, atol "
             f"{cc.atol:g}; status {cc.status}). A metric agrees when its relative difference is at most "
             f"{cc.threshold:g} (`claims.crosscheck_rtol`) or its difference at most {cc.floor:g} "
             f"(`claims.crosscheck_atol`); a claim whose verdict differs is fragile, or unconfirmed when the "
             f"second run's solver gave up. Metrics that disagree: {', '.join(cc.disagreeing) or 'none'}; "
             f"fragile claims: {fragile}; unconfirmed claims: {', '.join(cc.unconfirmed) or 'none'}.", "",
             table(["metric", cc.reference, second, "relative difference", "agree"],
                   [(m["metric"], m["value"], m["crosscheck"], m["rel_diff"], "yes" if m["agree"] else "**no**")
                    for m in cc.metrics]), "",
             table(["claim", cc.reference, second, "value", "value (cross-check)", "verdicts"],
                   [(c["id"], c["verdict"], c["crosscheck_verdict"], c["value"], c["crosscheck_value"],
                     "**fragile**" if c["fragile"] else "*unconfirmed*" if c.get("unconfirmed") else "agree")
                    for c in cc.claims])]
    return "\n".join(lines) + "\n\n"


def _complex(pair) -> str:
    re_, im = pair
    return f"{re_:.4g}" if abs(im) < 1e-12 else f"{re_:.4g} {'+' if im > 0 else '−'} {abs(im):.4g}j"


def _vector(values) -> str:
    """[a, b, ...], nested lists (one block per joint) as lists of lists."""
    return "[" + ", ".join(_vector(v) if isinstance(v, (list, tuple)) else f"{v:.4g}" for v in values) + "]"


SHOWN_VERTICES = 16  # rows of the vertex table in a report


def _matrix(rows) -> str:
    return "\n".join(["```", *("  ".join(f"{v:>11.5g}" for v in row) for row in rows), "```"])


def observer_summary(claims: dict[str, Claim]) -> str:
    """One plain sentence on A versus the error dynamics A + ∂F/∂X, from P1 and P2b."""
    p1, p2b = claims["P1"], claims["P2b"]
    a_text = ("A is Hurwitz" if p1.verdict is Verdict.HOLDS
              else f"A is **not** Hurwitz (an eigenvalue at {p1.value:+.4g})")
    L = p1.evidence["L_configured_convention"]
    if "vertex_max_real" not in p2b.evidence:
        return (f"With L = {_vector(L)}, {a_text}; the Jacobian hull has {p2b.evidence['vertex_count']} vertices, "
                "too many for the polytopic LMI (P2b inconclusive).")
    vertex_real = p2b.evidence["vertex_max_real"]
    stable_vertices = sum(r < 0 for r in vertex_real)
    every = ("both vertices of the Jacobian segment" if len(vertex_real) == 2
             else f"all {len(vertex_real)} vertices of the Jacobian hull")
    d_text = (f"A + ∂F/∂X is Hurwitz at {every}" if stable_vertices == len(vertex_real)
              else f"A + ∂F/∂X is unstable at {len(vertex_real) - stable_vertices} of {len(vertex_real)} vertices")
    lmi = (f"the polytopic LMI certifies a decay rate α = {p2b.value:.4g}/s" if p2b.verdict is Verdict.HOLDS
           else f"the polytopic LMI gives no certificate ({p2b.evidence['status']})")
    joint = "and" if (p1.verdict is Verdict.HOLDS) == (stable_vertices == len(vertex_real)) else "while"
    return f"With L = {_vector(L)}, {a_text}, {joint} {d_text}; {lmi}."


def observer_section(claims: Iterable[Claim]) -> str:
    """The numbers behind P1 and P2a/b: gain, A's spectrum, the Jacobian hull, P, α."""
    by_id = {c.id: c for c in claims}
    if not {"P1", "P2a", "P2b"} <= set(by_id) or any(by_id[k].verdict is Verdict.NOT_APPLICABLE
                                                     for k in ("P1", "P2a", "P2b")):
        return ""
    p1, p2a, p2b = by_id["P1"], by_id["P2a"], by_id["P2b"]
    e1, ea, eb = p1.evidence, p2a.evidence, p2b.evidence
    lines = ["## Observer design (P1, P2)", "", observer_summary(by_id), ""]
    lines += [f"- gain `{e1['gain']}`, sign convention `{e1['sign_convention']}`: "
              f"L = {_vector(e1['L_configured_convention'])} (as A = A0 − L C: {_vector(e1['L_minus_L_in_A'])})"]
    if "requested_poles" in e1:
        lines += [f"- placed on A0 + ∂F/∂X(0) with poles {_vector(e1['requested_poles'])}; achieved "
                  + ", ".join(_complex(z) for z in e1["placed_eigenvalues"])]
    coefficients = e1["char_poly"]
    lines += [f"- characteristic polynomial of A: coefficients {_vector(coefficients)} (highest power first)",
              "- eigenvalues of A: " + ", ".join(_complex(z) for z in e1["eigenvalues"]), ""]
    lines += ["### Jacobian of F over the operating box", "",
              f"Box: x ∈ {_vector(ea['box_lower'])} … {_vector(ea['box_upper'])}. Entries of ∂F/∂X that depend "
              "on X (read off CasADi's symbolic Jacobian), with their range over the box:", "",
              table(["entry", "depends on", "min", "max"],
                    [(f"({v['entry'][0]},{v['entry'][1]})", ", ".join(v["depends_on"]), v["min"], v["max"])
                     for v in ea["varying_entries"]]), "",
              f"{ea['vertex_count']} vertices; of {ea['hull_samples']} Jacobians sampled at random in the box, the "
              f"largest excursion outside the vertices' hull is {ea['hull_violation']:.3g}.", ""]
    lines += ["### Norm-bound test (P2a)", "",
              table(["quantity", "value"], [("γ (max ‖D_i‖₂ over the vertices, or ‖entrywise bound‖₂)", ea["gamma"]),
                                            ("largest ‖∂F/∂X‖₂ sampled", ea["gamma_sampled"]),
                                            ("λmin(Q), Q = I", ea["lambda_min_Q"]), ("‖P‖₂", ea["P_norm"]),
                                            ("margin λmin(Q) − 2γ‖P‖", ea["margin"])]), ""]
    if "vertex_max_real" not in eb:
        lines += ["### Polytopic LMI (P2b)", "", p2b.detail + "."]
        return "\n".join(lines) + "\n"
    rows = list(enumerate(zip(eb["vertex_eigenvalues"], eb["vertex_max_real"])))
    lines += ["### Polytopic LMI (P2b)", "",
              table(["vertex", "eigenvalues of A + D_i", "max Re"],
                    [(k + 1, ", ".join(_complex(z) for z in ev), mr) for k, (ev, mr) in rows[:SHOWN_VERTICES]]), ""]
    if len(rows) > SHOWN_VERTICES:
        worst = max(rows, key=lambda r: r[1][1])
        lines += [f"(the first {SHOWN_VERTICES} of {len(rows)} vertices; the largest max Re is {worst[1][1]:.4g}, "
                  f"at vertex {worst[0] + 1}; all are in claims.json)", ""]
    lines += [f"Status `{eb['status']}`; α by bisection ({eb['solver']}, {eb['solves']} solves): "
              f"{fmt(eb['alpha_solver'])}; α re-checked by generalised eigenvalues of P: {fmt(eb['alpha'])}; "
              f"upper bound min_i(−max Re λ(A + D_i)) = {fmt(eb['alpha_upper'])}."]
    if eb["P"] is not None:
        lines += ["", "P (eigenvalues " + _vector(eb["P_eigenvalues"]) + "):", "", _matrix(np.asarray(eb["P"]))]
    return "\n".join(lines) + "\n"


def certificate_report(cfg: FlexlabConfig, claims: Sequence[Claim], timings: dict[str, float],
                       overrides: Iterable[str] = ()) -> str:
    """The report of a ``run.mode: certify`` run: verdicts, observer design, configuration."""
    lines = [f"# flexlab observer certificate: {cfg.run.name}", "",
             f"Observer design for plant `{cfg.plant.name}` (nominal model), from the model alone: no simulation.",
             "", "## Verdicts on the paper's claims", "", verdict_table(claims), "", observer_section(claims),
             "## Timing", "", table(["stage", "seconds"], timings.items()), "", configuration_section(cfg, overrides)]
    return "\n".join(lines)
