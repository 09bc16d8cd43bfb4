"""The recurrent modular visual-motor policy and its observation function.

Observation (``observe``): the state without x, y, yaw and the body's linear velocity (body: roll, pitch, wx, wy,
wz), module states as they are, plus the heightmap on the body node; Gaussian noise on request. It also carries the
heading error (the yaw from +x, the course), which only a policy with ``config.observe_heading`` reads: as the sine
and cosine appended to its body input, a compass beyond the paper's observation. A policy trained without it is
widened to one with it by ``observing_heading``, which starts with zero weights on those inputs.

Policy (``ModularPolicy``): a :class:`ModularGNN` with GRU node updates. Each node keeps a hidden vector across
control steps; one call = one control step = one internal propagation step. Each limb node outputs, per action
entry, a Gaussian: mean ``tanh(.)`` in [-1, 1] and a log-std (offset so a fresh network starts at
``config.init_std``, clamped to [log min_std, log max_std]). Sampled actions are reparameterised
(``mean + std * eps``, differentiable for BPTT) and clipped to [-1, 1].

Inputs are scaled with fixed, catalog-derived statistics stored as buffers (joint angle minus nominal; joint
velocities divided by the joint's max speed), so the policy is the same function whatever data it has seen.

Mirror (``config.mirror``): the network also runs on the observation's left-right mirror image (the design's
modules on their twin ports, see ``modbot.learn.mirror``), in the same call, with its own hidden vectors; the
action is the mean of the two answers, the second mirrored back. The policy then commutes with the reflection:
a mirrored history gives the mirrored action, so a symmetric design on symmetric ground has no preferred side.
Its hidden vectors are the two halves side by side (``hidden_size`` = 2 × the network's).

Latency: the policy does not delay anything itself; a caller that wants the paper's one-step latency feeds the
observation of step t-1 at step t (``model_env`` carries the previous state along its rollout; ``controller``
uses ``modbot.sim.observation.Delay``, as the simulator's own observation function does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from pydantic import ConfigDict, Field
from torch import Tensor, nn

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.learn.graph import LIMB_TYPES, DesignGraph, GraphBatch, NodeTensors, as_batch
from modbot.learn.networks import HEIGHTMAP_POINTS, GNNConfig, GNNStep, ModularGNN
from modbot.learn.mirror import ACTION_MAP, OBSERVATION_MAP, mirror_doubled, mirror_heightmap, mirror_values
from modbot.learn.normalizer import TypeNormalizers
from modbot.retired import RetiringModel
from modbot.sim.layout import BODY_OBS_INDEX, BODY_STATE, action_size
from modbot.sim.observation import NoiseLike
from modbot.sim.observation import noise_std as noise_std_of

POLICY_INPUT_SIZES = {"body": len(BODY_OBS_INDEX), "leg": 6, "wheel": 3}
HEADING_INPUTS = 2  # sin, cos of the heading error, after the body's other inputs (``observe_heading``)
YAW = BODY_STATE.index("yaw")
LOG_2PI_E = math.log(2 * math.pi * math.e)


class PolicyConfig(RetiringModel):
    """Recurrent modular policy architecture and action distribution."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    RETIRED = {"contact_probes": ()}
    SECTION = "policy."

    gnn: GNNConfig = Field(default_factory=lambda: GNNConfig(update="gru"),
                           description="network architecture (update should be 'gru': the policy's memory)")
    init_std: float = Field(0.3, gt=0, description="action std of a fresh policy, fraction of max joint speed: its "
                                                   "first exploration")
    min_std: float = Field(0.02, gt=0, description="lower clamp of the action std, fraction of max speed: some "
                                                   "exploration is always left")
    max_std: float = Field(1.0, gt=0, description="upper clamp of the action std, fraction of max speed: the actions "
                                                  "are not all clipped at ±1")
    mirror: bool = Field(False, description="left-right equivariant: average the network with its mirror image "
                                            "(2× compute; symmetric designs cannot learn a turn)")
    observe_heading: bool = Field(False, description="the body node also sees its heading error (sin and cos of the "
                                                     "yaw from +x, the course): a compass, beyond the paper's "
                                                     "observation, so the policy can steer back on course")


