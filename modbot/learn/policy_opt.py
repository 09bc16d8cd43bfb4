"""The policy-optimisation phase of Algorithm 1: BPTT through the frozen model, with a start-state buffer.

One :meth:`PolicyOptimizer.step`:
1. take the whole buffer (``batch_size`` start states + policy hidden vectors, split evenly over the designs);
2. roll the policy through the model for ``horizon`` steps (``model_env.rollout``: sampled actions,
   observation noise, one-step latency, heightmaps at the predicted poses);
3. loss = -(mean over designs of the mean summed reward) - entropy_coef · mean entropy (eq. 2 of the paper); Adam
   step with gradient norm clipping. A NaN/inf loss or gradient never reaches the parameters: the policy is
   reverted to the last checkpoint, the learning rate lowered, the buffer refreshed, and the event logged (too many
   in a row raise :class:`~modbot.learn.errors.NonFiniteLossError`);
4. refill the buffer: a ``imagined_fraction`` share gets mid-rollout (step T/2) states, their previous states and
   hidden vectors from randomly chosen rollouts (truncated BPTT: those robots keep walking in imagination), the
   rest fresh simulation start states with zero hidden vectors.

Adaptive learning rate: a validation reward (deterministic policy, no noise, ``validation_multiplier`` × the batch
of fixed simulation start states) is computed before the first step and every ``validate_every`` steps. If it drops
below the last checkpointed value (minus ``validation_tolerance``), the policy and Adam state go back to that
checkpoint and the learning rate is multiplied by ``lr_decay``; otherwise the current policy becomes the
checkpoint. ``reverts`` counts the reverts.

The model is held fixed: it is put in ``eval()`` mode and its parameters are excluded from autograd during the
rollouts (their ``requires_grad`` flags are restored afterwards).
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import time
from dataclasses import dataclass
from collections.abc import Callable, Iterator, Sequence

import torch

from pydantic import ConfigDict, Field
from torch import Tensor, nn

from modbot.design.design import Design
from modbot.learn.errors import NonFiniteLossError
from modbot.learn.graph import compile_batch, compile_design
from modbot.learn.model_env import DynamicsLike, HeightmapFn, RolloutResult, rollout, route_heightmaps
from modbot.learn.policy import ModularPolicy
from modbot.learn.reward import RewardConfig
from modbot.retired import RetiringModel
from modbot.sim.observation import NoiseLike

log = logging.getLogger(__name__)


class PolicyOptConfig(RetiringModel):
    """Settings of the policy-optimisation phase."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    RETIRED = {"action_gain_spread": 0.0, "yaw_drift_spread": 0.0, "port_swap_fraction": 0.0}
    SECTION = "policy_opt."

    batch_size: int = Field(256, ge=1, description="start states per step, all designs together (split evenly: eq. 2's "
                                                   "mean over designs)")
    horizon: int = Field(20, ge=1, description="rollout length T, control steps: longer sees further but costs more "
                                               "and exploits model errors more")
    lr: float = Field(1e-3, gt=0, description="initial Adam learning rate")
    lr_decay: float = Field(0.5, gt=0, lt=1, description="learning-rate factor applied at each revert (the paper's "
                                                         "adaptive learning rate)")
    min_lr: float = Field(1e-6, gt=0, description="the learning rate is never lowered below this, so optimisation "
                                                  "never stops outright")
    grad_clip: float = Field(1.0, gt=0, description="max global gradient norm: one exploding BPTT gradient cannot undo "
                                                    "the policy")
    entropy_coef: float = Field(1e-3, ge=0, description="weight of the entropy bonus, reward units per nat: keeps "
                                                        "exploring for the climb")
    imagined_fraction: float = Field(0.5, ge=0, le=1, description="share of the buffer refilled from imagination: "
                                                                  "truncated BPTT, robots walk on past T")
    validate_every: int = Field(20, ge=1, description="steps between validation checks (the adaptive learning rate)")
    validation_multiplier: int = Field(10, ge=1, description="validation set size, in batches: a validation reward "
                                                             "steadier than one batch's")
    validation_tolerance: float = Field(0.0, ge=0, description="allowed validation-reward drop before a revert: noise "
                                                               "in the check does not revert")
    obs_noise: float = Field(0.0, ge=0, description="std of observation noise in training rollouts (rad, rad/s, m): "
                                                    "robustness to sensor noise")
    detach_heightmap_pose: bool = Field(False, description="no gradient through the heightmap lookup's pose: faster, "
                                                           "without the gradient of what the map shows as the body "
                                                           "moves")
    max_nonfinite: int = Field(5, ge=1, description="consecutive NaN/inf steps tolerated before raising: one bad step "
                                                    "is reverted, a broken model is reported")
    seed: int = Field(0, description="seed of the buffer sampling, action and observation noise")


