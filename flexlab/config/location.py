"""Where flexlab's own config folder is: ``conf/`` of a source checkout, or the installed package ``flexlab.conf``.

``conf/`` stays at the top of the repository; an installed flexlab carries it
as the package ``flexlab.conf`` (``pyproject.toml`` maps ``conf/`` onto it with
``package-dir``, its YAML files are package data), so a wheel installed in
site-packages finds its configs without the repository.  Code run from a
source tree (an editable install, or a checkout run in place) reads the
``conf/`` beside it, so code and configs always come from the same tree.
A user's own options live in their own folder, added with
``hydra.searchpath=[file://FOLDER]`` (docs/configs.md).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

PACKAGE = "flexlab.conf"  # the name of conf/ in an installed flexlab
PRIMARY = "config"  # conf/config.yaml: the primary config


def source_conf() -> Path | None:
    """``conf/`` of the source tree this flexlab runs from, or None (an installed wheel)."""
    root = Path(__file__).resolve().parents[2]
    conf = root / "conf"
    if (root / "pyproject.toml").is_file() and (conf / f"{PRIMARY}.yaml").is_file():
        return conf
    return None


def conf_dir() -> Path:
    """The folder Hydra composes flexlab's configs from (holding ``config.yaml`` and one folder per group)."""
    found = source_conf()
    if found is not None:
        return found
    package = importlib.util.find_spec(PACKAGE)
    if package is None or not package.submodule_search_locations:
        raise RuntimeError(f"flexlab's configs are missing: no conf/ beside {Path(__file__).parents[1]} and no "
                           f"package {PACKAGE} (reinstall flexlab)")
    return Path(next(iter(package.submodule_search_locations)))
