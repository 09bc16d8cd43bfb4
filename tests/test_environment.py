"""The run's environment record: what it holds, and what a resume in another environment reports."""

import json
import os

import numpy as np
import torch

from modbot.cores import usable_cores
from modbot.train.environment import (ENVIRONMENT, bench_machine, current_environment, environment_changes, machine,
                                      source_digest, write_environment)


def test_the_record_names_the_seed_packages_and_cpu_kernels(tmp_path):
    write_environment(tmp_path, seed=7)
    recorded = json.loads((tmp_path / ENVIRONMENT).read_text())
    assert recorded["seed"] == 7
    assert recorded["torch"] == torch.__version__ and recorded["numpy"] == np.__version__
    assert recorded["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert recorded["cpu"] and recorded["python"].count(".") == 2


def test_the_record_names_the_code_and_a_code_change_shows_in_a_resume(tmp_path):
    package = tmp_path / "pkg"
    (package / "presets").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "presets" / "p.yaml").write_text("seed: 0\n")
    before = source_digest(package)
    (package / "notes.txt").write_text("not code")
    assert source_digest(package) == before
    (package / "presets" / "p.yaml").write_text("seed: 1\n")
    assert source_digest(package) != before

    run = tmp_path / "run"
    run.mkdir()
    write_environment(run, seed=3)
    recorded = json.loads((run / ENVIRONMENT).read_text())
    assert recorded["modbot_source"] == source_digest()
    (run / ENVIRONMENT).write_text(json.dumps({**recorded, "modbot_source": "0" * 16}))
    assert environment_changes(run, seed=3) == [f"modbot_source: {'0' * 16!r} -> {source_digest()!r}"]


def test_the_same_environment_reports_no_change(tmp_path):
    write_environment(tmp_path, seed=3)
    assert environment_changes(tmp_path, seed=3) == []


def test_each_differing_entry_is_reported_with_both_values(tmp_path):
    recorded = {**current_environment(seed=3), "torch": "2.1.0", "cpu": "another CPU"}
    (tmp_path / ENVIRONMENT).write_text(json.dumps(recorded))
    now = current_environment(seed=3)
    assert environment_changes(tmp_path, seed=3) == [f"torch: '2.1.0' -> {now['torch']!r}",
                                                      f"cpu: 'another CPU' -> {now['cpu']!r}"]


def test_a_run_without_a_record_reports_nothing(tmp_path):
    assert environment_changes(tmp_path, seed=0) == []


def test_benchmarks_record_the_same_machine_a_run_does_without_its_seed_and_threads():
    run = current_environment(seed=5)
    own = ("modbot", "modbot_source", "seed", "torch_threads")
    assert machine() == {k: v for k, v in run.items() if k not in own}


def test_benchmarks_add_the_cores_this_process_may_use(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)  # as under ``taskset -c 0``
    assert bench_machine() == {**machine(), "cores": 1}


def test_without_cpu_affinity_every_core_counts(monkeypatch):
    monkeypatch.delattr(os, "sched_getaffinity", raising=False)  # macOS and Windows have none
    monkeypatch.setattr(os, "cpu_count", lambda: 6)
    assert usable_cores() == 6