@dataclass
class StartStates:
    """Simulation start states of one design: ``states (P, S)``; ``env (P,)`` indexes ``heightmap_fns``."""

    design: Design | str
    states: Tensor
    env: Tensor | None = None

    def __post_init__(self) -> None:
        self.graph = compile_design(self.design)
        self.design = self.graph.design
        if self.states.ndim != 2 or self.states.shape[1] != self.graph.state_dim or self.states.shape[0] == 0:
            raise ValueError(f"start states of {self.design.to_string()}: expected (P >= 1, "
                             f"{self.graph.state_dim}), got {tuple(self.states.shape)}")
        if self.env is None:
            self.env = torch.zeros(self.states.shape[0], dtype=torch.long)
        if self.env.shape != (self.states.shape[0],):
            raise ValueError(f"start states of {self.design.to_string()}: env must be ({self.states.shape[0]},)")


@contextlib.contextmanager
def frozen(module: nn.Module | object) -> Iterator[None]:
    """``module`` in eval mode with ``requires_grad=False`` inside the block; both restored afterwards.

    Anything that is not an ``nn.Module`` (a hand-written model) passes through untouched.
    """
    if not isinstance(module, nn.Module):
        yield
        return
    flags = [p.requires_grad for p in module.parameters()]
    was_training = module.training
    module.eval()
    for p in module.parameters():
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, f in zip(module.parameters(), flags):
            p.requires_grad_(f)
        module.train(was_training)


@dataclass
class _Buffer:
    states: Tensor  # (b, S)
    prev: Tensor  # (b, S)
    hidden: Tensor  # (b, num_nodes, H)
    env: Tensor  # (b,)


