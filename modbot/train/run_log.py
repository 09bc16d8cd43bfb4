"""What a training run shows while it runs and leaves behind: progress bars with ETA, a periodic log line,
``metrics.csv`` (one row per iteration), ``policy_steps.csv`` (one row per policy step), ``events.csv`` (reverts,
NaN/inf, resumes), ``curves.png`` (redrawn every iteration) and ``progress.json`` (read by the studio)."""

from __future__ import annotations

import csv
import io
import json
import math
import time
from pathlib import Path

from tqdm import tqdm

from modbot import files
from modbot.learn.reward import REWARD_TERMS

CURVES = [("eval_distance", "eval distance (m)"), ("imagined_reward", "imagined return (T steps)"),
          ("validation_reward", "validation return (T steps)"), ("model_val_loss", "model val loss"),
          ("curriculum_height_cm", "curriculum height (cm)"), ("lr", "policy lr"),
          ("action_std", "policy action std (× max speed)")]
IMITATION_CURVES = [("eval_distance", "eval distance (m)"),
                    ("imitation_loss", "imitation loss (mean squared, last 10)"),
                    ("demonstration_distance", "demonstrations' distance (m)")]
"""A run that imitates a gait (``modbot.train.imitation``) has no model or imagined return to draw."""


RESUMED_WITH_TIME = "of work kept"
"""What a ``resumed`` event says when the run state carried the earlier processes' time (readers test for it)."""
POLICY_STEPS = "policy_steps.csv"
EVENTS = "events.csv"
METRICS = "metrics.csv"


def _write_json(path: Path, data: dict) -> None:
    files.write_text(path, json.dumps(data, indent=1))


def _read_raw(path: Path) -> str:
    """A CSV file's text with its line ends as written (csv ends rows with CRLF)."""
    with open(path, newline="", encoding="utf-8") as f:
        return f.read()


