"""Learning: the modular dynamics model, the recurrent modular visual-motor policy and their optimisation.

Simulator-free core of the paper's Algorithm 1 (model learning and policy optimisation phases):

- ``graph``: designs compiled to packed per-type index tensors (``compile_design``, ``compile_batch``);
- ``networks``: the modular GNN (one MLP set per node type, heightmap CNN on the body);
- ``normalizer``: per-type mean/std normalisers stored as buffers;
- ``dynamics`` / ``data`` / ``model_training``: the model f(s, a, heightmap), datasets and ``ModelTrainer``;
- ``policy`` / ``controller``: the recurrent Gaussian policy, the observation function, closed-loop use;
- ``reward``: the weighted locomotion reward terms;
- ``model_rollout``: differentiable rollouts of the policy through the model;
- ``policy_optimizer``: BPTT policy optimisation with the start-state buffer and adaptive learning rate.
"""

from modbot.learn.controller import PolicyController
from modbot.learn.data import TrajectoryData
from modbot.learn.dynamics import DynamicsConfig, ModularDynamics
from modbot.learn.errors import NonFiniteLossError
from modbot.learn.graph import DesignGraph, GraphBatch, NodeTensors, as_batch, compile_batch, compile_design
from modbot.learn.model_rollout import RolloutResult, route_heightmaps, rollout
from modbot.learn.model_training import ModelTrainConfig, ModelTrainer
from modbot.learn.networks import HEIGHTMAP_POINTS, GNNConfig, ModularGNN
from modbot.learn.normalizer import Normalizer, TypeNormalizers
from modbot.learn.policy import ModularPolicy, Observation, PolicyConfig, observe
from modbot.learn.policy_optimizer import PolicyOptConfig, PolicyOptimizer, StartStates
from modbot.learn.reward import REWARD_TERMS, RewardConfig, total_reward

__all__ = [
    "DesignGraph", "DynamicsConfig", "GNNConfig", "GraphBatch", "HEIGHTMAP_POINTS",
    "ModelTrainConfig", "ModelTrainer", "ModularDynamics", "ModularGNN", "ModularPolicy", "NodeTensors",
    "NonFiniteLossError", "Normalizer", "Observation", "PolicyConfig", "PolicyController", "PolicyOptConfig",
    "PolicyOptimizer", "REWARD_TERMS", "RewardConfig", "RolloutResult", "StartStates", "TrajectoryData",
    "TypeNormalizers", "as_batch", "compile_batch", "compile_design", "observe", "rollout", "route_heightmaps",
    "total_reward",
]