@dataclass
class Observation:
    """What the policy sees: packed node observations and the body's heightmap, with their graph."""

    graph: GraphBatch
    nodes: NodeTensors
    """body (N_body, 5: roll, pitch, wx, wy, wz); leg (N_leg, 6); wheel (N_wheel, 3)."""
    heightmap: Tensor
    """(N_body, 21, 21) terrain height minus body z, m."""
    heading: Tensor | None = None
    """(N_body,) heading error, rad in [-π, π]: the body's yaw from +x; read only by ``observe_heading`` policies."""


def observe(graph: GraphBatch, state: NodeTensors, heightmap: Tensor, noise_std: float | NoiseLike | None = 0.0,
            generator: torch.Generator | None = None) -> Observation:
    """The observation function O(s) (``modbot.sim.observation``) on packed tensors, differentiable: drops x, y, yaw
    and linear velocity, adds Gaussian noise if asked (the noise layout of ``modbot.sim.observation.noise_std``).

    ``noise_std``: one std for every entry (and the heightmap, in m), or a per-field object (:class:`NoiseLike`).
    """
    nodes = {"body": state["body"][:, list(BODY_OBS_INDEX)], "leg": state["leg"], "wheel": state["wheel"]}
    nodes, heightmap = add_observation_noise(nodes, heightmap, noise_std, generator)
    return Observation(graph, nodes, heightmap, heading_error(state["body"]))


def heading_error(body_states: Tensor) -> Tensor:
    """``(N, 12)`` body states -> ``(N,)`` yaw wrapped to [-π, π] (a model's rollout may run past ±π)."""
    yaw = body_states[:, YAW]
    return torch.atan2(torch.sin(yaw), torch.cos(yaw))


def heading_features(heading: Tensor) -> Tensor:
    """``(N,)`` heading errors -> the ``(N, 2)`` inputs an ``observe_heading`` body node gets: sin and cos."""
    return torch.stack([torch.sin(heading), torch.cos(heading)], dim=-1)


def no_noise(noise_std: float | NoiseLike | None) -> bool:
    return noise_std is None or (isinstance(noise_std, (int, float)) and noise_std == 0)


def add_observation_noise(nodes: NodeTensors, heightmap: Tensor, noise_std: float | NoiseLike | None,
                          generator: torch.Generator | None = None) -> tuple[NodeTensors, Tensor]:
    """``observe``'s noise: per type in ``nodes`` order (body, leg, wheel), then the heightmap (if its std > 0)."""
    if no_noise(noise_std):
        return nodes, heightmap
    per_type, hm_std = noise_std_of(noise_std)
    noisy = {}
    for t, x in nodes.items():
        std = x.new_tensor(per_type[t])
        noisy[t] = x + std * randn_like(x, generator)
    if hm_std > 0:
        heightmap = heightmap + hm_std * randn_like(heightmap, generator)
    return noisy, heightmap


def randn_like(x: Tensor, generator: torch.Generator | None) -> Tensor:
    """Standard normal noise shaped like ``x``, drawn from ``generator`` even if it lives on another device."""
    if generator is None or generator.device == x.device:
        return torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
    return torch.randn(x.shape, generator=generator, device=generator.device, dtype=x.dtype).to(x.device)


def gaussian_entropy(std: Tensor) -> Tensor:
    """Entropy of each independent Gaussian entry, nats."""
    return 0.5 * LOG_2PI_E + torch.log(std)


def geometric_mean_std(mean_entropy: float) -> float:
    """The action std behind a mean of :func:`gaussian_entropy` over entries: their geometric-mean std."""
    return math.exp(mean_entropy - 0.5 * LOG_2PI_E)


def _catalog_input_stats() -> dict[str, tuple[list[float], list[float]]]:
    leg, wheel = CATALOG.leg.joints, CATALOG.wheel.joints
    return {
        "body": ([0.0] * 5, [0.3, 0.3, 1.0, 1.0, 1.0]),
        "leg": ([j.nominal for j in leg] + [0.0] * 3, [0.5] * 3 + [j.max_speed for j in leg]),
        "wheel": ([wheel[0].nominal, 0.0, 0.0], [0.5, wheel[0].max_speed, wheel[1].max_speed]),
    }