class PolicyOptimizer:
    """Runs the policy-optimisation phase; see the module docstring."""

    def __init__(self, policy: ModularPolicy, model: DynamicsLike, starts: Sequence[StartStates],
                 heightmap_fns: HeightmapFn | Sequence[HeightmapFn], config: PolicyOptConfig | None = None,
                 reward_config: RewardConfig | None = None, noise: float | NoiseLike | None = None):
        self.policy, self.model = policy, model
        self.config = cfg = config or PolicyOptConfig()
        self.reward_config = reward_config or RewardConfig()
        self.noise = cfg.obs_noise if noise is None else noise
        self.starts = list(starts)
        if not self.starts:
            raise ValueError("PolicyOptimizer needs start states for at least one design")
        self.heightmap_fns = [heightmap_fns] if callable(heightmap_fns) else list(heightmap_fns)
        for s in self.starts:
            if int(s.env.max()) >= len(self.heightmap_fns) or int(s.env.min()) < 0:
                raise ValueError(f"start states of {s.design.to_string()} name terrain {int(s.env.max())}, "
                                 f"but {len(self.heightmap_fns)} heightmap function(s) were given")
        self.device = next(policy.parameters()).device
        self._pools = [(s.states.to(self.device, torch.float32), s.env.to(self.device)) for s in self.starts]
        self.designs = [s.design for s in self.starts]
        self.sub_batch = max(1, cfg.batch_size // len(self.starts))
        self.graph = compile_batch(self.designs, self.sub_batch, device=self.device)
        self.val_graph = compile_batch(self.designs, self.sub_batch * cfg.validation_multiplier, device=self.device)
        self.generator = torch.Generator().manual_seed(cfg.seed)
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=cfg.lr, foreach=True)
        self.lr = cfg.lr
        self.steps = 0
        self.reverts = 0
        self.nonfinite = 0
        self._consecutive_nonfinite = 0
        self.events: list[dict] = []
        self.history: list[dict] = []
        self.buffers = [self._fresh(i, self.sub_batch) for i in range(len(self.starts))]
        val_gen = torch.Generator().manual_seed(cfg.seed + 1)
        self.val_buffers = [self._fresh(i, self.sub_batch * cfg.validation_multiplier, val_gen)
                            for i in range(len(self.starts))]
        self.checkpoint_reward: float | None = None
        self._checkpoint: tuple[dict, dict] | None = None

    # --- buffer -------------------------------------------------------------------------------------------
    def _fresh(self, d: int, n: int, generator: torch.Generator | None = None) -> _Buffer:
        pool, env = self._pools[d]
        idx = torch.randint(pool.shape[0], (n,), generator=generator or self.generator).to(self.device)
        states = pool[idx]
        hidden = states.new_zeros((n, self.starts[d].graph.num_nodes, self.policy.hidden_size))
        return _Buffer(states, states.clone(), hidden, env[idx])

    def _pack(self, graph, buffers: Sequence[_Buffer]):
        state = graph.pack_state([b.states for b in buffers])
        prev = graph.pack_state([b.prev for b in buffers])
        hidden = graph.pack_nodes([b.hidden for b in buffers])
        env = torch.cat([b.env for b in buffers])
        return state, prev, hidden, env

    def _refill(self, result: RolloutResult) -> None:
        g = self.graph
        mid = [s.detach() for s in g.unpack_state(result.mid_state)]
        mid_prev = [s.detach() for s in g.unpack_state(result.mid_prev_state)]
        mid_hidden = [h.detach() for h in g.unpack_nodes(result.mid_hidden)]
        for d, buf in enumerate(self.buffers):
            b = self.sub_batch
            n_imag = int(round(self.config.imagined_fraction * b))
            finite = (torch.isfinite(mid[d]).all(1) & torch.isfinite(mid_hidden[d]).flatten(1).all(1)
                      & torch.isfinite(mid_prev[d]).all(1))
            candidates = torch.nonzero(finite).squeeze(1)
            order = torch.randperm(candidates.numel(), generator=self.generator).to(candidates.device)
            candidates = candidates[order][:n_imag]
            fresh = self._fresh(d, b - candidates.numel())
            self.buffers[d] = _Buffer(torch.cat([fresh.states, mid[d][candidates]]),
                                      torch.cat([fresh.prev, mid_prev[d][candidates]]),
                                      torch.cat([fresh.hidden, mid_hidden[d][candidates]]),
                                      torch.cat([fresh.env, buf.env[candidates]]))

    # --- rollouts -----------------------------------------------------------------------------------------
    def _rollout(self, graph, buffers, deterministic: bool, noise) -> RolloutResult:
        state, prev, hidden, env = self._pack(graph, buffers)
        hm_fn = route_heightmaps(self.heightmap_fns, env)
        return rollout(self.model, self.policy, graph, hm_fn, state, hidden, self.config.horizon,
                       prev_state=prev, noise_std=noise, deterministic=deterministic, generator=self.generator,
                       reward_config=self.reward_config, detach_heightmap_pose=self.config.detach_heightmap_pose)

    def validate(self) -> float:
        """Validation reward: mean over designs of the mean summed reward, deterministic, no noise."""
        was_training = self.policy.training
        self.policy.eval()
        try:
            with torch.no_grad(), frozen(self.model):
                res = self._rollout(self.val_graph, self.val_buffers, deterministic=True, noise=0.0)
                return float(self.val_graph.design_mean(res.returns()).mean())
        finally:
            self.policy.train(was_training)

    # --- checkpoints and the adaptive learning rate --------------------------------------------------------
    def _save_checkpoint(self, reward: float) -> None:
        self._checkpoint = ({k: v.detach().clone() for k, v in self.policy.state_dict().items()},
                            copy.deepcopy(self.optimizer.state_dict()))
        self.checkpoint_reward = reward if math.isfinite(reward) else -math.inf

    def _revert(self, reason: str) -> None:
        assert self._checkpoint is not None
        params, opt_state = self._checkpoint
        self.policy.load_state_dict(params)
        self.optimizer.load_state_dict(copy.deepcopy(opt_state))
        self.lr = max(self.config.min_lr, self.lr * self.config.lr_decay)
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr
        self.events.append({"step": self.steps, "event": "revert", "reason": reason, "lr": self.lr})

    def validate_and_adapt(self) -> bool:
        """Compare the validation reward with the checkpoint: revert + lower lr (True) or checkpoint (False)."""
        reward = self.validate()
        if self._checkpoint is None:
            self._save_checkpoint(reward)
            self.events.append({"step": self.steps, "event": "checkpoint", "validation": reward})
            return False
        if not math.isfinite(reward) or reward < self.checkpoint_reward - self.config.validation_tolerance:
            self.reverts += 1
            self._revert(f"validation reward {reward:.4g} < checkpoint {self.checkpoint_reward:.4g}")
            log.info("policy optimisation: reverted at step %d (validation %.4g < %.4g), lr -> %.3g",
                     self.steps, reward, self.checkpoint_reward, self.lr)
            return True
        self._save_checkpoint(reward)
        self.events.append({"step": self.steps, "event": "checkpoint", "validation": reward})
        return False

    def _nonfinite(self, what: str) -> None:
        self.nonfinite += 1
        self._consecutive_nonfinite += 1
        self.optimizer.zero_grad(set_to_none=True)
        log.warning("policy optimisation: non-finite %s at step %d; reverting to the last checkpoint",
                    what, self.steps)
        self._revert(f"non-finite {what}")
        self.buffers = [self._fresh(i, self.sub_batch) for i in range(len(self.starts))]
        if self._consecutive_nonfinite >= self.config.max_nonfinite:
            raise NonFiniteLossError(
                f"policy optimisation: non-finite {what} in {self._consecutive_nonfinite} consecutive steps "
                f"(step {self.steps}, lr {self.lr:.3g}); check the model's predictions on the start states "
                "or lower the learning rate / horizon")

    # --- the step -----------------------------------------------------------------------------------------
    def step(self) -> dict:
        """One gradient step; returns its statistics (also appended to ``history``)."""
        if self._checkpoint is None:
            self.validate_and_adapt()
        t0 = time.perf_counter()
        cfg = self.config
        self.policy.train()
        with frozen(self.model):
            res = self._rollout(self.graph, self.buffers, deterministic=False, noise=self.noise)
        per_design = self.graph.design_mean(res.returns())
        reward = per_design.mean()
        entropy = res.entropies.mean()
        loss = -per_design.mean() - cfg.entropy_coef * entropy
        stats = {"step": self.steps, "loss": loss.item(), "reward": reward.item(),
                 "design_rewards": per_design.tolist(), "entropy": entropy.item(), "lr": self.lr,
                 "terms": {k: float(v) for k, v in res.terms.items()}, "skipped": False, "reverted": False}
        if not torch.isfinite(loss):
            self._nonfinite("loss")
            stats["skipped"] = True
        else:
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            params = [p for p in self.policy.parameters() if p.grad is not None]
            grad_norm = torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            stats["grad_norm"] = float(grad_norm)
            if not torch.isfinite(grad_norm):
                self._nonfinite("gradient")
                stats["skipped"] = True
            else:
                self.optimizer.step()
                self._consecutive_nonfinite = 0
                self._refill(res)
        self.steps += 1
        if self.steps % cfg.validate_every == 0:
            stats["reverted"] = self.validate_and_adapt()
            stats["validation"] = self.checkpoint_reward
        stats["seconds"] = time.perf_counter() - t0
        self.history.append(stats)
        return stats

    def run(self, steps: int, callback: Callable[[dict], None] | None = None) -> list[dict]:
        """``steps`` steps, then a final validation check; returns their statistics."""
        out = []
        for _ in range(steps):
            stats = self.step()
            if callback is not None:
                callback(stats)
            out.append(stats)
        if self.steps % self.config.validate_every != 0:
            self.validate_and_adapt()
        return out

    def summary(self) -> dict:
        return {"steps": self.steps, "reverts": self.reverts, "nonfinite": self.nonfinite, "lr": self.lr,
                "validation": self.checkpoint_reward}
