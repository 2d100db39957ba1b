"""The ``logger`` config group: torchrl.record.loggers behind conf/logger/*.yaml, train_log.csv kept."""

from __future__ import annotations

import importlib.util

import pytest
import torch
from tiny import TINY_PHYSICS_TRAIN

from torchdh.agents import TrainSettings, make_logger
from torchdh.config import compose_config
from torchdh.envs import EnvArtifacts


def _scalar_rows(run_dir, name):
    path = run_dir / "logs" / "train" / "scalars" / "train" / f"{name}.csv"
    return [tuple(float(x) for x in line.split(",")) for line in path.read_text().splitlines()]


def test_training_logs_through_torchrl_csv_logger_and_keeps_train_log(tmp_path):
    from torchdh.agents import train

    cfg = compose_config(TINY_PHYSICS_TRAIN, config_name="train")
    assert cfg.logger.backend == "csv"
    result = train(
        TrainSettings.from_config(cfg), tmp_path, EnvArtifacts(), progress=False
    )  # physics backend, fixed warm-up curve
    table = (tmp_path / "train_log.csv").read_text().splitlines()
    assert table[0] == "episode,round,frames,reward,loss,epsilon,frames_per_second,elapsed_s" and len(table) == 1 + 6
    rewards = _scalar_rows(tmp_path, "reward_mean")
    assert [step for step, _ in rewards] == [90.0, 180.0]  # one row per round, x = frames
    for k, (_, value) in enumerate(rewards):
        per_episode = [r["reward"] for r in result.log[3 * k : 3 * k + 3]]
        assert value == pytest.approx(sum(per_episode) / 3, rel=1e-6)
    assert [v for _, v in _scalar_rows(tmp_path, "epsilon")] == pytest.approx(
        [result.log[2]["epsilon"], result.log[5]["epsilon"]]
    )


def test_resumed_csv_logger_drops_the_rows_after_the_checkpoint(tmp_path):
    cfg = compose_config(["logger=csv"], config_name="train")
    logger = make_logger(cfg.logger, tmp_path)
    logger.log_metrics({"train/loss": 1.0}, step=10)
    logger.log_metrics({"train/loss": 0.5}, step=20)
    torch.save(logger.state_dict(), tmp_path / "checkpoint.pt")  # the checkpoint
    logger.log_metrics({"train/loss": 0.25}, step=30)  # logged, then the process was killed
    path = tmp_path / "logs" / "train" / "scalars" / "train" / "loss.csv"
    assert path.read_text().splitlines() == ["10,1.0", "20,0.5", "30,0.25"]
    saved = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    resumed = make_logger(cfg.logger, tmp_path, saved_state=saved)
    assert path.read_text().splitlines() == ["10,1.0", "20,0.5"]
    resumed.log_metrics({"train/loss": 0.3}, step=30)
    assert path.read_text().splitlines() == ["10,1.0", "20,0.5", "30,0.3"]


@pytest.mark.parametrize("backend,package", [("tensorboard", "tensorboard"), ("wandb", "wandb"), ("mlflow", "mlflow")])
def test_a_missing_logger_package_names_the_pip_install(tmp_path, backend, package):
    if importlib.util.find_spec(package) is not None:
        pytest.skip(f"{package} is installed here")
    cfg = compose_config([f"logger={backend}"], config_name="train")
    with pytest.raises(ModuleNotFoundError, match=f"pip install {package}"):
        make_logger(cfg.logger, tmp_path)


def test_no_logger_node_means_no_logger_and_a_wrong_backend_is_refused(tmp_path):
    assert make_logger(None, tmp_path) is None
    with pytest.raises(ValueError, match="logger.backend must be one of"):
        make_logger({"backend": "csvv", "exp_name": "train", "log_dir": "logs"}, tmp_path)


def test_training_logs_to_tensorboard_and_the_event_file_reads_back(tmp_path):
    """logger=tensorboard for real: the round's scalars land in an event file TensorBoard's own reader parses."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from torchdh.agents import train

    cfg = compose_config([*TINY_PHYSICS_TRAIN, "logger=tensorboard"], config_name="train")
    result = train(TrainSettings.from_config(cfg), tmp_path, EnvArtifacts(), progress=False)
    events = sorted((tmp_path / "tensorboard").rglob("events.out.tfevents.*"))
    assert events, f"no event file under {tmp_path / 'tensorboard'}"
    reader = EventAccumulator(str(events[0].parent))
    reader.Reload()
    rewards = reader.Scalars("train/reward_mean")
    assert [e.step for e in rewards] == [90, 180]  # one point per round, x = frames
    for k, event in enumerate(rewards):
        per_episode = [r["reward"] for r in result.log[3 * k : 3 * k + 3]]
        assert event.value == pytest.approx(sum(per_episode) / 3, rel=1e-5)


def test_training_logs_to_mlflow_and_the_run_reads_back(tmp_path):
    """logger=mlflow for real: the round's scalars land in the run folder's SQLite store (tracking_uri null),
    read back through MLflow's own client."""
    pytest.importorskip("mlflow")
    from mlflow.tracking import MlflowClient

    from torchdh.agents import train

    cfg = compose_config([*TINY_PHYSICS_TRAIN, "logger=mlflow"], config_name="train")
    result = train(TrainSettings.from_config(cfg), tmp_path, EnvArtifacts(), progress=False)
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    (experiment,) = [e for e in client.search_experiments() if e.name == cfg.logger.exp_name]
    (run,) = client.search_runs([experiment.experiment_id])
    history = client.get_metric_history(run.info.run_id, "train/reward_mean")
    assert [m.step for m in history] == [90, 180]  # one point per round, x = frames
    for k, metric in enumerate(history):
        per_episode = [r["reward"] for r in result.log[3 * k : 3 * k + 3]]
        assert metric.value == pytest.approx(sum(per_episode) / 3, rel=1e-5)
