"""The run folder and everything that keeps it sound, for every kind of job.

One place names a result folder's files and writes them crash-safely (:mod:`~flexlab.runs.runfiles`),
each write, delete and lock staying inside the folder, never through a link (:mod:`~flexlab.runs.infolder`);
one process writes a folder at a time (:mod:`~flexlab.runs.runlock`, and the Hydra callback
:mod:`~flexlab.runs.runguard` that takes the lock before Hydra writes anything); a job's folder says
whether it holds a complete result (:mod:`~flexlab.runs.jobstate`) and where that result came from
(:mod:`~flexlab.runs.provenance`); a finished result reaches ``reports/`` only when published
(:mod:`~flexlab.runs.publish`).  Child processes die with their run (:mod:`~flexlab.runs.lifeline`)
and crash tests stop a job at named points (:mod:`~flexlab.runs.testhook`).

Nothing here imports a job kind (:mod:`flexlab.jobs`): the jobs use this package, never the reverse.
"""
