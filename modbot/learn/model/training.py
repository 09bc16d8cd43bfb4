"""Supervised training of the dynamics model on trajectory datasets (the model-learning phase of Algorithm 1).

Each step draws, for every design, ``batch_size / num_designs`` transitions from the training trajectories and
minimises the one-step loss: the error of the predicted change from the true state to the next, normalised like
the targets, with the recorded heightmaps (a multi-step loss through the model's own predictions was measured and
not kept). Errors are the model's weighted mean squared error of normalised state changes
(``ModularDynamics.weighted_error``, as in ``ModularDynamics.loss``). A held-out share of whole trajectories per
design gives the validation loss; the best-validation parameters are kept (``keep_best``). A NaN/inf loss raises
:class:`~modbot.learn.errors.NonFiniteLossError`.

``mirror_data`` adds the left-right mirror image of every trajectory (``modbot.learn.mirror``) after the split,
to the training and to the validation part alike, so no held-out trajectory has its twin among the training ones.

The split and the mirror images refer to the given datasets' trajectories by index, and each
dataset is mirrored once: with ``mirror_data`` a fit holds the data set twice (its own and the mirror image), not
three times (a 50-iteration ``paper`` run gathers 3 GB of data).
"""

from __future__ import annotations

import copy
import math
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from pydantic import ConfigDict, Field
from torch import Tensor

from modbot.learn.model.data import TrajectoryData
from modbot.learn.model.dynamics import ModularDynamics, state_delta
from modbot.learn.errors import NonFiniteLossError
from modbot.learn.graph import compile_batch
from modbot.learn.mirror import mirror_design, mirror_flat, mirror_heightmap
from modbot.retired import RetiringModel


class ModelTrainConfig(RetiringModel):
    """Settings of supervised model learning."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    RETIRED = {"recent_share": 0.0, "recent_transitions": 6000, "stable_split": False, "multistep_horizon": 1,
               "multistep_weight": 1.0}
    SECTION = "model."

    steps: int = Field(1000, ge=0, description="gradient steps per fit() call: every iteration fits on all data so "
                                               "far, from the last model")
    batch_size: int = Field(512, ge=1, description="transitions per step, all designs together (split evenly, so that "
                                                   "no design dominates)")
    lr: float = Field(1e-3, gt=0, description="Adam learning rate")
    weight_decay: float = Field(0.0, ge=0, description="Adam (L2) weight decay: a regulariser for models fitted on "
                                                       "little data (0 in every preset)")
    grad_clip: float = Field(10.0, ge=0, description="max global gradient norm (0 = no clipping): one batch of "
                                                     "tumbling episodes cannot wreck the model")
    val_fraction: float = Field(0.1, ge=0, lt=1, description="share of each design's trajectories held out: the "
                                                             "validation loss keep_best and the run log read")
    eval_every: int = Field(100, ge=1, description="steps between validation losses")
    max_val_windows: int = Field(2048, ge=1, description="validation transitions per design (a fixed random set): "
                                                         "bounds the cost of each validation")
    keep_best: bool = Field(True, description="end with the parameters of the best validation loss: a fit can "
                                              "overshoot, and the policy is optimised through what is kept")
    refit_normalizers: bool = Field(True, description="fit the model's normalisers on the training data first: the "
                                                      "data's scale changes as the robots reach new terrain")
    seed: int = Field(0, description="seed of the split and the minibatch sampling")
    mirror_data: bool = Field(False, description="also train on each trajectory's left-right mirror image: twice the "
                                                 "data, since the physics commute with the reflection (paper preset: "
                                                 "on)")


def mirror_trajectories(data: TrajectoryData) -> TrajectoryData:
    """The mirror image of recorded trajectories: a valid data set of the twin design (the same one when the
    design is left-right symmetric), since the simulator's physics commute with the reflection."""
    return TrajectoryData(mirror_design(data.design), mirror_flat(data.design, data.states),
                          mirror_flat(data.design, data.actions, "action"), mirror_heightmap(data.heightmaps))


@dataclass(frozen=True)
class _Trajectories:
    """Some trajectories of one dataset, by index, so that splitting and mirroring copy no data."""

    data: TrajectoryData
    index: Tensor
    """(n,) rows of ``data``'s trajectories, in the order the windows number them"""

    @property
    def transitions(self) -> int:
        return self.index.numel() * self.data.horizon


