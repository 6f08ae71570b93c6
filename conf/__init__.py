"""flexlab's Hydra configs; in an installed flexlab this folder is the package ``flexlab.conf``.

It holds no code: ``pyproject.toml`` maps ``conf/`` onto ``flexlab.conf`` so a wheel carries
the YAML files (package data), and :mod:`flexlab.config.location` finds them there.
"""
