"""Training and judging the torque estimator (``modbot train-torque``, ``modbot torque-report``).

Data: episodes of a policy file's own policy in simulation (the evaluation protocol's perturbed starts), with the
joint torques the simulator records each control step. Training: the estimator runs over whole episodes (its GRU
state carried, backpropagation through time), loss the mean squared error in fractions of peak torque. The result
is stored in a copy of the policy file under ``torque_estimator``. The report compares it on held-out episodes
(other seeds) with two references: zero torque, and the stance's gravity torques (the torques the simulator needs
to hold the design still in its standing pose on flat ground: what a static model of the robot would feed forward).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.design.design import Design
from modbot.learn.graph import LIMB_TYPES, compile_batch, compile_design
from modbot.learn.policy import observe
from modbot.learn.policy_file import CheckpointError, atomic_save, check_design, load_policy_file
from modbot.learn.torque import TorqueConfig, TorqueEstimator, peak_torques
from modbot.sim.rollout import Trajectory


@dataclass
class Sequences:
    """One design's episodes as padded tensors ``(B, T, ...)``; ``mask`` (B, T) marks the real steps."""

    design: str
    seen_states: torch.Tensor  # the state the policy saw at each step (one-step latency)
    seen_heightmaps: torch.Tensor
    actions: torch.Tensor
    torques: torch.Tensor  # N·m
    mask: torch.Tensor


def collect(checkpoint: str | Path, designs: list[Design], terrains: list[str], heights_cm: list[float],
            episodes: int, steps: int, seed: int, workers: int | None = None, progress: bool = True
            ) -> dict[str, list[Trajectory]]:
    jobs = [EpisodeJob(design=d.to_string(), terrain=t, height_cm=h, controller=str(checkpoint),
                       seed=seed * 1000 + k, steps=steps, terrain_seed=seed)
            for d in designs for t in terrains for h in heights_cm for k in range(episodes)]
    runs = run_jobs(jobs, workers=workers, progress=progress, desc="torque episodes")
    out: dict[str, list[Trajectory]] = {}
    for job, run in zip(jobs, runs):
        out.setdefault(job.design, []).append(run)
    return out


def sequences(design: str, runs: list[Trajectory]) -> Sequences:
    T = max(r.steps for r in runs)
    B, S, A = len(runs), runs[0].states.shape[1], runs[0].actions.shape[1]
    states, hms = torch.zeros(B, T, S), torch.zeros(B, T, 21, 21)
    actions, torques, mask = torch.zeros(B, T, A), torch.zeros(B, T, A), torch.zeros(B, T)
    for b, r in enumerate(runs):
        n = r.steps
        seen = np.concatenate([r.states[:1], r.states[:n - 1]])  # step t acts on the reading of step t-1
        seen_hm = np.concatenate([r.heightmaps[:1], r.heightmaps[:n - 1]])
        states[b, :n], hms[b, :n] = torch.from_numpy(seen).float(), torch.from_numpy(seen_hm).float()
        actions[b, :n], torques[b, :n] = torch.from_numpy(r.actions).float(), torch.from_numpy(r.torques).float()
        mask[b, :n] = 1.0
    return Sequences(design, states, hms, actions, torques, mask)


def unroll(est: TorqueEstimator, data: list[Sequences], start: int = 0, stop: int | None = None,
           hidden=None) -> tuple[list[torch.Tensor], torch.Tensor, dict]:
    """Estimates over steps ``start:stop`` of every episode of every design -> (per design ``(B, steps, A)`` N·m,
    mean squared error in fractions of peak torque over the real steps, the hidden state after ``stop``)."""
    graph = compile_batch([d.design for d in data], [d.actions.shape[0] for d in data])
    stop = max(d.actions.shape[1] for d in data) if stop is None else stop
    per_step, loss, count = [], 0.0, 0.0
    peaks = [torch.tensor([v for n in compile_design(d.design).design.modules for v in peak_torques(n.type)])
             for d in data]
    for t in range(start, stop):
        obs = observe(graph, graph.pack_state([d.seen_states[:, t] for d in data]),
                      torch.cat([d.seen_heightmaps[:, t] for d in data]))
        action = graph.pack_action([d.actions[:, t] for d in data])
        fraction, hidden = est(graph, obs.nodes, obs.heightmap, action, hidden)
        flat = graph.unpack_action(fraction)
        per_step.append([f * p for f, p in zip(flat, peaks)])
        for f, d, p in zip(flat, data, peaks):
            err = ((f - d.torques[:, t] / p) ** 2).mean(-1) * d.mask[:, t]
            loss = loss + err.sum()
            count += float(d.mask[:, t].sum())
    estimates = [torch.stack([s[i] for s in per_step], 1) for i in range(len(data))]
    return estimates, loss / max(count, 1.0), hidden


