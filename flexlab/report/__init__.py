"""Shared rendering: what every job's report is made of.

Markdown tables and numbers (:mod:`~flexlab.report.markdown`), one run's report and configuration
section (:mod:`~flexlab.report.run_report`), the claims' verdict table and observer section
(:mod:`~flexlab.report.claims_report`), the paper's figures of one run
(:mod:`~flexlab.report.figures`) and the forked process that draws them while the run goes on
(:mod:`~flexlab.report.figure_process`).  Nothing here imports a job (:mod:`flexlab.jobs`): each
job's own figures and report live in its slice and are built from these.
"""