class ModularPolicy(nn.Module):
    """Recurrent modular Gaussian policy; see the module docstring."""

    def __init__(self, config: PolicyConfig | None = None):
        super().__init__()
        self.config = config or PolicyConfig()
        out_sizes = {"body": 0, **{t: 2 * action_size(t) for t in LIMB_TYPES}}
        in_sizes = dict(POLICY_INPUT_SIZES)
        if self.config.observe_heading:
            in_sizes["body"] += HEADING_INPUTS
        self.net = ModularGNN(in_sizes, out_sizes, self.config.gnn)
        self.input_norm = TypeNormalizers(POLICY_INPUT_SIZES, min_std=1e-3)
        for t, (mean, std) in _catalog_input_stats().items():
            self.input_norm[t].set(torch.tensor(mean), torch.tensor(std))
        self._log_std_offset = math.log(self.config.init_std)
        self._log_std_bounds = (math.log(self.config.min_std), math.log(self.config.max_std))

    @property
    def hidden_size(self) -> int:
        return self.net.hidden_size * (2 if self.config.mirror else 1)

    def initial_hidden(self, batch: int | None, graph: GraphBatch | DesignGraph | Design | str) -> NodeTensors:
        """Zero hidden vectors for every node: ``{type: (rows, hidden)}``. ``batch`` may be None for a GraphBatch."""
        g = as_batch(graph, batch)
        p = next(self.parameters())
        return {t: p.new_zeros((g.rows[t], self.hidden_size)) for t in g.rows}

    def distribution(self, obs: Observation, hidden: NodeTensors | None, stacked_hidden: bool = False
                     ) -> tuple[NodeTensors, NodeTensors, NodeTensors]:
        """-> (mean ``{limb type: (rows, A)}``, std, new hidden).

        ``stacked_hidden``: a mirror policy's hidden state in and out as the network runs it, ``(2 rows, H)`` (the
        batch's rows, then its mirror's) instead of side by side; an exported graph carries it so, which saves
        the reshuffle at every step."""
        if self.config.mirror:
            return self._mirrored_distribution(obs, hidden, stacked_hidden)
        inputs = self.with_heading(self.input_norm.normalize(obs.nodes), obs.heading)
        out, h = self.net(obs.graph, inputs, obs.heightmap, hidden)
        mean, std = self._heads(out)
        return mean, std, h

    def with_heading(self, inputs: NodeTensors, heading: Tensor | None) -> NodeTensors:
        """Normalised node inputs -> the network's: an ``observe_heading`` body node gets :func:`heading_features`
        appended."""
        if not self.config.observe_heading:
            return inputs
        if heading is None:
            raise ValueError("this policy observes its heading (policy.observe_heading) but the observation has none")
        return {**inputs, "body": torch.cat([inputs["body"], heading_features(heading)], dim=-1)}

    def _heads(self, out: NodeTensors) -> tuple[NodeTensors, NodeTensors]:
        lo, hi = self._log_std_bounds
        mean, std = {}, {}
        for t in LIMB_TYPES:
            a = action_size(t)
            mean[t] = torch.tanh(out[t][:, :a])
            std[t] = torch.exp((out[t][:, a:] + self._log_std_offset).clamp(lo, hi))
        return mean, std

    def _mirrored_distribution(self, obs: Observation, hidden: NodeTensors | None, stacked_hidden: bool = False
                               ) -> tuple[NodeTensors, NodeTensors, NodeTensors]:
        graph = obs.graph
        nodes = {t: torch.cat([x, mirror_values(x, t, "observation")]) for t, x in obs.nodes.items()}
        hm = obs.heightmap.reshape(-1, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)
        hm = torch.cat([hm, mirror_heightmap(hm)])
        h_in = hidden if hidden is None or stacked_hidden else {t: stack_halves(h) for t, h in hidden.items()}
        doubled = mirror_doubled(graph)
        # the mirror image turns the other way
        heading = None if obs.heading is None else torch.cat([obs.heading, -obs.heading])
        out, h = self.net(doubled, self.with_heading(self.input_norm.normalize(nodes), heading), hm, h_in)
        mean2, std2 = self._heads(out)
        mean, std = {}, {}
        for t in LIMB_TYPES:
            n = graph.rows[t]
            mean[t] = 0.5 * (mean2[t][:n] + mirror_values(mean2[t][n:], t, "action"))
            std[t] = 0.5 * (std2[t][:n] + std2[t][n:])
        return mean, std, (h if stacked_hidden else {t: side_by_side(v) for t, v in h.items()})

    def act(self, obs: Observation, hidden: NodeTensors | None, deterministic: bool = False,
            generator: torch.Generator | None = None) -> tuple[NodeTensors, NodeTensors, tuple[NodeTensors,
                                                                                                NodeTensors]]:
        """One control step -> (action in [-1, 1], new hidden, (mean, std)); all packed per limb type.

        Stochastic actions are ``clip(mean + std * eps, -1, 1)`` with ``eps ~ N(0, 1)`` (reparameterised).
        """
        mean, std, h = self.distribution(obs, hidden)
        if deterministic:
            return dict(mean), h, (mean, std)
        action = {}
        for t in LIMB_TYPES:
            m = mean[t]
            action[t] = (m + std[t] * randn_like(m, generator)).clamp(-1.0, 1.0)
        return action, h, (mean, std)

    def compile_step(self, graph: GraphBatch) -> PolicyStep:
        """Inference fast path for ``graph``: :meth:`act` in eval mode, minus per-call overhead (``PolicyStep``)."""
        return PolicyStep(self, graph)

    def entropy(self, graph: GraphBatch, std: NodeTensors) -> Tensor:
        """``(N_body,)`` mean entropy per action entry of each sample (nats)."""
        return graph.mean_over_actions(lambda t: gaussian_entropy(std[t]).sum(-1))

    def observing_heading(self) -> ModularPolicy:
        """This policy with ``observe_heading`` on and the same function: the body encoder's first layer gets zero
        weights for the heading inputs, so the policy acts as before until training gives them weight (how a
        policy trained without a compass is fine-tuned with one). Itself if it already observes its heading."""
        if self.config.observe_heading:
            return self
        wider = ModularPolicy(self.config.model_copy(update={"observe_heading": True}))
        state = self.state_dict()
        key = "net.encoders.body.0.0.weight"  # the first Linear of the body encoder's MLP
        weight, at = state[key], len(BODY_OBS_INDEX)
        state[key] = torch.cat([weight[:, :at], weight.new_zeros((weight.shape[0], HEADING_INPUTS)),
                                weight[:, at:]], dim=1)
        wider.load_state_dict(state)
        wider.train(self.training)
        return wider

    # --- checkpoints --------------------------------------------------------------------------------------
    def to_checkpoint(self) -> dict:
        return {"kind": "modbot.policy", "config": self.config.model_dump(), "state_dict": self.state_dict()}

    @classmethod
    def from_checkpoint(cls, data: dict) -> ModularPolicy:
        if data.get("kind") != "modbot.policy":
            raise ValueError(f"not a policy checkpoint (kind={data.get('kind')!r})")
        policy = cls(PolicyConfig.model_validate(data["config"]))
        policy.load_state_dict(data["state_dict"])
        return policy


