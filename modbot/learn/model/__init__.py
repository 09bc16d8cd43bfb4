"""The learned dynamics model: ``f(s, a, heightmap) -> s'`` (``dynamics``), its trajectory datasets (``data``) and its
supervised fit (``training``)."""

from modbot.learn.model.data import TrajectoryData
from modbot.learn.model.dynamics import DynamicsConfig, ModularDynamics
from modbot.learn.model.training import ModelTrainConfig, ModelTrainer

__all__ = ["DynamicsConfig", "ModelTrainConfig", "ModelTrainer", "ModularDynamics", "TrajectoryData"]
