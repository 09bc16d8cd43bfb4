"""6. The studio's background training job: one at a time, in a subprocess, owned by the server process.

Interface to the trainer (the same headless backend as ``modbot-serve --train``):

- The studio writes ``RUN_DIR/config.yaml`` and starts
  ``[sys.executable, "-m", "modbot.cli", "train", "--config", RUN_DIR/config.yaml, "--run-dir", RUN_DIR]``
  (plus ``--quiet``: no progress bars in the log) in its own process group, stdout and stderr going to
  ``RUN_DIR/log.txt``. The config is a ``modbot.train.config.TrainConfig`` document: the preset picked in the
  Train tab (``modbot/train/presets/*.yaml``) with these fields set by the studio::

      name: job-20260101-120000
      designs: [lwllwl, ...]        # port strings
      terrains: [stairs, ...]       # terrain names (terrains/*.json)
      iterations: 3
      init_checkpoint: null         # or the .pt path to fine-tune
      seed: 0

- The trainer reports progress by rewriting ``RUN_DIR/progress.json`` (atomically, ideally) with
  ``{"iteration": int, "iterations": int, "phase": str, "eta_s": float | null,
  "history": [{"iteration": int, "eval_distance": float, "imagined_reward": float (NaN when imitating),
  "imitation_loss": float (only then)}, ...],
  "status": "running" | "done", "checkpoint": path (when done)}``;
  a missing, partial or malformed file is skipped (the last good reading stays).
- When it exits with status 0 its checkpoint is the ``checkpoint`` of ``progress.json``, else the first of
  ``RUN_DIR/checkpoint-final.pt``, ``final.pt``, ``policy.pt`` (what ``modbot train`` writes), else the newest
  ``*.pt`` there (not ``run-state.pt``); finished runs' checkpoints are offered as controllers
  (``finished_checkpoints``), also those of earlier server runs.
- Cancelling sends SIGTERM to the job's process group, then SIGKILL after a grace period.

The job lives in the ``JobManager`` of the server process, so a browser reload finds it again; a second start
while one runs raises ``JobError`` saying which job is running.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Callable

import yaml

from modbot import files

PROGRESS_FILE = "progress.json"
CONFIG_FILE = "config.yaml"
LOG_FILE = "log.txt"
JOB_FILE = "job.json"  # the trainer's process id, so that a restarted server finds a job it lost
FINAL_NAMES = ("checkpoint-final.pt", "final.pt", "policy.pt")


class JobError(RuntimeError):
    """A job request that cannot be carried out (e.g. another job is running); the message says why."""


def trainer_command(config_path: Path, run_dir: Path) -> list[str]:
    return [sys.executable, "-m", "modbot.cli", "train", "--config", str(config_path), "--run-dir", str(run_dir),
            "--quiet"]


def find_checkpoint(run_dir: Path, newest_fallback: bool = False) -> Path | None:
    """The run's final policy; ``newest_fallback``: else the newest ``*.pt`` (not the resumable run state)."""
    run_dir = Path(run_dir)
    try:
        named = json.loads((run_dir / PROGRESS_FILE).read_text()).get("checkpoint")
    except (OSError, ValueError, AttributeError):
        named = None
    if named:
        path = Path(named) if Path(named).is_absolute() else run_dir / Path(named).name
        if path.is_file():
            return path
    for name in FINAL_NAMES:
        if (run_dir / name).is_file():
            return run_dir / name
    if not newest_fallback:
        return None
    found = sorted((p for p in run_dir.glob("*.pt") if p.name != "run-state.pt"),
                   key=lambda p: p.stat().st_mtime, reverse=True)
    return found[0] if found else None


