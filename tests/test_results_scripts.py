"""The scripts that turn kept Table 1 files into the tables of docs/results.md."""

import json
import subprocess
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[1] / "results"


def table1(path: Path, controller: list[float], baseline: float = 1.0) -> Path:
    """A Table 1 file with the eight rows of `modbot compare` (training designs first in each pair)."""
    rows = []
    for terrains in ("seen", "unseen"):
        for designs in ("seen", "unseen"):
            for height in (2.0, 10.0):
                rows.append({"designs": designs, "terrains": terrains, "height_cm": height,
                             "controller": controller[len(rows)], "baseline": baseline})
    path.write_text(json.dumps({"table": rows}))
    return path


def run(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(RESULTS / script), *args], capture_output=True, text=True)


def test_table1_seeds_gives_mean_and_spread_per_row(tmp_path):
    a = table1(tmp_path / "a.json", [1, 2, 3, 4, 5, 6, 7, 8])
    b = table1(tmp_path / "b.json", [3, 2, 1, 4, 5, 6, 7, -8])
    proc = run("table1_seeds.py", str(a), str(b))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 2 + 8
    first = [cell.strip() for cell in lines[2].split("|")[1:-1]]
    assert first == ["seen designs, seen terrains, 2 cm", "1.00", "3.00", "2.00", "1.00 to 3.00", "1.00"]
    last = [cell.strip() for cell in lines[-1].split("|")[1:-1]]
    assert last[-3:] == ["0.00", "-8.00 to 8.00", "1.00"]


def test_table1_seeds_refuses_missing_files_and_rows_out_of_order(tmp_path):
    proc = run("table1_seeds.py", str(tmp_path / "nope.json"))
    assert proc.returncode != 0 and "no such file" in proc.stderr and "nope.json" in proc.stderr
    good = table1(tmp_path / "good.json", [1] * 8)
    bad = table1(tmp_path / "bad.json", [1] * 8)
    rows = json.loads(bad.read_text())["table"]
    bad.write_text(json.dumps({"table": rows[::-1]}))
    proc = run("table1_seeds.py", str(good), str(bad))
    assert proc.returncode != 0 and "not in the order" in proc.stderr


def test_table1_summary_splits_training_and_held_out_designs():
    proc = run("table1_summary.py")
    assert proc.returncode == 0, proc.stderr
    shipped = json.loads((RESULTS / "table1.json").read_text())["table"]
    seen = sum(r["controller"] for r in shipped if r["designs"] == "seen") / 4
    unseen = sum(r["controller"] for r in shipped if r["designs"] == "unseen") / 4
    line = next(line for line in proc.stdout.splitlines() if line.startswith("| `table1.json`"))
    cells = [cell.strip() for cell in line.split("|")[1:-1]]
    assert cells[2:4] == [f"{seen:.2f}", f"{unseen:.2f}"]
