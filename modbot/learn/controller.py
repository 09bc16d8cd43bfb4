"""Closed-loop use of a trained policy on one design (simulation collection, evaluation, hardware).

``PolicyController`` keeps the policy's hidden vectors and applies the one-step latency the policy was trained
with: the action returned at step t is computed from the observation of step t-1 (at the first step after a
reset, from the current one). Inputs are one design's flat states (``modbot.sim.layout`` order) and heightmaps;
numpy arrays or tensors, with or without the batch dimension.

Each call runs the policy in evaluation mode. By default (``fast=True``) it goes through a path built once per
``reset`` (:meth:`ModularPolicy.compile_step`): inputs are copied into preallocated buffers, the observation is
one gather per node type from precomputed state columns, and the network runs as plain functions of its
parameters under ``inference_mode``, without toggling the module's train/eval flag (``hidden`` is then in the
form that step carries, :meth:`PolicyStep.step_hidden`). It gives the same actions as
``observe`` + ``policy.eval()`` + ``policy.act`` (``fast=False``, also used for policies that override ``act``).
For the hexapod at batch 1 on one thread this is well under a millisecond per control step (see
``modbot bench learn``).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from modbot.design.design import NODE_TYPES, Design
from modbot.learn.graph import LIMB_TYPES, compile_batch, compile_design
from modbot.learn.networks import HEIGHTMAP_POINTS, HeightmapEncoder, ModularGNN
from modbot.learn.policy import POLICY_INPUT_SIZES, ModularPolicy, add_observation_noise, heading_error, observe
from modbot.sim.layout import BODY_OBS_INDEX
from modbot.sim.observation import Delay, NoiseLike


def _fast_capable(policy: ModularPolicy) -> bool:
    """The fast path re-implements ``act``/``distribution``/``forward``: only for policies that keep ours."""
    cls, net = type(policy), type(policy.net)
    hm = getattr(policy.net, "heightmap_encoder", None)
    return (isinstance(policy, ModularPolicy) and cls.act is ModularPolicy.act
            and cls.distribution is ModularPolicy.distribution and net.forward is ModularGNN.forward
            and (hm is None or type(hm).forward is HeightmapEncoder.forward))


class PolicyController:
    def __init__(self, policy: ModularPolicy, design: Design | str, batch: int = 1, deterministic: bool = True,
                 noise: float | NoiseLike | None = 0.0, latency: bool = True,
                 generator: torch.Generator | None = None, fast: bool = True):
        self.policy = policy
        self.design = compile_design(design).design
        self.graph = compile_batch([self.design], batch)
        self.batch = batch
        self.deterministic, self.noise, self.latency, self.generator = deterministic, noise, latency, generator
        self.fast = fast
        self.reset()

    def reset(self) -> None:
        """Zero hidden vectors; forget the previous observation; (re)build the fast path."""
        self.hidden = self.policy.initial_hidden(None, self.graph)
        self.delay: Delay[tuple[Tensor, Tensor]] = Delay(1 if self.latency else 0)
        self._step = None
        if self.fast and _fast_capable(self.policy):
            try:
                self._build_fast()
            except NotImplementedError:  # a layer the fast path has no functional form for: the plain path
                self._step = None

    # --- fast path ----------------------------------------------------------------------------------------
    def _build_fast(self) -> None:
        dev = next(self.policy.parameters()).device
        g = compile_design(self.design)
        B = self.batch
        step = self.policy.compile_step(self.graph.to(dev) if dev.type != "cpu" else self.graph)
        cols = {"body": g.state_index["body"][0, list(BODY_OBS_INDEX)],
                **{t: g.state_index[t].reshape(-1) for t in LIMB_TYPES}}
        self._columns = {t: (c.to(dev), POLICY_INPUT_SIZES[t]) for t, c in cols.items()}
        self._counts = {t: g.count(t) for t in NODE_TYPES}
        self._empty = {t: torch.zeros((0, w), device=dev) for t, (_, w) in self._columns.items()}
        self._buffers = [(torch.zeros((B, g.state_dim), device=dev),
                          torch.zeros((B, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS), device=dev)) for _ in range(2)]
        self._current = 0
        inverse = g._action_inverse
        self._action_types = [t for t in LIMB_TYPES if g.count(t) > 0]
        self._action_inverse = (None if torch.equal(inverse, torch.arange(inverse.numel())) else inverse.to(dev))
        self._step = step
        self._heading = self.policy.config.observe_heading
        self.hidden = step.step_hidden(self.hidden)  # from here on in the form the fast path carries

    @staticmethod
    def _load(buffer: Tensor, value, what: str) -> None:
        x = value if isinstance(value, Tensor) else torch.from_numpy(np.ascontiguousarray(value))
        if x.numel() != buffer.numel():
            raise ValueError(f"{what}: expected {buffer.numel()} values {tuple(buffer.shape)}, got shape "
                             f"{tuple(x.shape)}")
        buffer.copy_(x.reshape(buffer.shape))

    def _call_fast(self, state, heightmap) -> Tensor:
        s_buf, h_buf = self._buffers[self._current]
        self._load(s_buf, state, "state")
        self._load(h_buf, heightmap, "heightmap")
        seen_s, seen_h = self.delay((s_buf, h_buf))  # two buffers, used in turn: the delayed one is not overwritten
        self._current ^= 1
        nodes = {}
        for t, (cols, width) in self._columns.items():
            n = self._counts[t]
            nodes[t] = seen_s.index_select(1, cols).reshape(self.batch * n, width) if n else self._empty[t]
        nodes, seen_h = add_observation_noise(nodes, seen_h, self.noise, self.generator)
        heading = heading_error(seen_s) if self._heading else None  # the body's columns lead the state
        action, self.hidden = self._step(nodes, seen_h, self.hidden, self.deterministic, self.generator, heading)
        B = self.batch
        if len(self._action_types) == 1:
            flat = action[self._action_types[0]].reshape(B, -1)
        else:
            flat = torch.cat([action[t].reshape(B, -1) for t in self._action_types], dim=-1)
        if self._action_inverse is not None:
            flat = flat.index_select(1, self._action_inverse)
        return flat

    # --- plain path ---------------------------------------------------------------------------------------
    def _call_plain(self, state, heightmap) -> Tensor:
        s = torch.as_tensor(np.asarray(state) if not isinstance(state, Tensor) else state, dtype=torch.float32)
        h = torch.as_tensor(np.asarray(heightmap) if not isinstance(heightmap, Tensor) else heightmap,
                            dtype=torch.float32)
        s = s.reshape(self.batch, -1)
        h = h.reshape(self.batch, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)
        seen_s, seen_h = self.delay((s, h))
        was = self.policy.training
        self.policy.eval()
        try:
            obs = observe(self.graph, self.graph.pack_state([seen_s]), seen_h, self.noise, self.generator)
            action, self.hidden, _ = self.policy.act(obs, self.hidden, self.deterministic, self.generator)
        finally:
            self.policy.train(was)
        return self.graph.unpack_action(action)[0]

    def __call__(self, state, heightmap) -> Tensor:
        """state ``(B, S)`` or ``(S,)``, heightmap ``(B, 21, 21)`` or ``(21, 21)`` -> action ``(B, A)``/``(A,)``."""
        single = (state.ndim if hasattr(state, "ndim") else np.ndim(state)) == 1
        if self._step is not None:
            with torch.inference_mode():
                flat = self._call_fast(state, heightmap)
            flat = flat.clone()  # an ordinary tensor for the caller (inference tensors refuse in-place updates)
        else:
            with torch.no_grad():
                flat = self._call_plain(state, heightmap)
        return flat[0] if single else flat
