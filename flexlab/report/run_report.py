"""Markdown report of one run: what was run, what came out, how long it took.

The report is self-contained: it prints the configuration actually used
(every value, not only the experiment's name), the metrics, the figures
(relative links, so the report can be published elsewhere with them).
"""

from __future__ import annotations

from typing import Iterable

from omegaconf import OmegaConf

from flexlab.config.schema import FlexlabConfig
from flexlab.report.markdown import table

METRIC_DESCRIPTIONS = {
    "status": "how the run ended",
    "t_end": "last time reached [s]",
    "max_abs_s1": "max |s1| over the run [rad]",
    "max_abs_s1_final": "max |s1| over the final window [rad]",
    "rms_s1_final": "RMS of s1 over the final window [rad]",
    "max_abs_u": "max |u| over the run [N m]",
    "max_abs_u_final": "max |u| over the final window [N m]",
    "control_energy": "∫ u² dt over the run [N² m² s]",
    "sim_wall_time_s": "integration wall time [s]",
}


def describe_metric(key: str) -> str | None:
    """What a metric means: the fixed ones above, and the per-output and per-estimate ones by their name."""
    if key in METRIC_DESCRIPTIONS:
        return METRIC_DESCRIPTIONS[key]
    if key.startswith("max_abs_") and key.endswith("_final"):
        return f"max |{key[len('max_abs_'):-len('_final')]}| over the final window"
    if key.startswith("rms_") and key.endswith("_final"):
        return f"RMS of {key[len('rms_'):-len('_final')]} over the final window"
    return None


_YAML: dict[str, str] = {}  # the last config's YAML, by its repr (every value): a run writes it twice


def config_yaml(cfg: FlexlabConfig) -> str:
    """Every value of ``cfg`` as YAML (``config.yaml``, and the reports' folded configuration)."""
    key = repr(cfg)
    if key not in _YAML:
        _YAML.clear()
        _YAML[key] = OmegaConf.to_yaml(OmegaConf.structured(cfg))
    return _YAML[key]


def system_section(system) -> str:
    """The system simulated, in values: plant parameters (true and nominal), controller, estimator."""
    plant = system.plant
    true, nominal = plant.true_values(), plant.nominal_values()
    rows = [(name, true[name], nominal[name], plant.param_units.get(name, "")) for name in plant.param_names]
    estimator = system.estimator or "none (the controller reads the plant directly)"
    lines = ["## System simulated", "",
             f"Plant `{plant.name}` ({plant.kind}; {plant.cfg.source or 'no source given'}), "
             f"{plant.n_states} states, {plant.n_inputs} input(s), {plant.n_outputs} output(s).", "",
             table(["parameter", "true (simulated)", "nominal (observer, controller)", "unit"], rows), "",
             f"Controller: {system.controller.describe()}. Estimator in the loop: {estimator}."]
    return "\n".join(lines)


def run_outcome_line(metrics: dict, T: float) -> str:
    """How the run ended, in words: what completed and what did not."""
    status = metrics["status"]
    if status == "ok":
        return f"the simulation reached T = {T:g} s with every state within its divergence bound (status ok)"
    if status == "diverged":
        what = "" if metrics.get("crossing_group") in (None, "states") else ", stopped by a controller state: "
        return (f"the loop **diverged** at t = {metrics.get('t_stop'):.4g} s (status diverged{what}"
                f"{metrics['message'] if what else ''})")
    return f"the solver **failed** at t = {metrics.get('t_stop'):.4g} s (status failed)"


def run_report(cfg: FlexlabConfig, metrics: dict, figures: Iterable[str], timings: dict[str, float],
               overrides: Iterable[str] = (), figure_dir: str = "figures",
               verdicts: str = "", sections: str = "", system=None) -> str:
    """The markdown text of one run's report.

    ``verdicts`` (the claims' table) goes right after the opening line, so the
    report opens with it; ``sections`` (more markdown) after the metrics; the
    full configuration last, folded.
    """
    lines = [f"# flexlab run: {cfg.run.name}", ""]
    lines += [f"Controller `{cfg.controller.name}` on plant `{cfg.plant.name}`, reference `{cfg.reference.kind}`, "
              f"scenario `{cfg.scenario.name}`, T = {cfg.sim.T:g} s: {run_outcome_line(metrics, cfg.sim.T)}."]
    if metrics.get("message"):
        lines += ["", f"> {metrics['message']}"]
    if verdicts:
        lines += ["", "## Verdicts on the paper's claims", "", verdicts.rstrip()]
    lines += ["", "## Metrics", "",
              f"Final window: the last {cfg.metrics.final_window_s:g} s "
              f"(t ∈ [{cfg.sim.T - cfg.metrics.final_window_s:g}, {cfg.sim.T:g}] s), on the {cfg.sim.dt:g}-s output grid.",
              "", table(["metric", "value", "meaning"],
                        [(k, v, describe_metric(k)) for k, v in metrics.items()
                         if describe_metric(k) is not None])]
    if system is not None:
        lines += ["", system_section(system)]
    if sections:
        lines += ["", sections.rstrip()]
    lines += ["", "## Figures", ""]
    lines += [f"![{name}]({figure_dir}/{name})" for name in figures]
    lines += ["", "## Timing", "", table(["stage", "seconds"], timings.items())]
    lines += ["", configuration_section(cfg, overrides)]
    return "\n".join(lines)


def configuration_section(cfg: FlexlabConfig, overrides: Iterable[str] = (), title: str = "Configuration used") -> str:
    """The resolved configuration, folded (a reader opens it when needed), with the command-line overrides."""
    lines = [f"## {title}", ""]
    overrides = list(overrides)
    if overrides:
        lines += ["Command-line overrides: " + " ".join(f"`{o}`" for o in overrides), ""]
    lines += ["<details><summary>every value (YAML)</summary>", "", "```yaml", config_yaml(cfg).rstrip(), "```", "",
              "</details>", ""]
    return "\n".join(lines)