class RunLog:
    def __init__(self, run_dir: Path, total_iterations: int, progress: bool = True):
        self.dir = Path(run_dir)
        self._total = total_iterations
        self.progress = progress
        self.rows: list[dict] = []
        self.events: list[dict] = []
        self._step_rows: list[dict] = []  # this iteration's policy steps, written with its metrics row
        self.phase_name = "starting"
        self.iteration_now = 0
        self.started = time.time()
        self.elapsed_kept = True  # whether elapsed() holds all of the run's kept work (see load_state_dict)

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
            "phase": self.phase_name, "eta_s": self._eta(total_iterations), "elapsed_s": self.elapsed(),
            "history": [{"iteration": r["iteration"], "eval_distance": r["eval_distance"],
                         "imagined_reward": r["imagined_reward"],
                         "curriculum_height_cm": r["curriculum_height_cm"],
                         **({"imitation_loss": r["imitation_loss"]} if "imitation_loss" in r else {})}
                        for r in self.rows],
            **extra})

    def phase(self, iteration: int, name: str) -> None:
        self.iteration_now, self.phase_name = iteration, name
        self._progress(self._total)

    # --- records --------------------------------------------------------------------------------------------------
    def policy_step(self, iteration: int, stats: dict) -> None:
        terms = {f"term_{k}": v for k, v in stats.get("terms", {}).items()}
        self._step_rows.append({"iteration": iteration, **stats, **terms})
        if stats.get("reverted"):
            self.event(iteration, "lr_revert",
                       f"validation reward fell: policy reverted, lr now {stats['lr_after']:.2e}")
        if stats.get("skipped"):
            self.event(iteration, "nonfinite", "NaN/inf loss or gradient: step skipped and policy reverted")

    def _write_policy_steps(self) -> None:
        """``policy_steps.csv`` as it was plus this iteration's rows, replaced whole: the file only ever holds
        finished iterations (the header comes from the first row written)."""
        if not self._step_rows:
            return
        path = self.dir / POLICY_STEPS
        old = _read_raw(path) if path.exists() else ""
        first = self._step_rows[0]
        fields = ["iteration", "step", "reward", *[k for k in first if k.startswith("reward_")], "loss", "entropy",
                  "lr", "reverted", "skipped", "seconds", *[f"term_{k}" for k in REWARD_TERMS]]
        buffer = io.StringIO(newline="")
        writer = csv.DictWriter(buffer, fields, extrasaction="ignore")
        if not old:
            writer.writeheader()
        writer.writerows(self._step_rows)
        files.write_text(path, old + buffer.getvalue())
        self._step_rows = []

    def event(self, iteration: int, kind: str, message: str) -> None:
        self.events.append({"time": time.time(), "iteration": iteration, "kind": kind, "message": message})
        self._write_events()
        tqdm.write(f"[iteration {iteration}] {kind}: {message}")

    def _write_events(self) -> None:
        buffer = io.StringIO(newline="")
        writer = csv.writer(buffer)
        for e in self.events:
            writer.writerow([e["time"], e["iteration"], e["kind"], e["message"]])
        files.write_text(self.dir / EVENTS, buffer.getvalue())

    def _write_metrics(self) -> None:
        buffer = io.StringIO(newline="")
        writer = csv.DictWriter(buffer, list(dict.fromkeys(k for r in self.rows for k in r)))
        writer.writeheader()
        writer.writerows(self.rows)
        files.write_text(self.dir / METRICS, buffer.getvalue())

    def iteration(self, row: dict) -> None:
        total_iterations = self._total
        self.rows.append(row)
        self._write_policy_steps()
        self._write_metrics()
        self.plot()
        eta = self._eta(total_iterations)
        fit = (f"imitation loss {row['imitation_loss']:.4f}" if "imitation_loss" in row
               else f"imagined reward {row['imagined_reward']:.3f}")
        tqdm.write(f"iteration {row['iteration']}/{total_iterations}: eval distance {row['eval_distance']:.2f} m, "
                   f"{fit}, curriculum {row['curriculum_height_cm']:g} cm, "
                   f"{row['seconds_total']:.0f} s (model {row['seconds_model']:.0f}, policy "
                   f"{row['seconds_policy']:.0f}, eval {row['seconds_eval']:.0f}, data {row['seconds_data']:.0f})"
                   + (f", ETA {eta / 60:.1f} min" if eta is not None else ""))
        self._progress(total_iterations)

    def plot(self) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        curves = IMITATION_CURVES if self.rows and "imitation_loss" in self.rows[-1] else CURVES
        columns = math.ceil(len(curves) / 2)
        fig, axes = plt.subplots(2, columns, figsize=(4 * columns, 6.5))
        for ax in axes.flat[len(curves):]:
            ax.set_visible(False)
        its = [r["iteration"] for r in self.rows]
        for ax, (key, label) in zip(axes.flat, curves):
            values = [r.get(key, math.nan) for r in self.rows]
            ax.plot(its, values, marker="o")
            ax.set_title(label)
            ax.set_xlabel("iteration")
            ax.grid(alpha=0.3)
        fig.tight_layout()
        image = io.BytesIO()
        fig.savefig(image, format="png", dpi=80)
        plt.close(fig)
        files.write_bytes(self.dir / "curves.png", image.getvalue())

    def finish(self, final_policy: Path) -> None:
        self.phase_name = "done"
        self._progress(self._total, status="done", checkpoint=str(final_policy))

    def stopped(self, status: str, message: str) -> None:
        """``progress.json`` says the run ended without finishing (``failed``, ``stopped``), so that no reader
        waits on a run that shows "running" for ever."""
        self._progress(self._total, status=status, message=message)

    def elapsed(self) -> float:
        """Wall time of the run's kept work, s: this process's time plus, in a resumed run, the time that the
        earlier processes took to reach the saved state (the work past it, lost when they stopped, is not
        counted: it is done again here)."""
        return time.time() - self.started

    def state_dict(self) -> dict:
        return {"rows": self.rows, "events": self.events, "elapsed_s": self.elapsed()}

    def load_state_dict(self, state: dict, iteration: int) -> None:
        """The log of the last finished iteration (``iteration``): rows and events from the run state, and the
        files on disk cut back to them, so that the iteration in progress when the run stopped appears once."""
        self.rows, self.events = list(state["rows"]), list(state["events"])
        # run states written before the elapsed time was kept: this process's time alone
        self.elapsed_kept = "elapsed_s" in state
        self.started = time.time() - float(state.get("elapsed_s", 0.0))
        self._step_rows = []
        path = self.dir / POLICY_STEPS
        if path.exists():
            lines = _read_raw(path).splitlines(keepends=True)
            kept = lines[:1]
            if lines:
                width = len(next(csv.reader(lines[:1])))
                for line in lines[1:]:
                    fields = next(csv.reader([line]), [])
                    # a torn last line has too few fields (or no line end); rows past the last finished
                    # iteration are from the iteration that will now run again
                    if line.endswith("\n") and len(fields) == width and fields[0].isdigit() \
                            and int(fields[0]) <= iteration:
                        kept.append(line)
            files.write_text(path, "".join(kept))
        self._write_events()
        if self.rows:
            self._write_metrics()
