"""Learning: the modular dynamics model, the recurrent modular visual-motor policy and their optimisation.

Simulator-free core of the paper's Algorithm 1, in three visibly separate parts (as mbrl-lib splits models, model
environments and agents):

- ``model/``: the dynamics model f(s, a, heightmap) (``dynamics``), trajectory datasets (``data``) and its fit
  (``training``, ``ModelTrainer``): the model-learning phase;
- ``model_env``: the model as an environment, differentiable T-step rollouts of a policy through it;
- ``policy_opt``: BPTT policy optimisation through those rollouts, with the start-state buffer and the adaptive
  learning rate: the policy-optimisation phase.

Shared by them: ``graph`` (designs compiled to packed per-type index tensors), ``networks`` (the modular GNN, one
MLP set per node type, heightmap CNN on the body), ``normalizer``, ``frames``, ``mirror`` (left-right images),
``reward`` (the weighted locomotion reward terms), ``policy`` (the recurrent Gaussian policy and the observation
function), ``controller`` (closed-loop use of a policy), ``height_grid`` (the terrain as a torch sampler) and
``policy_file`` (the checkpoint format).
"""

from modbot.learn.controller import PolicyController
from modbot.learn.errors import NonFiniteLossError
from modbot.learn.graph import DesignGraph, GraphBatch, NodeTensors, as_batch, compile_batch, compile_design
from modbot.learn.model import DynamicsConfig, ModelTrainConfig, ModelTrainer, ModularDynamics, TrajectoryData
from modbot.learn.model_env import RolloutResult, route_heightmaps, rollout
from modbot.learn.networks import HEIGHTMAP_POINTS, GNNConfig, ModularGNN
from modbot.learn.normalizer import Normalizer, TypeNormalizers
from modbot.learn.policy import ModularPolicy, Observation, PolicyConfig, observe
from modbot.learn.policy_opt import PolicyOptConfig, PolicyOptimizer, StartStates
from modbot.learn.reward import REWARD_TERMS, RewardConfig, total_reward

__all__ = [
    "DesignGraph", "DynamicsConfig", "GNNConfig", "GraphBatch", "HEIGHTMAP_POINTS",
    "ModelTrainConfig", "ModelTrainer", "ModularDynamics", "ModularGNN", "ModularPolicy", "NodeTensors",
    "NonFiniteLossError", "Normalizer", "Observation", "PolicyConfig", "PolicyController", "PolicyOptConfig",
    "PolicyOptimizer", "REWARD_TERMS", "RewardConfig", "RolloutResult", "StartStates", "TrajectoryData",
    "TypeNormalizers", "as_batch", "compile_batch", "compile_design", "observe", "rollout", "route_heightmaps",
    "total_reward",
]
