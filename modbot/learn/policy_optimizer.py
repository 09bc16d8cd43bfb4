"""The policy-optimisation phase of Algorithm 1: BPTT through the frozen model, with a start-state buffer.

One :meth:`PolicyOptimizer.step`:
1. take the whole buffer (``batch_size`` start states + policy hidden vectors, split evenly over the designs);
2. roll the policy through the model for ``horizon`` steps (``model_rollout.rollout``: sampled actions,
   observation noise, one-step latency, heightmaps at the predicted poses; with ``action_gain_spread``, each
   module's commands reach the model weakened by a gain of its own, and with ``yaw_drift_spread`` each imagined
   body turns at a rate of its own that its gyro reads: one-sided pulls to steer against; with
   ``port_swap_fraction``, some samples' policy sees its design with a leg and a wheel trading ports,
   ``modbot.learn.port_swap``, so that it meets left-right asymmetric compositions);
3. loss = -(mean over designs of the mean summed reward) - entropy_coef · mean entropy; Adam step with gradient
   norm clipping. The mean over designs is eq. 2 of the paper; :meth:`PolicyOptimizer.set_design_weights` can
   weigh some designs more (the trainer uses it for designs that lag behind in simulation). A NaN/inf loss or
   gradient never reaches the parameters: the policy is reverted to the last checkpoint, the learning rate
   lowered, the buffer refreshed, and the event logged (too many in a row raise
   :class:`~modbot.learn.errors.NonFiniteLossError`);
4. refill the buffer: a ``imagined_fraction`` share gets mid-rollout (step T/2) states, their previous states and
   hidden vectors from randomly chosen rollouts (truncated BPTT: those robots keep walking in imagination), the
   rest fresh simulation start states with zero hidden vectors.

Adaptive learning rate: a validation reward (deterministic policy, no noise, ``validation_multiplier`` × the batch
of fixed simulation start states; through a :class:`~modbot.learn.ensemble.DynamicsEnsemble`, the same member
draws every time) is computed before the first step and every ``validate_every`` steps. If it drops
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
from pydantic import BaseModel, ConfigDict, Field
from torch import Tensor, nn

from modbot.design.design import Design
from modbot.learn.errors import NonFiniteLossError
from modbot.learn.graph import LIMB_TYPES, GraphBatch, compile_batch, compile_design
from modbot.learn.model_rollout import DynamicsLike, HeightmapFn, RolloutResult, rollout, route_heightmaps
from modbot.learn.policy import ModularPolicy, NoiseLike
from modbot.learn.port_swap import swap_leg_and_wheel_ports
from modbot.learn.reward import RewardConfig
from modbot.sim.layout import CONTROL_DT

log = logging.getLogger(__name__)


class PolicyOptConfig(BaseModel):
    """Settings of the policy-optimisation phase."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    batch_size: int = Field(256, ge=1, description="start states per step, all designs together (split evenly)")
    horizon: int = Field(20, ge=1, description="rollout length T, control steps")
    lr: float = Field(1e-3, gt=0, description="initial Adam learning rate")
    lr_decay: float = Field(0.5, gt=0, lt=1, description="learning-rate factor applied at each revert")
    min_lr: float = Field(1e-6, gt=0, description="the learning rate is never lowered below this")
    grad_clip: float = Field(1.0, gt=0, description="max global gradient norm")
    entropy_coef: float = Field(1e-3, ge=0, description="weight of the entropy bonus, reward units per nat")
    imagined_fraction: float = Field(0.5, ge=0, le=1, description="share of the buffer refilled from imagination")
    validate_every: int = Field(20, ge=1, description="steps between validation checks")
    validation_multiplier: int = Field(10, ge=1, description="validation set size, in batches")
    validation_tolerance: float = Field(0.0, ge=0, description="allowed validation-reward drop before a revert")
    obs_noise: float = Field(0.0, ge=0, description="std of observation noise in training rollouts (rad, rad/s, m)")
    detach_heightmap_pose: bool = Field(False, description="no gradient through the heightmap lookup's pose (faster)")
    action_gain_spread: float = Field(0.0, ge=0, lt=1, description="training rollouts scale each module's "
                                      "commands by its own gain, uniform in [1 - spread, 1] and fixed over the "
                                      "rollout, so left-right symmetric designs also meet the one-sided pull that "
                                      "asymmetric ones have (0: off; validation rollouts never)")
    yaw_drift_spread: float = Field(0.0, ge=0, description="training rollouts turn each imagined body at its own "
                                    "rate, uniform in ± this, rad/s, fixed over the rollout, on top of the model's "
                                    "prediction, and its gyro reads that rate, so the policy learns to steer "
                                    "against the pull an asymmetric design has (0: off; validation rollouts never)")
    port_swap_fraction: float = Field(0.0, ge=0, le=1, description="share of each training rollout's samples "
                                      "whose policy sees its design with one leg and one wheel trading ports, "
                                      "drawn per rollout; the model and the reward keep the true design (0: off; "
                                      "validation rollouts never)")
    max_nonfinite: int = Field(5, ge=1, description="consecutive NaN/inf steps tolerated before raising")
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
                 reward_config: RewardConfig | None = None, noise: float | NoiseLike | None = None,
                 control_dt: float = CONTROL_DT):
        self.policy, self.model = policy, model
        self.config = cfg = config or PolicyOptConfig()
        self.reward_config = reward_config or RewardConfig()
        self.noise = cfg.obs_noise if noise is None else noise
        self.control_dt = control_dt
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
        self.design_weights = torch.ones(len(self.starts), device=self.device)

    def set_design_weights(self, weights: Sequence[float]) -> None:
        """Weights of the designs (in ``starts`` order) in the loss and the validation reward; scaled to mean 1 so
        the learning rate keeps its meaning. Call before the first step: the validation checkpoint uses them."""
        w = torch.as_tensor(list(weights), dtype=torch.float32, device=self.device)
        if w.shape != (len(self.starts),):
            raise ValueError(f"design weights: expected {len(self.starts)} (one per design), got {w.numel()}")
        if not torch.isfinite(w).all() or (w <= 0).any():
            raise ValueError(f"design weights must be finite and > 0, got {w.tolist()}")
        self.design_weights = w / w.mean()

    def _design_average(self, per_design: Tensor) -> Tensor:
        return (self.design_weights * per_design).mean()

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
    def _rollout(self, graph, buffers, deterministic: bool, noise, action_gain=None,
                 yaw_drift=None, policy_graph=None) -> RolloutResult:
        state, prev, hidden, env = self._pack(graph, buffers)
        hm_fn = route_heightmaps(self.heightmap_fns, env)
        return rollout(self.model, self.policy, graph, hm_fn, state, hidden, self.config.horizon,
                       prev_state=prev, noise_std=noise, deterministic=deterministic, generator=self.generator,
                       reward_config=self.reward_config, detach_heightmap_pose=self.config.detach_heightmap_pose,
                       action_gain=action_gain, yaw_drift=yaw_drift, policy_graph=policy_graph,
                       control_dt=self.control_dt)

    def _action_gains(self, graph) -> dict[str, Tensor] | None:
        """One gain per limb of every sample for one training rollout (``action_gain_spread``)."""
        spread = self.config.action_gain_spread
        if not spread:
            return None
        return {t: 1.0 - spread * torch.rand((graph.rows[t], 1), generator=self.generator).to(self.device)
                for t in LIMB_TYPES if graph.present(t)}

    def _yaw_drifts(self, graph) -> Tensor | None:
        """One turn rate per sample for one training rollout (``yaw_drift_spread``), rad/s."""
        spread = self.config.yaw_drift_spread
        if not spread:
            return None
        return spread * (2 * torch.rand(graph.batch_size, generator=self.generator) - 1).to(self.device)

    def _policy_view(self, graph) -> GraphBatch | None:
        """The graph the policy sees in one training rollout (``port_swap_fraction``); None: the true one."""
        fraction = self.config.port_swap_fraction
        if not fraction:
            return None
        return swap_leg_and_wheel_ports(graph, fraction, self.generator)

    def validate(self) -> float:
        """Validation reward: (weighted) mean over designs of the mean summed reward, deterministic, no noise."""
        was_training = self.policy.training
        self.policy.eval()
        try:
            fixed = getattr(self.model, "fixed_draws", contextlib.nullcontext)  # an ensemble: same members each time
            with torch.no_grad(), frozen(self.model), fixed():
                res = self._rollout(self.val_graph, self.val_buffers, deterministic=True, noise=0.0)
                return float(self._design_average(self.val_graph.design_mean(res.returns())))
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
            res = self._rollout(self.graph, self.buffers, deterministic=False, noise=self.noise,
                                action_gain=self._action_gains(self.graph), yaw_drift=self._yaw_drifts(self.graph),
                                policy_graph=self._policy_view(self.graph))
        per_design = self.graph.design_mean(res.returns())
        reward = per_design.mean()
        entropy = res.entropies.mean()
        loss = -self._design_average(per_design) - cfg.entropy_coef * entropy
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
