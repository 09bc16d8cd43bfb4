"""Running a sweep on Ray: every unfinished trial as one Ray task, the tripod baseline as one more, and a progress
line across trials (done / running / left, ETA) until all have ended.

A trial task asks Ray for ``workers_per_trial`` CPUs and runs its simulation on as many processes, so a cluster of C
CPUs runs C / workers_per_trial trials at once: on a 2-core machine one trial with two simulation workers, or two
trials with one each (the default: ``modbot bench sweep`` measured it the faster, since a trial's policy
optimisation runs on one core whatever its simulation does). Each task runs in a fresh worker process
(``max_calls=1``: simulators and controllers cached by one trial are not carried into the next) and is not retried
by Ray: a killed or failed trial is reported, and the next run of the same command resumes it from its run state.
"""

from __future__ import annotations

import fcntl
import os
import time
from collections.abc import Callable
from pathlib import Path

from modbot.control.ray_cluster import cluster_cpus, connect
from modbot.sweep.spec import SweepError, SweepSpec, trial_dir
from modbot.sweep.trial import (
    BASELINE,
    TRIAL_STATE,
    evaluate_baseline,
    read_json,
    run_trial,
    trial_done,
    write_json_atomic,
)

PROGRESS = "progress.json"
LOCK = ".lock"


def _format_seconds(s: float | None) -> str:
    if s is None:
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class SweepProgress:
    """Counts and an ETA from the trials' own files: which started in this run (``trial.json``) and how far their
    training is (``progress.json``)."""

    def __init__(self, sweep_dir: Path, trials: list[tuple[str, int]], concurrency: int, already_done: int):
        self.dir, self.trials, self.concurrency = sweep_dir, trials, max(1, concurrency)
        self.already_done = already_done
        self.started = time.time()
        self.finished: dict[tuple[str, int], float] = {}
        self.failed: dict[tuple[str, int], str] = {}

    def running(self) -> list[tuple[str, int]]:
        out = []
        for key in self.trials:
            if key in self.finished or key in self.failed:
                continue
            state = read_json(trial_dir(self.dir, *key) / TRIAL_STATE) or {}
            if state.get("status") in ("training", "evaluating") and state.get("started", 0) >= self.started - 1:
                out.append(key)
        return out

    def eta(self, running: list[tuple[str, int]]) -> float | None:
        """Remaining trial-seconds over the trials that run at once; per trial the mean of this run's finished
        trials, or before any has finished the trainers' own estimates."""
        left = len(self.trials) - len(self.finished) - len(self.failed) - len(running)
        now = time.time()
        elapsed = {k: now - (read_json(trial_dir(self.dir, *k) / TRIAL_STATE) or {}).get("started", now)
                   for k in running}
        if self.finished:
            per = sum(self.finished.values()) / len(self.finished)
            work = left * per + sum(max(0.0, per - e) for e in elapsed.values())
            return work / self.concurrency
        estimates = [(read_json(trial_dir(self.dir, *k) / "progress.json") or {}).get("eta_s") for k in running]
        if not running or None in estimates:
            return None
        per = max(estimates) + max(elapsed.values())
        return (sum(estimates) + left * per) / self.concurrency

    def line(self) -> str:
        running = self.running()
        left = len(self.trials) - len(self.finished) - len(self.failed) - len(running)
        failed = f", {len(self.failed)} failed" if self.failed else ""
        done = len(self.finished) + self.already_done
        return (f"sweep {self.dir.name}: {done} done{failed}, {len(running)} running "
                f"({' '.join(f'{a}-s{s}' for a, s in running) or '-'}), {left} left; "
                f"ETA {_format_seconds(self.eta(running))}")

    def write(self, total: int) -> None:
        write_json_atomic(self.dir / PROGRESS, {
            "done": len(self.finished) + self.already_done, "failed": {f"{a}-s{s}": e for (a, s), e in
                                                                      self.failed.items()},
            "running": [f"{a}-s{s}" for a, s in self.running()], "total": total,
            "eta_s": self.eta(self.running()), "elapsed_s": time.time() - self.started})


