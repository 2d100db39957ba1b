# Training metrics to MLflow (torchrl MLFlowLogger). Needs `pip install mlflow`.
# tracking_uri null: a SQLite store in the run folder (sqlite:///RUN/mlflow.db; MLflow >= 3.10
# no longer takes a plain folder); or e.g. http://localhost:5000.
backend: mlflow
exp_name: torchdh
tracking_uri: null
log_dir: mlflow             # unused by MLflow (kept so every logger node has the same keys)
