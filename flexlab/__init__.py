"""flexlab: reproduce, verify and extend adaptive controllers for flexible-joint robots.

Data flows one way: config -> symbolic system -> simulation -> metrics -> claims -> report.

From Python (docs/api.md): ``flexlab.run(["+experiment=paper", "controller=eso"])`` simulates one
run and ``flexlab.load(run_dir)`` reads a finished run folder back, both as a
:class:`flexlab.pipeline.RunOutcome` (``.frame``, ``.metrics``, ``.claims``, ``.write(folder)``).
They are imported on first use, so ``import flexlab`` stays light.
"""

__version__ = "0.1.0"

_API = ("run", "load", "LoadError", "write_csv")


def __getattr__(name: str):
    if name in _API:
        from flexlab import api

        return getattr(api, name)
    if name == "RunOutcome":
        from flexlab.pipeline import RunOutcome

        return RunOutcome
    raise AttributeError(f"module 'flexlab' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API, "RunOutcome"])
