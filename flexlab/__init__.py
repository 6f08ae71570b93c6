"""flexlab: reproduce, verify and extend adaptive controllers for flexible-joint robots.

Data flows one way: config -> symbolic system -> simulation -> metrics -> claims -> report.

From Python (docs/api.md): ``flexlab.run(["+experiment=paper", "controller=eso"])`` simulates one
run and ``flexlab.load(run_dir)`` reads a finished run folder back, both as a
:class:`flexlab.jobs.run.simulate.RunOutcome` (``.frame``, ``.metrics``, ``.claims``, ``.write(folder)``).
The package's layout is in docs/extending.md ("Where things live").
"""

__version__ = "0.1.0"

_API = ("run", "load", "LoadError", "write_csv", "RunOutcome", "JobOutcome")


def __getattr__(name: str):
    """``flexlab.run`` and the rest of :mod:`flexlab.api`, imported on first use so ``import flexlab`` stays light."""
    if name in _API:
        import flexlab.api as api  # casadi, pandas, hydra: only a caller of the API pays for them

        return getattr(api, name)
    raise AttributeError(f"module 'flexlab' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The module's names and the API's, for completion."""
    return sorted([*globals(), *_API])