def fit(data: list[Sequences], epochs: int, window: int = 20, lr: float = 1e-2, seed: int = 0,
        log=print) -> TorqueEstimator:
    """Truncated backpropagation through time: each epoch walks the episodes in windows of ``window`` steps,
    one Adam step per window, the GRU state carried across windows (detached)."""
    torch.manual_seed(seed)
    est = TorqueEstimator(TorqueConfig())
    opt = torch.optim.Adam(est.parameters(), lr=lr)
    T = max(d.actions.shape[1] for d in data)
    for epoch in range(epochs):
        hidden, total = None, []
        for start in range(0, T, window):
            _, loss, hidden = unroll(est, data, start, min(start + window, T), hidden)
            hidden = {k: v.detach() for k, v in hidden.items()}
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(est.parameters(), 1.0)
            opt.step()
            total.append(loss.item())
        if log and (epoch % 5 == 0 or epoch == epochs - 1):
            log(f"epoch {epoch:>4d}: mse {np.mean(total):.5f} (fraction of peak torque, squared)")
    return est.eval()


def stance_torques(design: Design) -> np.ndarray:
    """The torques that hold ``design`` still in its standing pose on flat ground (mean over 0.5 s), N·m."""
    from modbot.sim.config import SimConfig
    from modbot.sim.simulator import Simulator
    from modbot.terrain import make_terrain

    sim = Simulator(design, make_terrain("flat", 0.0), SimConfig())
    try:
        sim.reset(seed=0, perturb=False)
        readings = []
        for _ in range(12):
            sim.step(np.zeros(design.num_joints))
            readings.append(sim.torques.copy())
        return np.mean(readings[6:], axis=0)
    finally:
        sim.close()


def train_torque(checkpoint: str | Path, output: str | Path, designs: list[Design], terrains: list[str],
                 heights_cm: list[float], episodes: int, steps: int, epochs: int, seed: int = 0,
                 workers: int | None = None, progress: bool = True) -> dict:
    checkpoint, output = Path(checkpoint), Path(output)
    data = load_policy_file(checkpoint)
    for d in designs:
        check_design(data, d, checkpoint)
    runs = collect(checkpoint, designs, terrains, heights_cm, episodes, steps, seed, workers, progress)
    seqs = [sequences(d, r) for d, r in runs.items()]
    est = fit(seqs, epochs, seed=seed, log=print if progress else None)
    data["torque_estimator"] = est.to_checkpoint() | {
        "trained_on": {"designs": [d.to_string() for d in designs], "terrains": list(terrains),
                       "heights_cm": list(heights_cm), "episodes": episodes, "steps": steps, "epochs": epochs,
                       "seed": seed}}
    atomic_save(data, output)
    return data["torque_estimator"]["trained_on"]


def load_estimator(checkpoint: str | Path) -> TorqueEstimator:
    data = load_policy_file(Path(checkpoint))
    if "torque_estimator" not in data:
        raise CheckpointError(f"checkpoint {checkpoint}: no torque estimator (train one with modbot train-torque)")
    return TorqueEstimator.from_checkpoint(data["torque_estimator"]).eval()


