"""The jobs ``python -m flexlab`` runs: one slice per kind, each owning its run and its report.

A job kind is a sub-package that declares itself as a :class:`~flexlab.jobs.base.JobKind` (its name,
the config section that selects it, whether it draws one run's figures in a forked process) and is
listed once in :data:`flexlab.jobs.kinds.JOB_KINDS`, the table ``flexlab.__main__`` dispatches
through:

- :mod:`~flexlab.jobs.run`: one simulation judged on the paper's claims (the default), or an
  observer certificate (``run.mode: certify``); and a finished run read back (``flexlab.load``);
- :mod:`~flexlab.jobs.compare`: controller variants compared (``comparison``), also across scenarios;
- :mod:`~flexlab.jobs.fair`: every variant tuned under one budget, then compared (``fair``);
- :mod:`~flexlab.jobs.tune`: a search of one controller's gains (``tune``);
- :mod:`~flexlab.jobs.montecarlo`: seeded simulations of one loop (``montecarlo``).

A multirun (``-m``) runs any of them as the jobs of a sweep: :mod:`~flexlab.jobs.sweep` plans and
reports it.  :mod:`~flexlab.jobs.rerender` re-renders a finished run's or sweep's report from its
files and :mod:`~flexlab.jobs.usage` is the ``--help`` page.  The run-folder plumbing every job
uses is :mod:`flexlab.runs`; the shared rendering :mod:`flexlab.report`.
"""
