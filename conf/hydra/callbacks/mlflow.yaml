# @package hydra.callbacks
# Log every run and sweep job to MLflow: config as params, metrics, verdicts as tags, report and figures.
#   python -m flexlab +experiment=paper hydra/callbacks=mlflow
#   python -m flexlab -m +experiment=paper controller.c1=3.5,4.5 hydra/callbacks=mlflow
# Needs pip install 'flexlab[mlflow]' (flexlab.runs.tracking says what is logged, and how).
mlflow:
  _target_: flexlab.runs.tracking.MlflowTracking
  store: experiments/mlflow   # the SQLite store sqlite:///<store>/mlflow.db, artifacts in <store>/artifacts (cwd-relative)
  tracking_uri: null          # another store instead (a tracking server: http://HOST:5000); null: the one above
  experiment: null            # the MLflow experiment; null: each job's run.name