@dataclass
class JobStatus:
    name: str
    run_dir: str
    state: str  # running, done, failed, cancelled
    iteration: int = 0
    iterations: int = 0
    phase: str = "starting"
    eta_s: float | None = None
    history: list = field(default_factory=list)
    checkpoint: str | None = None
    returncode: int | None = None
    message: str = ""
    started: float = 0.0
    ended: float | None = None

    @property
    def fraction(self) -> float:
        if self.state == "done":
            return 1.0
        return min(1.0, self.iteration / self.iterations) if self.iterations else 0.0

    def describe(self) -> str:
        elapsed = (self.ended or time.time()) - self.started
        head = f"**{self.name}** — {self.state}"
        if self.state == "running":
            eta = f", about {self.eta_s:.0f} s left" if self.eta_s is not None else ""
            head += f": {self.phase}, iteration {self.iteration}/{self.iterations or '?'}{eta}"
        head += f" ({elapsed:.0f} s)"
        if self.history:
            last = self.history[-1]
            fit = (f"imitation loss {last['imitation_loss']:.3g}" if "imitation_loss" in last
                   else f"imagined reward {last.get('imagined_reward', float('nan')):.3g}")
            head += f"<br>last eval distance {last.get('eval_distance', float('nan')):.2f} m, {fit}"
        if self.checkpoint:
            head += f"<br>checkpoint `{self.checkpoint}` is in the controller list"
        if self.message:
            head += f"<br>{self.message}"
        return head