def stack_halves(hidden: Tensor) -> Tensor:
    """A mirror policy's ``(rows, 2H)`` hidden vectors -> ``(2 rows, H)``: the batch's, then its mirror's."""
    a, b = hidden.chunk(2, dim=-1)
    return torch.cat([a, b])


def side_by_side(hidden: Tensor) -> Tensor:
    """Inverse of :func:`stack_halves`."""
    n = hidden.shape[0] // 2
    return torch.cat([hidden[:n], hidden[n:]], dim=-1)


class PolicyStep:
    """:meth:`ModularPolicy.act` in evaluation mode for one fixed :class:`GraphBatch`, for closed-loop inference.

    The same function and random draws as ``policy.eval()`` then ``act`` (to float rounding, ~1e-7; see
    :class:`modbot.learn.networks.GNNStep` for what is precomputed); it leaves the module's train/eval flag
    alone, so it is safe while another thread trains the same policy. ``std`` is only computed for stochastic
    actions. A mirror policy runs its two halves as one batch of twice the rows, as in training, and carries its
    hidden vectors between calls in that stacked form (:meth:`step_hidden` / :meth:`policy_hidden` convert from
    and to the policy's layout), so a control step does not split and re-join them. Call under
    ``inference_mode`` or ``no_grad``. Rebuild after replacing the policy's modules (updating their values in
    place, e.g. by an optimiser or ``load_state_dict``, is fine).
    """

    def __init__(self, policy: ModularPolicy, graph: GraphBatch):
        self.policy, self.graph = policy, graph
        self.mirror = policy.config.mirror
        self.net_graph = mirror_doubled(graph) if self.mirror else graph
        self.net = GNNStep(policy.net, self.net_graph)
        present = [t for t in POLICY_INPUT_SIZES if t == "body" or graph.rows[t] > 0]
        self.norm = [(t, policy.input_norm[t].mean, policy.input_norm[t].std) for t in present
                     if t in policy.input_norm]
        self.heads = [(t, action_size(t), graph.rows[t]) for t in LIMB_TYPES]
        p = next(policy.parameters())
        self.empty_action = {t: p.new_zeros((0, action_size(t))) for t in LIMB_TYPES if graph.rows[t] == 0}
        # mirror images as precomputed affine maps: the batch-1 budget has no room for building small tensors
        self.observation_maps = {t: (p.new_tensor(OBSERVATION_MAP[t][0]), p.new_tensor(OBSERVATION_MAP[t][1]))
                                 for t in present}
        self.action_signs = {t: p.new_tensor(ACTION_MAP[t][0]) for t in LIMB_TYPES}
        self.heightmap_index = None  # a mirror policy's heightmaps and their mirror images (columns flipped)
        if self.mirror:
            cells = torch.arange(graph.rows["body"] * HEIGHTMAP_POINTS ** 2, device=p.device).reshape(
                -1, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)
            self.heightmap_index = torch.cat([cells, cells.flip(-1)]).reshape(-1)

    def step_hidden(self, hidden: NodeTensors | None) -> NodeTensors | None:
        """The policy's hidden vectors (as :meth:`ModularPolicy.act` takes them) -> the form ``__call__`` carries."""
        if not self.mirror or hidden is None:
            return hidden
        return {t: stack_halves(h) for t, h in hidden.items()}

    def policy_hidden(self, hidden: NodeTensors | None) -> NodeTensors | None:
        """Inverse of :meth:`step_hidden`."""
        if not self.mirror or hidden is None:
            return hidden
        return {t: side_by_side(h) for t, h in hidden.items()}

    def __call__(self, nodes: NodeTensors, heightmap: Tensor | None, hidden: NodeTensors | None,
                 deterministic: bool = True, generator: torch.Generator | None = None,
                 heading: Tensor | None = None) -> tuple[NodeTensors, NodeTensors]:
        """Observed ``nodes`` (as ``Observation.nodes``; ``heading`` as ``Observation.heading``, needed by an
        ``observe_heading`` policy) and hidden vectors in this step's form (see :meth:`step_hidden`; ``None`` for
        zeros) -> (action ``{limb type: (rows, A)}``, new hidden in that form)."""
        x = dict(nodes)
        if self.mirror:
            for t, (sign, shift) in self.observation_maps.items():
                x[t] = torch.cat([x[t], torch.addcmul(shift, sign, x[t])])
            if heightmap is not None:
                heightmap = heightmap.reshape(-1).index_select(0, self.heightmap_index).reshape(
                    -1, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)
            if heading is not None:
                heading = torch.cat([heading, -heading])
        normalized = dict(x)
        for t, mean, std in self.norm:
            normalized[t] = (x[t] - mean) / std
        normalized = self.policy.with_heading(normalized, heading)
        out, h = self.net(normalized, heightmap, hidden)
        p = self.policy
        lo, hi = p._log_std_bounds
        action = {}
        for t, a, n in self.heads:  # every type, zero rows included: the same generator draws as ``act``
            if deterministic and t in self.empty_action:
                continue
            o = out[t]
            m = torch.tanh(o.narrow(1, 0, a))
            if self.mirror:
                m = 0.5 * (m[:n] + self.action_signs[t] * m[n:])
            if deterministic:
                action[t] = m
                continue
            std = torch.exp((o[:, a:] + p._log_std_offset).clamp(lo, hi))
            if self.mirror:
                std = 0.5 * (std[:n] + std[n:])
            action[t] = (m + std * randn_like(m, generator)).clamp(-1.0, 1.0)
        if deterministic:
            action.update(self.empty_action)
        return action, h