class _Windows:
    """All length-H windows of one design's trajectories: a table of (part, trajectory, start)."""

    def __init__(self, parts: list[_Trajectories], horizon: int):
        self.parts = [p for p in parts if p.data.horizon >= horizon]
        self.horizon = horizon
        rows = []
        for pi, p in enumerate(self.parts):
            n, starts = p.index.numel(), p.data.horizon - horizon + 1
            traj = torch.arange(n).repeat_interleave(starts)
            start = torch.arange(starts).repeat(n)
            rows.append(torch.stack([torch.full_like(traj, pi), traj, start], 1))
        self.table = torch.cat(rows) if rows else torch.zeros((0, 3), dtype=torch.long)

    def __len__(self) -> int:
        return self.table.shape[0]

    def gather(self, rows: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """-> states (b, H+1, S), actions (b, H, A), heightmaps (b, H+1, 21, 21)."""
        sel = self.table[rows]
        offs = torch.arange(self.horizon + 1)
        s_parts, a_parts, h_parts, order = [], [], [], []
        for pi in sel[:, 0].unique().tolist():
            m = torch.nonzero(sel[:, 0] == pi).squeeze(1)
            p = self.parts[pi]
            traj = p.index[sel[m, 1]].unsqueeze(1)
            t = sel[m, 2].unsqueeze(1) + offs
            s_parts.append(p.data.states[traj, t])
            a_parts.append(p.data.actions[traj, t[:, :-1]])
            h_parts.append(p.data.heightmaps[traj, t])
            order.append(m)
        inv = torch.argsort(torch.cat(order))
        return torch.cat(s_parts)[inv], torch.cat(a_parts)[inv], torch.cat(h_parts)[inv]


def _group(datasets: Sequence[TrajectoryData]) -> dict[str, list[TrajectoryData]]:
    out: dict[str, list[TrajectoryData]] = defaultdict(list)
    for d in datasets:
        out[d.design.to_string()].append(d)
    return dict(out)


def _with_mirror_images(groups: dict[str, list[_Trajectories]], twins: dict[int, TrajectoryData]
                        ) -> dict[str, list[_Trajectories]]:
    """``groups`` plus each part's mirror image, the same rows of its dataset's twin (``twins`` by ``id``)."""
    out = {d: list(parts) for d, parts in groups.items()}
    for parts in groups.values():
        for p in parts:
            twin = twins[id(p.data)]
            out.setdefault(twin.design.to_string(), []).append(_Trajectories(twin, p.index))
    return out


class ModelTrainer:
    """Fits a :class:`ModularDynamics` to trajectories; see the module docstring."""

    def __init__(self, model: ModularDynamics, config: ModelTrainConfig | None = None):
        self.model = model
        self.config = config or ModelTrainConfig()
        self.optimizer = torch.optim.Adam(model.parameters(), lr=self.config.lr,
                                          weight_decay=self.config.weight_decay, foreach=True)
        self.generator = torch.Generator().manual_seed(self.config.seed)
        self.total_steps = 0

    def state_dict(self) -> dict:
        """What the next ``fit`` depends on besides the model: Adam's moments and the minibatch generator."""
        return {"optimizer": self.optimizer.state_dict(), "generator": self.generator.get_state(),
                "total_steps": self.total_steps}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.total_steps = int(state["total_steps"])

    # --- losses -------------------------------------------------------------------------------------------
    def window_loss(self, designs: Sequence[str], batches: Sequence[tuple[Tensor, Tensor, Tensor]]) -> Tensor:
        """One-step loss of per-design transitions ``[(states (b,2,S), actions (b,1,A), heightmaps (b,2,21,21))]``."""
        model = self.model
        device = next(model.parameters()).device
        batches = [tuple(x.to(device) for x in b) for b in batches]
        sizes = [s.shape[0] for s, _, _ in batches]
        g = compile_batch(designs, sizes, device=device)
        state = g.pack_state([x[:, 0] for x, _, _ in batches])
        act = g.pack_action([u[:, 0] for _, u, _ in batches])
        true_next = g.pack_state([x[:, 1] for x, _, _ in batches])
        heightmap = torch.cat([h[:, 0] for _, _, h in batches])
        pred = model(g, state, act, heightmap)
        return model.weighted_error(g, pred, model.output_norm.normalize(state_delta(state, true_next)))

    # --- fitting ------------------------------------------------------------------------------------------
    def _fit_normalizers(self, train: dict[str, list[_Trajectories]]) -> None:
        designs = list(train)
        states, nexts, actions = [], [], []
        for d in designs:
            picked = [(p.data.states[p.index], p.data.actions[p.index]) for p in train[d]]
            states.append(torch.cat([s[:, :-1].reshape(-1, s.shape[-1]) for s, _ in picked]))
            nexts.append(torch.cat([s[:, 1:].reshape(-1, s.shape[-1]) for s, _ in picked]))
            actions.append(torch.cat([a.reshape(-1, a.shape[-1]) for _, a in picked]))
        device = next(self.model.parameters()).device
        states, nexts, actions = ([x.to(device) for x in xs] for xs in (states, nexts, actions))
        g = compile_batch(designs, [s.shape[0] for s in states], device=device)
        self.model.fit_normalizers(g.pack_state(states), g.pack_action(actions), g.pack_state(nexts))

    @torch.no_grad()
    def evaluate(self, designs: Sequence[str], windows: Sequence[_Windows], rows: Sequence[Tensor]) -> float:
        was = self.model.training
        self.model.eval()
        try:
            return float(self.window_loss(designs, [w.gather(r) for w, r in zip(windows, rows)]))
        finally:
            self.model.train(was)

    def split(self, groups: dict[str, list[TrajectoryData]]
              ) -> tuple[dict[str, list[_Trajectories]], dict[str, list[_Trajectories]]]:
        """Each design's datasets (in the order given) cut by whole trajectories into training and held-out parts."""
        cfg = self.config
        train, val = {}, {}
        for d, chunks in groups.items():
            train[d], val[d] = [], []
            for c in chunks:
                fit_rows, val_rows = c.split_indices(cfg.val_fraction, self.generator)
                train[d].append(_Trajectories(c, fit_rows))
                if val_rows is not None:
                    val[d].append(_Trajectories(c, val_rows))
        return train, val

    def fit(self, datasets: Sequence[TrajectoryData], steps: int | None = None,
            callback: Callable[[dict], None] | None = None) -> dict:
        """Train; returns ``{"train_loss": [...per step], "val_loss": [(step, loss), ...], "best_val", "best_step",
        ...}``: ``val_loss[0]`` is the model as given (step 0), ``best_step`` the step of ``best_val``."""
        cfg = self.config
        steps = cfg.steps if steps is None else steps
        H = 1  # transitions per window
        groups = _group(datasets)
        if not groups:
            raise ValueError("ModelTrainer.fit: no datasets given")
        train, val = self.split(groups)
        if cfg.mirror_data:
            twins = {id(c): mirror_trajectories(c) for chunks in groups.values() for c in chunks}
            train, val = (_with_mirror_images(x, twins) for x in (train, val))
        designs = list(train)
        train_w = [_Windows(train[d], H) for d in designs]
        for d, w in zip(designs, train_w):
            if len(w) == 0:
                raise ValueError(f"ModelTrainer.fit: design {d} has no trajectory with at least {H} steps")
        val_w = [_Windows(val.get(d, []), H) for d in designs]  # a twin of a design with no held-out rows has none
        has_val = all(len(w) > 0 for w in val_w)
        val_rows = []
        if has_val:
            gen = torch.Generator().manual_seed(cfg.seed + 1)
            val_rows = [torch.randperm(len(w), generator=gen)[:cfg.max_val_windows] for w in val_w]
        # the last good weights: the model as given (the last fit's, normalisers too), or the best validated ones of
        # this fit; a NaN/inf puts them back, with Adam's moments as they were (a diverged step's are unusable)
        good_state = copy.deepcopy(self.model.state_dict())
        good_optimizer = copy.deepcopy(self.optimizer.state_dict())
        if cfg.refit_normalizers:
            self._fit_normalizers(train)
        self.model.requires_grad_(True)
        self.model.train()
        b = max(1, cfg.batch_size // len(designs))
        history: dict = {"train_loss": [], "val_loss": [], "best_val": None, "best_step": None, "seconds": 0.0}
        best_state, best_val = None, math.inf
        t0 = time.perf_counter()

        def check_val(step: int) -> None:
            nonlocal best_state, best_val
            if not has_val:
                return
            v = self.evaluate(designs, val_w, val_rows)
            history["val_loss"].append((step, v))
            if not math.isfinite(v):
                raise NonFiniteLossError(f"model training: non-finite validation loss at step {step}")
            if v < best_val:
                best_val = v
                history["best_step"] = step
                if cfg.keep_best:
                    best_state = copy.deepcopy(self.model.state_dict())

        try:
            check_val(0)
            for step in range(1, steps + 1):
                batches = [w.gather(torch.randint(len(w), (b,), generator=self.generator)) for w in train_w]
                loss = self.window_loss(designs, batches)
                if not torch.isfinite(loss):
                    raise NonFiniteLossError(
                        f"model training: non-finite loss ({loss.item()}) at step {step}; check the dataset for "
                        "NaN/inf states, actions or heightmaps, or lower the learning rate")
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.grad_clip > 0:
                    torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
                self.optimizer.step()
                self.total_steps += 1
                history["train_loss"].append(loss.item())
                if step % cfg.eval_every == 0 or step == steps:
                    check_val(step)
                if callback is not None:
                    callback({"step": step, "loss": history["train_loss"][-1]})
            if not all(torch.isfinite(p).all() for p in self.model.parameters()):
                raise NonFiniteLossError(f"model training: non-finite weights after step {steps}")
        except NonFiniteLossError as err:
            self.model.load_state_dict(best_state if best_state is not None else good_state)
            self.optimizer.load_state_dict(good_optimizer)
            self.model.eval()
            kept = "its best validated weights of this fit" if best_state is not None else "the weights it had"
            raise NonFiniteLossError(f"{err}; the model is back at {kept}") from None
        if best_state is not None:
            self.model.load_state_dict(best_state)
        history["best_val"] = best_val if has_val else None
        history["seconds"] = time.perf_counter() - t0
        self.model.eval()
        return history
