"""What ``python -m flexlab --help`` prints: every experiment and group option, each with its own description.

Hydra's ``--help`` lists option names only, with the ``*_schema`` entries that
back them; a user choosing ``controller=`` needs what each option is.  The
options are the ones Hydra would compose from (flexlab's configs and every
folder added with ``hydra.searchpath=[...]`` on the command line, so a user's
own experiments are listed too), and each description is the opening comment
of its YAML file, cut to its first sentence.  ``--hydra-help`` stays Hydra's.
"""

from __future__ import annotations

import importlib.resources
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from hydra.core.object_type import ObjectType

from flexlab.config import CONF_DIR
from flexlab.config.errors import SCHEMA_SUFFIX

FIRST_GROUPS = ("plant", "observer", "controller", "reference", "sim")  # the parts of one run, in loop order
EXPERIMENT = "experiment"
LAUNCHER = "hydra/launcher"
WIDTH = 84  # longest description shown
_SENTENCE_END = re.compile(r"(?<=[^\s.])\.(?=\s+[A-Z(`\[]|\s*$)")


@dataclass(frozen=True)
class Option:
    """One option of a config group as the help page lists it: name, first sentence of its YAML, default or not."""
    name: str
    description: str
    default: bool = False


def description(text: str) -> str:
    """The first sentence of a YAML file's opening comment (``# @package`` lines and indented examples aside)."""
    parts = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        body = line[1:]
        if body.strip().startswith("@package"):
            continue
        if body.startswith(("   ", " -")) and parts:  # an example command or a list: the sentence is over
            break
        parts.append(body.strip())
    joined = " ".join(p for p in parts if p)
    if not joined:
        return ""
    end = _SENTENCE_END.search(joined)
    sentence = joined[:end.end()] if end else joined
    if len(sentence) > WIDTH:
        sentence = sentence[:WIDTH].rsplit(" ", 1)[0].rstrip(",;:") + " …"
    return sentence


def _read(source: dict, relative: str) -> str | None:
    """The text of ``relative`` (``plant/paper.yaml``) in one of Hydra's config sources, or None."""
    scheme, path = source.get("schema"), str(source.get("path"))
    try:
        if scheme == "file":
            file = Path(path) / relative
            return file.read_text(encoding="utf-8") if file.is_file() else None
        if scheme == "pkg":
            file = importlib.resources.files(path.replace("/", ".")).joinpath(relative)
            return file.read_text(encoding="utf-8") if file.is_file() else None
    except (OSError, ModuleNotFoundError, ValueError):
        return None
    return None  # structured:// (the ConfigStore): no file, no comment


def _text(sources: list[dict], group: str, name: str) -> str | None:
    """The option's file in the first source that has it: the one Hydra composes from."""
    for source in sources:
        text = _read(source, f"{group}/{name}.yaml")
        if text is not None:
            return text
    return None


def _defined_in_python(group: str, name: str) -> str:
    """An option with no YAML file: stored in Hydra's ConfigStore, by flexlab, a plugin or Hydra itself."""
    try:
        provider = ConfigStore.instance().load(f"{group}/{name}.yaml").provider
    except Exception:  # noqa: BLE001 - only the wording depends on it
        provider = None
    return f"(no YAML file: defined in Python{f' by {provider}' if provider else ''})"


def catalogue(overrides: Sequence[str] = ()) -> tuple[dict[str, list[Option]], list[str]]:
    """Group -> its options (experiments first, then the run's parts, other groups, the launchers with a
    YAML file or the default), and the names of the other launchers Hydra knows.

    Only ``hydra.searchpath`` of ``overrides`` is used: it adds the user's config folders.
    """
    searchpath = [o for o in overrides if o.split("=", 1)[0] == "hydra.searchpath"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        cfg = compose("config", overrides=searchpath, return_hydra_config=True)
        choices = dict(cfg.hydra.runtime.choices)
        sources = [dict(s) for s in cfg.hydra.runtime.config_sources]

        def names(group: str, kind) -> list[str]:
            return loader.get_group_options(group, kind, "config", searchpath)

        top = [g for g in names("", ObjectType.GROUP) if g not in (EXPERIMENT, "hydra")]
        groups = [EXPERIMENT, *[g for g in FIRST_GROUPS if g in top], *sorted(set(top) - set(FIRST_GROUPS))]
        groups += [f"{g}/{sub}" for g in list(groups[1:]) for sub in names(g, ObjectType.GROUP)]
        out: dict[str, list[Option]] = {}
        others: list[str] = []
        for group in [*groups, LAUNCHER]:
            options = []
            for name in names(group, ObjectType.CONFIG):
                if name.endswith(SCHEMA_SUFFIX):
                    continue
                text = _text(sources, group, name)
                default = choices.get(group) == name
                if group == LAUNCHER and text is None and not default:
                    others.append(name)  # Hydra's and its plugins' own launchers: --hydra-help
                    continue
                what = description(text) if text is not None else _defined_in_python(group, name)
                options.append(Option(name, what or "(no description: its file opens without a comment)", default))
            if options:
                out[group] = options
    return out, others


def _section(title: str, options: list[Option]) -> list[str]:
    shown = [f"{o.name} *" if o.default else o.name for o in options]
    width = max(map(len, shown)) + 2
    return [title, *(f"  {name:<{width}}{o.description}" for name, o in zip(shown, options))]


def text(overrides: Sequence[str] = ()) -> str:
    """The whole help page."""
    found, more = catalogue(overrides)
    lines = ["flexlab: reproduce and verify adaptive neural control of flexible-joint robots (Gao, Chen & Shi 2016),",
             "and compare it with the baselines it cites.", "",
             "Usage: python -m flexlab [+experiment=NAME] [GROUP=OPTION ...] [KEY=VALUE ...]",
             "       python -m flexlab -m ... KEY=V1,V2 ...     (a sweep: one job per combination)", ""]
    if EXPERIMENT in found:
        lines += _section("Experiments (+experiment=NAME):", found.pop(EXPERIMENT)) + [""]
    launchers = found.pop(LAUNCHER, [])
    for group, options in found.items():
        lines += _section(f"{group} ({group}=OPTION; * the default):", options) + [""]
    if launchers:
        lines += _section(f"Sweep launchers, with -m ({LAUNCHER}=OPTION; * the default):", launchers)
        if more:
            lines.append(f"  (Hydra also has: {', '.join(more)}; see --hydra-help)")
        lines.append("")
    lines += ["Every value can be set: controller.c1=3.5 sim.T=5 (KEY=VALUE).",
              "See the composed configuration without running:  python -m flexlab +experiment=paper --cfg job",
              "Your own options and experiments: a folder of GROUP/NAME.yaml files, added with",
              "  hydra.searchpath=[file://my_conf] (relative to where you run); --help then lists them too.",
              "Re-render a run's report and figures:  python -m flexlab.rerender RUN_DIR",
              "Log every run and sweep job to MLflow too:  hydra/callbacks=mlflow  (pip install 'flexlab[mlflow]')",
              "Hydra's own flags (--multirun, --cfg, --info, ...):  python -m flexlab --hydra-help",
              "Read more in docs/ of the flexlab repository: model.md (the equations), claims.md (what is",
              "checked), configs.md (config folders), api.md (flexlab.run and flexlab.load from Python)."]
    return "\n".join(lines) + "\n"
