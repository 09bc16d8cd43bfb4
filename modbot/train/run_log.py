"""What a training run shows while it runs and leaves behind: progress bars with ETA, a periodic log line,
``metrics.csv`` (one row per iteration), ``policy_steps.csv`` (one row per policy step), ``events.csv`` (reverts,
NaN/inf, resumes), ``curves.png`` (redrawn every iteration) and ``progress.json`` (read by the studio)."""

from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

from tqdm import tqdm

from modbot.learn.reward import REWARD_TERMS

CURVES = [("eval_distance", "eval distance (m)"), ("imagined_reward", "imagined return (T steps)"),
          ("validation_reward", "validation return (T steps)"), ("model_val_loss", "model val loss"),
          ("curriculum_height_cm", "curriculum height (cm)"), ("lr", "policy lr"),
          ("action_std", "policy action std (× max speed)")]


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


class RunLog:
    def __init__(self, run_dir: Path, total_iterations: int, progress: bool = True):
        self.dir = Path(run_dir)
        self._total = total_iterations
        self.progress = progress
        self.rows: list[dict] = []
        self.events: list[dict] = []
        self.phase_name = "starting"
        self.iteration_now = 0
        self.started = time.time()

    # --- live progress ------------------------------------------------------------------------------------------
    def bar(self, total: int, desc: str) -> tqdm:
        return tqdm(total=total, desc=desc, disable=not self.progress, dynamic_ncols=True, leave=False)

    def _eta(self, total_iterations: int | None) -> float | None:
        if not self.rows or total_iterations is None:
            return None
        per = sum(r["seconds_total"] for r in self.rows) / len(self.rows)
        return per * max(0, total_iterations - self.rows[-1]["iteration"])

    def _progress(self, total_iterations: int | None = None, status: str = "running", **extra) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        _write_json(self.dir / "progress.json", {
            "status": status, "iteration": self.iteration_now, "iterations": total_iterations,
            "phase": self.phase_name, "eta_s": self._eta(total_iterations), "elapsed_s": time.time() - self.started,
            "history": [{"iteration": r["iteration"], "eval_distance": r["eval_distance"],
                         "imagined_reward": r["imagined_reward"],
                         "curriculum_height_cm": r["curriculum_height_cm"]} for r in self.rows],
            **extra})

    def phase(self, iteration: int, name: str) -> None:
        self.iteration_now, self.phase_name = iteration, name
        self._progress(self._total)

    # --- records --------------------------------------------------------------------------------------------------
    def policy_step(self, iteration: int, stats: dict) -> None:
        path = self.dir / "policy_steps.csv"
        terms = {f"term_{k}": v for k, v in stats.get("terms", {}).items()}
        fields = ["iteration", "step", "reward", *[k for k in stats if k.startswith("reward_")], "loss", "entropy",
                  "lr", "reverted", "skipped", "seconds", *[f"term_{k}" for k in REWARD_TERMS]]
        new = not path.exists()
        with open(path, "a", newline="") as f:
            writer = csv.DictWriter(f, fields, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow({"iteration": iteration, **stats, **terms})
        if stats.get("reverted"):
            self.event(iteration, "lr_revert",
                       f"validation reward fell: policy reverted, lr now {stats['lr_after']:.2e}")
        if stats.get("skipped"):
            self.event(iteration, "nonfinite", "NaN/inf loss or gradient: step skipped and policy reverted")

    def event(self, iteration: int, kind: str, message: str) -> None:
        self.events.append({"time": time.time(), "iteration": iteration, "kind": kind, "message": message})
        with open(self.dir / "events.csv", "a", newline="") as f:
            csv.writer(f).writerow([self.events[-1]["time"], iteration, kind, message])
        tqdm.write(f"[iteration {iteration}] {kind}: {message}")

    def iteration(self, row: dict) -> None:
        total_iterations = self._total
        self.rows.append(row)
        with open(self.dir / "metrics.csv", "w", newline="") as f:
            fields = list(dict.fromkeys(k for r in self.rows for k in r))
            writer = csv.DictWriter(f, fields)
            writer.writeheader()
            writer.writerows(self.rows)
        self.plot()
        eta = self._eta(total_iterations)
        tqdm.write(f"iteration {row['iteration']}/{total_iterations}: eval distance {row['eval_distance']:.2f} m, "
                   f"imagined reward {row['imagined_reward']:.3f}, curriculum {row['curriculum_height_cm']:g} cm, "
                   f"{row['seconds_total']:.0f} s (model {row['seconds_model']:.0f}, policy "
                   f"{row['seconds_policy']:.0f}, eval {row['seconds_eval']:.0f}, data {row['seconds_data']:.0f})"
                   + (f", ETA {eta / 60:.1f} min" if eta is not None else ""))
        self._progress(total_iterations)

    def plot(self) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        columns = math.ceil(len(CURVES) / 2)
        fig, axes = plt.subplots(2, columns, figsize=(4 * columns, 6.5))
        for ax in axes.flat[len(CURVES):]:
            ax.set_visible(False)
        its = [r["iteration"] for r in self.rows]
        for ax, (key, label) in zip(axes.flat, CURVES):
            values = [r.get(key, math.nan) for r in self.rows]
            ax.plot(its, values, marker="o")
            ax.set_title(label)
            ax.set_xlabel("iteration")
            ax.grid(alpha=0.3)
        fig.tight_layout()
        tmp = self.dir / ".curves.tmp.png"
        fig.savefig(tmp, dpi=80)
        plt.close(fig)
        os.replace(tmp, self.dir / "curves.png")

    def finish(self, final_policy: Path) -> None:
        self.phase_name = "done"
        self._progress(self._total, status="done", checkpoint=str(final_policy))

    def state_dict(self) -> dict:
        return {"rows": self.rows, "events": self.events}

    def load_state_dict(self, state: dict) -> None:
        self.rows, self.events = list(state["rows"]), list(state["events"])