def torque_report(checkpoint: str | Path, designs: list[Design], terrains: list[str], heights_cm: list[float],
                  episodes: int, steps: int, seed: int, workers: int | None = None, progress: bool = True) -> dict:
    """Held-out error per design and module type, of the estimator and the two references, N·m and relative to
    the joints' peak torque (RMSE / peak, mean over the type's joints)."""
    est = load_estimator(checkpoint)
    data = load_policy_file(Path(checkpoint))
    for d in designs:
        check_design(data, d, Path(checkpoint))
    runs = collect(checkpoint, designs, terrains, heights_cm, episodes, steps, seed, workers, progress)
    seqs = [sequences(d, r) for d, r in runs.items()]
    with torch.no_grad():
        estimates, _, _ = unroll(est, seqs)
    rows = []
    for s, e in zip(seqs, estimates):
        design = Design.from_string(s.design)
        g = compile_design(design)
        m = s.mask.bool()
        truth, guess = s.torques[m].numpy(), e[m].numpy()
        refs = {"estimator": guess, "zero": np.zeros_like(truth),
                "stance_gravity": np.broadcast_to(stance_torques(design), truth.shape)}
        for t in LIMB_TYPES:
            cols = g.action_index[t].reshape(-1).numpy()
            if cols.size == 0:
                continue
            peak = np.tile(peak_torques(t), g.count(t))
            row = {"design": s.design, "module": t, "joints": int(cols.size), "steps": int(m.sum()),
                   "peak_torque_nm": peak_torques(t)}
            for name, value in refs.items():
                err = value[:, cols] - truth[:, cols]
                rmse = np.sqrt((err ** 2).mean(0))
                row[name] = {"mae_nm": round(float(np.abs(err).mean()), 4), "rmse_nm": round(float(rmse.mean()), 4),
                             "rmse_over_peak": round(float((rmse / peak).mean()), 4)}
            rows.append(row)
    return {"checkpoint": str(checkpoint), "terrains": terrains, "heights_cm": heights_cm, "episodes": episodes,
            "steps": steps, "seed": seed, "rows": rows}


def format_report(report: dict) -> str:
    header = f"{'design':<8} {'module':<6} " + " ".join(f"{n + ' RMSE N·m (/peak)':>30}" for n in
                                                       ("estimator", "zero", "stance_gravity"))
    lines = [header, "-" * len(header)]
    for r in report["rows"]:
        cells = " ".join(f"{r[n]['rmse_nm']:>20.3f} ({r[n]['rmse_over_peak']:.3f})"
                         for n in ("estimator", "zero", "stance_gravity"))
        lines.append(f"{r['design']:<8} {r['module']:<6} {cells}")
    return "\n".join(lines)


class TorqueStepper:
    """The estimator one control step at a time, for a running robot (the studio): ``step(state, heightmap,
    action)`` with the state and heightmap the controller was handed this step and the action it returned ->
    the estimated torque of each joint over the coming control period, N·m, in design action order. The
    estimator sees the reading one step late, as in training (``sequences``)."""

    def __init__(self, estimator: TorqueEstimator, design: Design):
        self.est, self.design = estimator, design
        self.graph = compile_batch([design], [1])
        self.peak = torch.tensor([v for n in compile_design(design).design.modules for v in peak_torques(n.type)])
        self.reset()

    @classmethod
    def from_checkpoint(cls, checkpoint: str | Path, design: Design) -> TorqueStepper | None:
        """None when the policy file has no torque estimator."""
        data = load_policy_file(Path(checkpoint))
        if "torque_estimator" not in data:
            return None
        return cls(TorqueEstimator.from_checkpoint(data["torque_estimator"]).eval(), design)

    def reset(self) -> None:
        self.hidden = None
        self._seen: tuple[np.ndarray, np.ndarray] | None = None

    def step(self, state: np.ndarray, heightmap: np.ndarray, action: np.ndarray) -> np.ndarray:
        seen = self._seen if self._seen is not None else (state, heightmap)
        self._seen = (np.asarray(state), np.asarray(heightmap))
        g = self.graph
        with torch.no_grad():
            obs = observe(g, g.pack_state([torch.as_tensor(seen[0], dtype=torch.float32)[None]]),
                          torch.as_tensor(seen[1], dtype=torch.float32)[None])
            act = g.pack_action([torch.as_tensor(np.clip(action, -1, 1), dtype=torch.float32)[None]])
            fraction, self.hidden = self.est(g, obs.nodes, obs.heightmap, act, self.hidden)
            return (g.unpack_action(fraction)[0][0] * self.peak).numpy().astype(float)
