"""Atomic writes: a write that fails part-way leaves the old file whole and no temporary behind; modbot writes
files only through ``modbot.files``; a torn ``policy-best.pt`` is refused, never exported."""

import re
import shutil
from pathlib import Path

import pytest
import torch

from modbot import files
from modbot.cli import main

ROOT = Path(__file__).parent.parent


class Crash(Exception):
    pass


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "config.yaml"
    files.write_text(target, "iterations: 3\n")
    with pytest.raises(Crash):
        with files.atomic_open(target) as f:
            f.write("iterations: ")
            raise Crash
    assert target.read_text() == "iterations: 3\n"
    assert [p.name for p in tmp_path.iterdir()] == ["config.yaml"]


def test_a_copy_that_fails_half_way_leaves_the_target_as_it_was(tmp_path, monkeypatch):
    source, target = tmp_path / "policy-latest.pt", tmp_path / "policy-best.pt"
    source.write_bytes(b"new" * 1000)
    target.write_bytes(b"old policy")

    def half_then_crash(src, dst, *args):
        dst.write(src.read(1500))
        raise Crash

    monkeypatch.setattr(shutil, "copyfileobj", half_then_crash)
    with pytest.raises(Crash):
        files.copy_file(source, target)
    assert target.read_bytes() == b"old policy"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy-best.pt", "policy-latest.pt"]
    monkeypatch.undo()
    files.copy_file(source, target)
    assert target.read_bytes() == source.read_bytes()


WRITES = re.compile(r"\.write_text\(|\.write_bytes\(|open\([^)]*[\"'][wax]b?[\"']|shutil\.copy|torch\.save\(|"
                    r"\.savefig\(\s*(?!image)|json\.dump\(|yaml\.dump\(|np\.save")


def test_modbot_writes_files_only_through_the_atomic_helper():
    stream = "app/jobs.py"  # the job's log.txt: a stream the trainer appends to, read by the last lines
    offenders = []
    for path in [*ROOT.glob("modbot/**/*.py"), *ROOT.glob("app/**/*.py")]:
        rel = str(path.relative_to(ROOT))
        if rel == "modbot/files.py":
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if WRITES.search(code) and "files." not in code and not (rel == stream and "LOG_FILE" in code):
                offenders.append(f"{rel}:{number}: {line.strip()}")
    assert offenders == []


def test_a_torn_best_policy_is_not_exported(tmp_path, monkeypatch, capsys):
    from modbot.train.trainer import Trainer

    run_dir, export = tmp_path / "run", tmp_path / "exported.pt"

    def finished_with_a_torn_best(self):
        torch.save({"format": "modbot-policy/1"}, self.run_dir / "whole.pt")
        raw = (self.run_dir / "whole.pt").read_bytes()
        (self.run_dir / "policy-best.pt").write_bytes(raw[: len(raw) // 2])
        return self.run_dir / "policy.pt"

    monkeypatch.setattr(Trainer, "run", finished_with_a_torn_best)
    code = main(["train", "--config", "smoke", "--quiet", "--run-dir", str(run_dir), "--export", str(export)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "policy-best.pt" in err[0], err
    assert not export.exists()


def test_read_text_makes_every_unusable_path_an_os_error(tmp_path):
    path = tmp_path / "a.txt"
    path.write_bytes("héllo\n".encode())
    assert files.read_text(path) == "héllo\n" and files.read_text(path, 2) == "hé"
    with pytest.raises(OSError, match="not a usable file path: it holds a NUL character"):
        files.read_text("/\x00")
    with pytest.raises(FileNotFoundError):
        files.read_text(tmp_path / "missing.txt")
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(UnicodeDecodeError):
        files.read_text(path)