def run_sweep(spec: SweepSpec, sweep_dir: Path, address: str | None = None, workers_per_trial: int = 1,
              evaluate: bool = True, say: Callable[[str], None] = print, poll_s: float = 2.0,
              line_every_s: float = 30.0) -> dict:
    """Run every trial of ``spec`` not yet finished; -> ``{"done": [...], "failed": {...}, "skipped": [...]}``.
    ``evaluate=False`` trains only (the benchmark's like-for-like against plain ``modbot train`` runs)."""
    sweep_dir = Path(sweep_dir)
    sweep_dir.mkdir(parents=True, exist_ok=True)
    lock = os.open(sweep_dir / LOCK, os.O_CREAT | os.O_RDWR, 0o600)  # held as the sweep's lock, never written
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise SweepError(f"{sweep_dir}: another modbot sweep is running on this folder") from None
    try:
        return _run_locked(spec, sweep_dir, address, workers_per_trial, evaluate, say, poll_s, line_every_s)
    finally:
        os.close(lock)


def _run_locked(spec: SweepSpec, sweep_dir: Path, address: str | None, workers_per_trial: int, evaluate: bool,
                say: Callable[[str], None], poll_s: float, line_every_s: float) -> dict:
    trials = spec.trials()
    finished_before = [k for k in trials if (trial_done if evaluate else _trained)(trial_dir(sweep_dir, *k))]
    todo = [k for k in trials if k not in finished_before]
    if finished_before:
        say(f"sweep {sweep_dir.name}: {len(finished_before)} of {len(trials)} trials already finished, skipped")
    if not todo:
        return {"done": [], "failed": {}, "skipped": [f"{a}-s{s}" for a, s in finished_before]}
    ray = connect(address)
    cpus = cluster_cpus()
    if workers_per_trial > cpus:
        raise SweepError(f"--workers-per-trial {workers_per_trial}: the cluster has {cpus} CPUs; allowed: 1 to {cpus}")
    concurrency = min(len(todo), cpus // workers_per_trial)
    say(f"sweep {sweep_dir.name}: {len(todo)} trials to run ({len(spec.arms)} arms × {len(spec.seeds)} seeds), "
        f"{concurrency} at a time, {workers_per_trial} simulation worker(s) each, on {cpus} CPUs")
    options = {"num_cpus": workers_per_trial, "max_retries": 0, "max_calls": 1}
    trial_task = ray.remote(**options)(run_trial)
    spec_data = spec.model_dump(mode="json")
    baseline = None
    if evaluate:
        path = sweep_dir / BASELINE
        if (read_json(path) or {}).get("protocol") == spec.eval.model_dump(mode="json"):
            baseline = [ray.put(str(path))]
        else:
            baseline = [ray.remote(**options)(evaluate_baseline).remote(spec_data, str(path), workers_per_trial)]
    refs = {trial_task.remote(spec_data, arm, seed, str(trial_dir(sweep_dir, arm, seed)), workers_per_trial,
                              baseline): (arm, seed) for arm, seed in todo}
    progress = SweepProgress(sweep_dir, todo, concurrency, len(finished_before))
    last_line, last_text = 0.0, ""
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=len(pending), timeout=poll_s)
        for ref in ready:
            key = refs[ref]
            try:
                result = ray.get(ref)
                progress.finished[key] = result["seconds_train"] + result.get("seconds_eval", 0.0)
                say(f"trial {key[0]}-s{key[1]} finished"
                    + (f": Table 1 mean {result['table1_mean']:.2f} m" if "table1_mean" in result else ""))
            except Exception as err:  # a crashed worker, or an error inside the trial: the rest go on
                message = str(err).strip().splitlines()[-1] if str(err).strip() else type(err).__name__
                progress.failed[key] = message
                say(f"trial {key[0]}-s{key[1]} failed: {message}")
        text = progress.line()
        if ready or text != last_text and time.time() - last_line >= line_every_s:
            say(text)
            last_line, last_text = time.time(), text
        progress.write(len(trials))
    return {"done": [f"{a}-s{s}" for a, s in progress.finished],
            "failed": {f"{a}-s{s}": e for (a, s), e in progress.failed.items()},
            "skipped": [f"{a}-s{s}" for a, s in finished_before]}


def _trained(run_dir: Path) -> bool:
    from modbot.sweep.trial import training_done

    return training_done(run_dir)
