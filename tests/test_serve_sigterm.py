"""SIGTERM stops the studio as Ctrl-C does, its training job with it; a job an earlier server lost is stopped by
the next one; no progress.json is left saying "running" for a job that has ended."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from app.jobs import JOB_FILE, PROGRESS_FILE, JobManager

ROOT = Path(__file__).parent.parent

SERVER_WITH_A_JOB = """
import sys
from app import serve, server

start = server.Studio.__init__

def with_job(self, *args, **kwargs):  # as if a browser had pressed Start training
    start(self, *args, **kwargs)
    status = self.jobs.start(CONFIG)
    print("JOB", status.run_dir, flush=True)

server.Studio.__init__ = with_job
sys.exit(serve.main(sys.argv[1:]))
"""


def _processes_naming(text: str) -> list[int]:
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmdline = (proc / "cmdline").read_bytes()
                status = (proc / "status").read_text()
            except OSError:
                continue
            if text.encode() in cmdline and "State:\tZ" not in status:
                found.append(int(proc.name))
    return found


def _wait(predicate, timeout: float) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return False


@pytest.mark.slow
def test_sigterm_stops_the_server_and_its_training_job(tmp_path):
    config = yaml.safe_load((ROOT / "modbot" / "train" / "presets" / "smoke.yaml").read_text())
    config.update(iterations=50, workers=2, torch_threads=1)
    script = f"CONFIG = {config!r}\n" + SERVER_WITH_A_JOB
    runs = tmp_path / "runs"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    server = subprocess.Popen([sys.executable, "-c", script, "--port", "0", "--checkpoint", "tripod",
                               "--runs-dir", str(runs)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, env=env, cwd=tmp_path)
    try:
        seen = []
        for line in server.stdout:  # skip pybullet's and viser's banners
            seen.append(line)
            if line.startswith("JOB "):
                break
        assert line.startswith("JOB "), "".join(seen)
        run_dir = Path(line.split(" ", 1)[1].strip())
        # the trainer is up and has spawned its simulation workers once it reports its first phase
        assert _wait(lambda: (run_dir / PROGRESS_FILE).exists(), 120), (run_dir / "log.txt").read_text()
        assert _processes_naming(str(run_dir))
        server.send_signal(signal.SIGTERM)
        assert server.wait(60) == 0
    finally:
        if server.poll() is None:
            server.kill()
    assert _wait(lambda: not _processes_naming(str(run_dir)), 20), "a trainer process outlived the server"
    assert json.loads((run_dir / PROGRESS_FILE).read_text())["status"] != "running"


def test_a_job_left_by_a_killed_server_is_stopped_by_the_next(tmp_path):
    run_dir = tmp_path / "runs" / "job-1"
    run_dir.mkdir(parents=True)
    orphan = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)", "train", "--run-dir",
                               str(run_dir)], start_new_session=True)
    try:
        (run_dir / JOB_FILE).write_text(json.dumps({"pid": orphan.pid}))
        (run_dir / PROGRESS_FILE).write_text(json.dumps({"status": "running", "iteration": 3}))
        # the orphan must be the trainer the job file names (its command line read from /proc) before a server
        # can tell it from a stranger that got the same pid
        assert _wait(lambda: str(run_dir).encode() in Path(f"/proc/{orphan.pid}/cmdline").read_bytes(), 10)
        manager = JobManager(tmp_path / "runs", grace_s=5)
        assert manager.stopped_orphans == ["job-1"]
        assert orphan.wait(10) is not None
        progress = json.loads((run_dir / PROGRESS_FILE).read_text())
        assert progress["status"] == "stopped" and progress["iteration"] == 3
        assert manager.runs()[0]["state"] == "stopped"
        assert JobManager(tmp_path / "runs").stopped_orphans == []  # once only
    finally:
        if orphan.poll() is None:
            orphan.kill()