class JobManager:
    """At most one training job; thread-safe (GUI callbacks of many tabs and the server's ticker call it)."""

    def __init__(self, runs_dir: Path, command: Callable[[Path, Path], list[str]] = trainer_command,
                 env: dict | None = None, grace_s: float = 5.0):
        self.runs_dir = Path(runs_dir)
        self.command = command
        self.env = env
        self.grace_s = grace_s
        self._lock = threading.RLock()
        self._proc: subprocess.Popen | None = None
        self._status: JobStatus | None = None
        self._log = None
        self._cancelled = False
        self.stopped_orphans = self._stop_orphans()

    def _stop_orphans(self) -> list[str]:
        """Jobs an earlier server left running (it was killed without a chance to stop them): stopped now, so that
        two jobs never run at once and none runs unseen; their progress files say so. Returns their names."""
        stopped = []
        if not self.runs_dir.is_dir():
            return stopped
        for run in sorted(p for p in self.runs_dir.iterdir() if p.is_dir()):
            pid = _job_pid(run)
            if pid is not None and _is_trainer_of(pid, run):
                if _owned_by_a_studio(pid):
                    continue  # another studio on the same folder runs it: not lost, not ours to stop
                _stop_group(pid, self.grace_s)
                stopped.append(run.name)
            if pid is not None:
                mark_ended(run, "stopped", "the server that ran this job went away; resume it from the command "
                           f"line with modbot train --resume {run}")
        return stopped

    # --- control ----------------------------------------------------------------------------------------------
    def start(self, config: dict, name: str | None = None) -> JobStatus:
        with self._lock:
            current = self.poll()
            if current is not None and current.state == "running":
                raise JobError(f"a training job is already running ({current.name}, iteration "
                               f"{current.iteration}/{current.iterations or '?'}); cancel it or wait for it "
                               "to finish — one job at a time")
            name = name or time.strftime("job-%Y%m%d-%H%M%S")
            run_dir = self.runs_dir / name
            n = 1
            while run_dir.exists():
                n += 1
                run_dir = self.runs_dir / f"{name}-{n}"
            run_dir.mkdir(parents=True)
            config = {**dict(config), "name": run_dir.name}
            config_path = run_dir / CONFIG_FILE
            files.write_text(config_path, yaml.safe_dump(config, sort_keys=False))
            cmd = self.command(config_path, run_dir)
            self._log = open(run_dir / LOG_FILE, "wb")
            env = dict(os.environ if self.env is None else self.env)
            try:
                self._proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, cwd=os.getcwd(),
                                              env=env, start_new_session=True)
            except OSError as err:
                self._log.close()
                raise JobError(f"cannot start the trainer ({' '.join(cmd[:4])} ...): {err}") from None
            files.write_text(run_dir / JOB_FILE, json.dumps({"pid": self._proc.pid, "started": time.time()}))
            self._cancelled = False
            self._status = JobStatus(name=run_dir.name, run_dir=str(run_dir), state="running",
                                     iterations=int(config.get("iterations", 0) or 0), started=time.time())
            return self._copy()

    def cancel(self) -> bool:
        """Stop the running job (its whole process group); False when none runs."""
        with self._lock:
            if self._proc is None or self._proc.poll() is not None:
                return False
            self._cancelled = True
            pgid = os.getpgid(self._proc.pid)
            os.killpg(pgid, signal.SIGTERM)
            try:
                self._proc.wait(self.grace_s)
            except subprocess.TimeoutExpired:
                os.killpg(pgid, signal.SIGKILL)
                self._proc.wait(self.grace_s)
            _kill_group(pgid)  # simulation workers that outlived the trainer
            self.poll()
            return True

    def shutdown(self) -> None:
        self.cancel()

    # --- readings ---------------------------------------------------------------------------------------------
    def poll(self) -> JobStatus | None:
        """Refresh from the process and ``progress.json``; a copy of the status (None before any job)."""
        with self._lock:
            st = self._status
            if st is None:
                return None
            if st.state == "running":
                self._read_progress(st)
                rc = self._proc.poll() if self._proc is not None else None
                if rc is not None:
                    self._finish(st, rc)
            return self._copy()

    status = poll

    def _read_progress(self, st: JobStatus) -> None:
        path = Path(st.run_dir) / PROGRESS_FILE
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            return
        if not isinstance(data, dict):
            return
        try:
            st.iteration = int(data.get("iteration", st.iteration))
            st.iterations = int(data.get("iterations", st.iterations) or st.iterations)
            st.phase = str(data.get("phase", st.phase))
            eta = data.get("eta_s")
            st.eta_s = float(eta) if eta is not None else None
            history = data.get("history", st.history)
            if isinstance(history, list):
                st.history = [h for h in history if isinstance(h, dict)]
        except (TypeError, ValueError):
            pass

    def _finish(self, st: JobStatus, rc: int) -> None:
        self._read_progress(st)
        mark_ended(Path(st.run_dir), "cancelled" if self._cancelled else ("done" if rc == 0 else "failed"))
        st.returncode = rc
        st.ended = time.time()
        if self._log is not None:
            self._log.close()
            self._log = None
        if self._cancelled:
            st.state, st.message = "cancelled", "cancelled by the user"
            return
        ckpt = find_checkpoint(Path(st.run_dir), newest_fallback=True) if rc == 0 else None
        if rc == 0 and ckpt is not None:
            st.state, st.checkpoint, st.phase = "done", str(ckpt), "done"
            st.message = ""
        else:
            st.state = "failed"
            tail = self.log_tail(st)
            why = f"exit status {rc}" if rc != 0 else "it exited without writing a checkpoint"
            st.message = f"the trainer failed ({why}); log {st.run_dir}/{LOG_FILE}:<br>`{tail}`"

    def log_tail(self, st: JobStatus | None = None, chars: int = 300) -> str:
        st = st or self._status
        if st is None:
            return ""
        try:
            text = (Path(st.run_dir) / LOG_FILE).read_text(errors="replace")
        except OSError:
            return ""
        return " ".join(text.strip().splitlines()[-3:])[-chars:].replace("`", "'")

    def _copy(self) -> JobStatus | None:
        st = self._status
        if st is None:
            return None
        return JobStatus(**{**st.__dict__, "history": list(st.history)})

    def _job_folders(self) -> list[tuple[Path, bool]]:
        """Every folder under ``runs_dir``, each with whether it is the running job's."""
        if not self.runs_dir.is_dir():
            return []
        with self._lock:
            running = self._status.run_dir if self._status and self._status.state == "running" else None
        return [(run, str(run) == running) for run in self.runs_dir.iterdir() if run.is_dir()]

    def runs(self) -> list[dict]:
        """Every job folder under ``runs_dir``, newest first: name, state, disk use (bytes), checkpoint."""
        out = []
        for run, is_running in self._job_folders():
            try:
                state = json.loads((run / PROGRESS_FILE).read_text()).get("status", "?")
            except (OSError, ValueError, AttributeError):
                state = "not started"
            ckpt = find_checkpoint(run)
            out.append({"name": run.name, "state": "running" if is_running else state,
                        "bytes": disk_use(run), "checkpoint": str(ckpt) if ckpt else None,
                        "mtime": run.stat().st_mtime})
        return sorted(out, key=lambda r: r["mtime"], reverse=True)

    def delete(self, name: str) -> int:
        """Remove the job folder ``name`` (not the running job's); returns the bytes freed."""
        import shutil

        run = self.runs_dir / str(name)
        if not name or Path(name).name != name or name in (".", "..") or not run.is_dir() or run.is_symlink():
            raise JobError(f"no job {name!r} in {self.runs_dir}")
        with self._lock:
            current = self.poll()
            if current is not None and current.state == "running" and Path(current.run_dir) == run:
                raise JobError(f"job {name} is running; cancel it first")
            freed = disk_use(run)
            shutil.rmtree(run)
            if self._status is not None and Path(self._status.run_dir) == run:
                self._status = None
        return freed

    def finished_checkpoints(self) -> list[Path]:
        """Checkpoints of finished runs under ``runs_dir`` (newest first), earlier server runs included."""
        found = [find_checkpoint(run) for run, is_running in self._job_folders() if not is_running]
        return sorted((c for c in found if c is not None), key=lambda p: p.stat().st_mtime, reverse=True)


