"""results/simulation_tables.py: the before/after tables of docs/simulation.md from their data files."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "results" / "simulation_tables.py"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def rows(design: str, means: list[float], flips: int = 0) -> list[dict]:
    cells = [(t, h) for h in (2.0, 10.0) for t in ("flat", "stairs")]
    return [{"design": design, "terrain": t, "height_cm": h, "mean": m, "flipped": flips}
            for (t, h), m in zip(cells, means)]


def test_baseline_table_puts_before_and_after_side_by_side_with_their_means(tmp_path):
    sim = tmp_path / "simulation-v2"
    for side, means, flips in (("before", [5.0, 4.0, 5.0, 2.0], 0), ("after", [4.0, 3.0, 4.0, 1.0], 1)):
        (sim / side).mkdir(parents=True)
        (sim / side / "baseline.json").write_text(json.dumps(rows("lwllwl", means, flips)))
    proc = run("--root", str(tmp_path), "baseline")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    # flat ground is one row (the same at both heights): flat, stairs 2 cm, stairs 10 cm
    assert "| lwllwl | flat | 5.00 | 4.00 (1 flips) |" in lines
    assert "| lwllwl | stairs 10 cm | 2.00 | 1.00 (1 flips) |" in lines
    assert "| mean of the cells | | **3.67** | **2.67** |" in lines


def test_missing_files_skip_a_table_and_bad_ones_stop_with_one_line(tmp_path):
    proc = run("--root", str(tmp_path), "speed")
    assert proc.returncode == 0 and proc.stdout == "" and "missing" in proc.stderr
    sim = tmp_path / "simulation-v2"
    for side in ("before", "after"):
        (sim / side).mkdir(parents=True)
        (sim / side / "baseline.json").write_text("{not json")
    proc = run("--root", str(tmp_path), "baseline")
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "baseline.json" in proc.stderr
    assert run("nonsense").returncode == 2
