"""The studio's training-job manager, driven by a fake trainer script (not the real trainer)."""

import json
import sys
import time

import pytest
import yaml

from app.jobs import JobError, JobManager

FAKE_TRAINER = r'''
import json, sys, time, pathlib
args = sys.argv[1:]
cfg = pathlib.Path(args[args.index("--config") + 1])
run = pathlib.Path(args[args.index("--run-dir") + 1])
mode = sys.argv[1]
n = 3
for i in range(1, n + 1):
    hist = [{"iteration": k, "eval_distance": 0.1 * k, "imagined_reward": k} for k in range(1, i + 1)]
    tmp = run / "progress.tmp"
    tmp.write_text(json.dumps({"iteration": i, "iterations": n, "phase": "policy", "eta_s": n - i,
                               "history": hist}))
    tmp.replace(run / "progress.json")
    time.sleep(0.15 if mode != "slow" else 30)
if mode == "fail":
    print("trainer: error: design nnnnnn has no limbs", file=sys.stderr)
    sys.exit(2)
(run / "checkpoint-final.pt").write_bytes(b"fake")
'''


@pytest.fixture()
def trainer(tmp_path):
    script = tmp_path / "fake_trainer.py"
    script.write_text(FAKE_TRAINER)

    def make(mode):
        return lambda cfg, run: [sys.executable, str(script), mode, "--config", str(cfg), "--run-dir", str(run)]

    return make


def wait_state(jobs, states, timeout=20):
    deadline = time.time() + timeout
    while time.time() < deadline:
        st = jobs.poll()
        if st.state in states:
            return st
        time.sleep(0.05)
    raise AssertionError(f"job still {jobs.poll().state}")


def test_job_runs_reports_progress_and_checkpoint(tmp_path, trainer):
    jobs = JobManager(tmp_path / "runs", command=trainer("ok"))
    assert jobs.poll() is None and jobs.finished_checkpoints() == []
    st = jobs.start({"designs": ["lwllwl"], "terrains": ["stairs"], "iterations": 3}, name="t1")
    assert st.state == "running"
    assert yaml.safe_load((tmp_path / "runs" / "t1" / "config.yaml").read_text())["designs"] == ["lwllwl"]
    with pytest.raises(JobError, match="already running"):
        jobs.start({"iterations": 1})
    st = wait_state(jobs, {"done", "failed"})
    assert st.state == "done", st.message
    assert st.iteration == 3 and st.fraction == 1.0 and len(st.history) == 3
    assert st.history[-1]["eval_distance"] == pytest.approx(0.3)
    assert st.checkpoint.endswith("checkpoint-final.pt")
    assert jobs.finished_checkpoints()[0].name == "checkpoint-final.pt"
    # A new manager (a restarted server) still finds the finished run's checkpoint.
    assert JobManager(tmp_path / "runs").finished_checkpoints()
    # After the job finished, a new one may start.
    assert jobs.start({"iterations": 3}, name="t1").run_dir.endswith("t1-2")
    wait_state(jobs, {"done", "failed"})


def test_cancel(tmp_path, trainer):
    jobs = JobManager(tmp_path / "runs", command=trainer("slow"), grace_s=2)
    jobs.start({"iterations": 3})
    wait_state_iter = time.time() + 10
    while jobs.poll().iteration < 1 and time.time() < wait_state_iter:
        time.sleep(0.05)
    assert jobs.cancel()
    st = jobs.poll()
    assert st.state == "cancelled" and st.checkpoint is None
    assert not jobs.cancel()


def test_failure_shows_log(tmp_path, trainer):
    jobs = JobManager(tmp_path / "runs", command=trainer("fail"))
    jobs.start({"iterations": 3})
    st = wait_state(jobs, {"done", "failed"})
    assert st.state == "failed" and "exit status 2" in st.message and "no limbs" in st.message
    assert "failed" in st.describe()


def test_malformed_progress_is_skipped(tmp_path):
    script = tmp_path / "t.py"
    script.write_text("import sys,pathlib,time; r=pathlib.Path(sys.argv[-1]); "
                      "(r/'progress.json').write_text('{\"iteration\": 1, \"iter'); time.sleep(0.5)")
    jobs = JobManager(tmp_path / "runs", command=lambda c, r: [sys.executable, str(script), str(r)])
    jobs.start({"iterations": 5})
    time.sleep(0.2)
    assert jobs.poll().iteration == 0
    st = wait_state(jobs, {"done", "failed"})
    assert st.state == "failed" and "without writing a checkpoint" in st.message
    json.dumps(st.history)


def test_training_config_from_the_train_tab():
    from app import options
    from app.session import training_config
    from modbot.design.design import Design

    cfg = training_config(Design.from_string("lwllwl"), "curbs", 3, "tripod", "current design + train group",
                          "all terrains", 2, True, options.NO_PRESET)
    assert cfg["designs"][0] == "lwllwl" and len(cfg["designs"]) == len(set(cfg["designs"])) >= 3
    assert set(cfg["terrains"]) == set(options.terrain_names())
    assert cfg["init_checkpoint"] is None and cfg["iterations"] == 2 and cfg["seed"] == 3
    cfg = training_config(Design.from_string("wnnnnw"), "stairs", 0, "checkpoints/x.pt", "current design",
                          "current terrain", 1, True, options.train_presets()[0])
    assert cfg["designs"] == ["wnnnnw"] and cfg["terrains"] == ["stairs"]
    assert cfg["init_checkpoint"] == "checkpoints/x.pt"
    with pytest.raises(ValueError, match="iterations"):
        training_config(Design.from_string("wnnnnw"), "stairs", 0, "tripod", "current design", "current terrain",
                        0, False)
    with pytest.raises(ValueError, match="preset"):
        options.train_preset("../../etc/passwd")


def test_job_folders_are_listed_with_their_size_and_deleted(tmp_path, trainer):
    jobs = JobManager(tmp_path / "runs", command=trainer("ok"))
    jobs.start({"iterations": 3})
    done = wait_state(jobs, {"done"}, timeout=30)
    (tmp_path / "runs" / done.name / "data").mkdir()
    (tmp_path / "runs" / done.name / "data" / "chunk.pt").write_bytes(b"x" * 10_000)
    listed = {r["name"]: r for r in jobs.runs()}
    assert listed[done.name]["bytes"] >= 10_000
    assert listed[done.name]["checkpoint"].endswith("checkpoint-final.pt")
    for bad in ("..", "../runs", "/etc", "", "nope"):
        with pytest.raises(JobError, match="no job"):
            jobs.delete(bad)
    slow = JobManager(tmp_path / "runs", command=trainer("slow"), grace_s=2)
    running = slow.start({"iterations": 3})
    try:
        with pytest.raises(JobError, match="is running; cancel it first"):
            slow.delete(running.name)
        assert slow.delete(done.name) >= 10_000
        assert not (tmp_path / "runs" / done.name).exists()
        assert [r["name"] for r in slow.runs()] == [running.name]
    finally:
        slow.cancel()