# --- processes and progress files of jobs ------------------------------------------------------------------------
def _job_pid(run_dir: Path) -> int | None:
    try:
        pid = json.loads((run_dir / JOB_FILE).read_text()).get("pid")
    except (OSError, ValueError, AttributeError):
        return None
    return pid if isinstance(pid, int) and pid > 0 else None


def _is_trainer_of(pid: int, run_dir: Path) -> bool:
    """Whether process ``pid`` is alive and is the trainer of ``run_dir`` (not another process that got its id)."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    return str(run_dir).encode() in cmdline and b"train" in cmdline


STUDIO_MARKERS = (b"modbot-serve", b"app.serve", b"app.server")


def _owned_by_a_studio(pid: int) -> bool:
    """Whether the parent of process ``pid`` is a live studio (a job whose studio died has another parent)."""
    try:
        ppid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        parent = Path(f"/proc/{ppid}/cmdline").read_bytes()
    except (OSError, ValueError, IndexError):
        return False
    return any(marker in parent for marker in STUDIO_MARKERS)


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _stop_group(pid: int, grace_s: float) -> None:
    """SIGTERM to the process group ``pid`` leads, SIGKILL after ``grace_s`` if it is still there."""
    try:
        os.killpg(pid, signal.SIGTERM)
    except (ProcessLookupError, PermissionError):
        return
    deadline = time.time() + grace_s
    while time.time() < deadline:
        try:
            os.killpg(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    _kill_group(pid)


def mark_ended(run_dir: Path, status: str, message: str = "") -> None:
    """Rewrite ``progress.json`` with ``status`` if it still says "running" (a trainer killed outright cannot)."""
    path = Path(run_dir) / PROGRESS_FILE
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return
    if isinstance(data, dict) and data.get("status") == "running":
        data.update(status=status, **({"message": message} if message else {}))
        files.write_text(path, json.dumps(data, indent=1))


def disk_use(folder: Path) -> int:
    """Bytes of the files under ``folder`` (links not followed)."""
    total = 0
    for path in Path(folder).rglob("*"):
        try:
            if path.is_file() and not path.is_symlink():
                total += path.stat().st_size
        except OSError:
            pass
    return total
