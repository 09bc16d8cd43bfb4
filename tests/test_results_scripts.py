"""The scripts that turn the kept result files into the tables of docs/results.md, and the page's references to them."""

import csv
import importlib.util
import json
import fnmatch
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
PAGE = ROOT / "docs" / "results.md"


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


def load_script(script: str):
    """A results script imported as a module (they are not in a package), to test its functions directly."""
    spec = importlib.util.spec_from_file_location(Path(script).stem, RESULTS / script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.split("|")[1:-1]]


def test_table1_seeds_gives_mean_sd_and_spread_per_row_and_for_the_eight_row_mean(tmp_path):
    a = table1(tmp_path / "a.json", [1, 2, 3, 4, 5, 6, 7, 8])
    b = table1(tmp_path / "b.json", [3, 2, 1, 4, 5, 6, 7, -8])
    proc = run("table1_seeds.py", str(a), str(b))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 2 + 8 + 1
    assert cells(lines[0])[1:3] == ["a", "b"]
    assert cells(lines[2]) == ["seen designs, seen terrains, 2 cm", "1.00", "3.00", "2.00", "1.41", "1.00 to 3.00",
                               "1.00"]
    assert cells(lines[-2])[-4:] == ["0.00", "11.31", "-8.00 to 8.00", "1.00"]
    assert cells(lines[-1]) == ["mean of the eight rows", "4.50", "2.50", "3.50", "1.41", "2.50 to 4.50", "1.00"]


def test_table1_seeds_refuses_missing_files_and_rows_out_of_order(tmp_path):
    proc = run("table1_seeds.py", str(tmp_path / "nope.json"))
    assert proc.returncode == 2 and "no such file" in proc.stderr and "nope.json" in proc.stderr
    good = table1(tmp_path / "good.json", [1] * 8)
    bad = table1(tmp_path / "bad.json", [1] * 8)
    rows = json.loads(bad.read_text())["table"]
    bad.write_text(json.dumps({"table": rows[::-1]}))
    proc = run("table1_seeds.py", str(good), str(bad))
    assert proc.returncode == 2 and "not in the order" in proc.stderr


def test_table1_summary_splits_training_and_held_out_designs():
    proc = run("table1_summary.py")
    assert proc.returncode == 0, proc.stderr
    shipped = json.loads((RESULTS / "table1" / "shipped.json").read_text())["table"]
    seen = sum(r["controller"] for r in shipped if r["designs"] == "seen") / 4
    unseen = sum(r["controller"] for r in shipped if r["designs"] == "unseen") / 4
    lines = proc.stdout.splitlines()
    assert cells(lines[2])[0] == "tripod" and cells(lines[3])[0] == "`shipped`"
    assert cells(lines[3])[2:4] == [f"{seen:.2f}", f"{unseen:.2f}"]
    assert {cells(line)[0] for line in lines[3:]} == {f"`{p.stem}`" for p in (RESULTS / "table1").glob("*.json")}


def test_table1_summary_refuses_a_file_that_is_not_a_table(tmp_path):
    junk = tmp_path / "junk.json"
    junk.write_text(json.dumps({"rows": []}))
    proc = run("table1_summary.py", str(junk))
    assert proc.returncode == 2 and "junk.json" in proc.stderr and "not a Table 1 file" in proc.stderr


def test_the_page_shows_the_ablation_table_that_ablations_csv_gives():
    proc = run("ablations.py")
    assert proc.returncode == 0, proc.stderr
    table = proc.stdout.strip()
    assert table.count("\n") + 1 == 2 + len(list(csv.DictReader((RESULTS / "ablations.csv").open())))
    assert table in PAGE.read_text()


def test_ablations_refuses_a_row_whose_effect_its_figures_do_not_give(tmp_path):
    rows = list(csv.DictReader((RESULTS / "ablations.csv").open()))
    measured = next(i for i, row in enumerate(rows) if row["table1_mean_m"])
    rows[measured]["effect_table1_mean_m"] = "+9.99"
    bad = tmp_path / "ablations.csv"
    with bad.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    proc = run("ablations.py", str(bad))
    assert proc.returncode == 2
    assert f"row {measured + 1}" in proc.stderr and "effect_table1_mean_m" in proc.stderr and "+9.99" in proc.stderr


def test_every_kept_result_file_is_cited_by_the_docs_and_every_cited_file_exists():
    """docs/results.md, or the topic page it links to (docs/*.md), cites every data file under results/."""
    pages = [PAGE.read_text()] + [p.read_text() for p in sorted(PAGE.parent.glob("*.md")) if p != PAGE]
    docs = "\n".join(pages)
    readme = (ROOT / "README.md").read_text()
    kept = {p.relative_to(ROOT).as_posix() for p in RESULTS.rglob("*")
            if p.is_file() and p.suffix in {".json", ".csv"}}
    # a page may cite a family of files by a pattern, e.g. results/paper-trials/curb-hexapod-*.json
    patterns = set(re.findall(r"(?<![\w/])results/[\w./*-]+\.(?:json|csv)", docs))
    uncited = sorted(p for p in kept if not any(fnmatch.fnmatchcase(p, pattern) for pattern in patterns))
    assert kept and not uncited, uncited
    for text in (*pages, readme):
        for cited in set(re.findall(r"(?<![\w/*])results/[\w./-]+\.(?:json|csv|py)(?![\w*])", text)):
            assert (ROOT / cited).is_file(), cited


def test_the_page_shows_the_seed_and_summary_tables_that_the_kept_files_give():
    page = PAGE.read_text()
    summary = run("table1_summary.py")
    assert summary.returncode == 0, summary.stderr
    assert summary.stdout.strip() in page
    seeds = re.search(r"`python results/table1_seeds.py\s+((?:results/\S+\.json\s*)+)`", page)
    assert seeds, "the page names the files of its seed table"
    proc = run("table1_seeds.py", *[str(ROOT / name) for name in seeds.group(1).split()])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() in page


def test_ppo_vs_mbrl_compares_at_equal_steps_and_wall_time_and_plots(tmp_path):
    ppo = tmp_path / "ppo.csv"
    ppo.write_text("steps,wall_s,curriculum_cm,check_distance,dist_2cm,dist_10cm\n0,0,0,0,0.1,0.0\n"
                   "30000,100,0,1.0,1.5,0.5\n60000,200,2,2.0,3.0,1.0\n")
    mbrl = tmp_path / "metrics.csv"
    mbrl.write_text("iteration,data_transitions,seconds_total,eval_distance,curriculum_height_cm\n"
                    "1,10000,60,0.5,0\n2,50000,60,2.5,2\n3,90000,60,4.0,4\n4,130000,60,5.0,6\n")
    png = tmp_path / "plot.png"
    proc = run("ppo_vs_mbrl.py", str(ppo), str(mbrl), "--mbrl-final", "2.5", "--png", str(png))
    assert proc.returncode == 0, proc.stderr
    rows = {cells(line)[0]: cells(line) for line in proc.stdout.splitlines() if line.startswith("| ")}
    assert rows["PPO, last evaluation"][1:3] == ["60,000", "200"]
    assert rows["MBRL at the same steps (iteration 2)"][1] == "50,000"  # the last iteration within 60k steps
    assert rows["MBRL at the same wall time (iteration 3)"][2] == "180"  # 3 × 60 s <= 200 s
    assert "PPO reached the MBRL policy's 2.50 m at 2 cm after 60,000 steps" in proc.stdout
    assert png.stat().st_size > 10_000
    assert run("ppo_vs_mbrl.py", str(mbrl), str(mbrl)).returncode == 2
    # another MBRL run drawn beside the budget-defining one; a malformed one is refused in one line
    assert run("ppo_vs_mbrl.py", str(ppo), str(mbrl), "--mbrl-curve", f"today={mbrl}", "--png",
               str(png)).returncode == 0
    bad = run("ppo_vs_mbrl.py", str(ppo), str(mbrl), "--mbrl-curve", str(mbrl))
    assert bad.returncode == 2 and "expected LABEL=METRICS.csv" in bad.stderr


def test_table1_recipes_gives_each_arms_spread_the_shipped_seed_and_the_tripod_from_a_sweep(tmp_path):
    sweep = tmp_path / "sweep"
    (sweep / "trials").mkdir(parents=True)
    (sweep / "sweep.json").write_text(json.dumps({"arms": [{"name": "a"}, {"name": "b"}], "seeds": [0, 1, 2]}))
    names = {"seen": ["d1"], "unseen": ["d2"]}
    terrains = {"seen": ["t1"], "unseen": ["t2"]}
    figures = {("a", 0): 1.0, ("a", 1): 2.0, ("a", 2): 3.0, ("b", 2): 4.0}  # b has one seed so far
    for (arm, seed), value in figures.items():
        rows = [{"designs": d, "terrains": t, "height_cm": h, "design_names": names[d], "terrain_names": terrains[t],
                 "controller": value} for t in ("seen", "unseen") for d in ("seen", "unseen") for h in (2.0, 10.0)]
        folder = sweep / "trials" / f"{arm}-s{seed}"
        folder.mkdir()
        (folder / "table1.json").write_text(json.dumps({"table": rows}))
    cells_ = [{"design": d, "terrain": t, "height_cm": h, "distances": [2.0, 2.0]}
              for d in ("d1", "d2") for t in ("t1", "t2") for h in (2.0, 10.0)]
    (sweep / "baseline.json").write_text(json.dumps({"cells": cells_}))
    proc = run("table1_recipes.py", str(sweep))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert cells(lines[0])[1:5] == ["`a` mean ± sd (n=3)", "`a-s2`", "`b` mean ± sd (n=1)", "`b-s2`"]
    first = cells(lines[2])
    assert first[:8] == ["seen designs, seen terrains, 2 cm", "2.00 ± 1.00", "3.00", "4.00", "4.00", "2.00", "1.00×",
                         "2.00×"] and first[8] == "1.11×"
    assert cells(lines[-1])[0] == "Table 1 mean (its eight rows)" and cells(lines[-1])[-1] == "1.25×"


def test_the_learner_page_shows_the_curriculum_stalls_that_the_sweeps_metrics_give(tmp_path):
    page = (ROOT / "docs" / "broad-training.md").read_text()
    named = re.findall(r"`python results/broad/curriculum_stalls.py\s+(\S+)`", page)
    assert named, "the page names the sweep of each stall table"
    for sweep in named:
        proc = run("broad/curriculum_stalls.py", str(ROOT / sweep))
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() in page, sweep
    assert run("broad/curriculum_stalls.py", str(tmp_path)).returncode == 2  # not a sweep folder: one line, exit 2


def test_the_learner_page_shows_the_model_climb_tables_of_the_kept_files():
    page = (ROOT / "docs" / "broad-training.md").read_text()
    named = re.findall(r"`python results/broad/model_climb.py --from\s+(\S+)`", page)
    assert named, "the page names the kept file of each model-climb table"
    for kept in named:
        proc = run("broad/model_climb.py", "--from", str(ROOT / kept))
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() in page and proc.stdout.count("\n") >= 3, kept


def test_curriculum_stalls_reads_the_highest_level_and_the_checks_there(tmp_path):
    sweep = tmp_path / "sweep"
    folder = sweep / "trials" / "a-s0"
    folder.mkdir(parents=True)
    (sweep / "sweep.json").write_text(json.dumps({"arms": [{"name": "a"}, {"name": "b"}], "seeds": [0]}))
    (folder / "table1.json").write_text("{}")
    (folder / "metrics.csv").write_text("iteration,curriculum_height_cm,eval_distance\n1,0,3.0\n2,2,2.5\n"
                                        "3,4,1.0\n4,4,1.4\n5,4,2.0\n")
    (sweep / "trials" / "b-s0").mkdir()  # still running: no table1.json, left out
    proc = run("broad/curriculum_stalls.py", str(sweep))
    assert proc.returncode == 0, proc.stderr
    rows = [cells(line) for line in proc.stdout.splitlines() if line.startswith("| a-") or line.startswith("| b-")]
    assert rows == [["a-s0", "4", "3", "3", "1.40 / 2.00"]]


def test_es_refine_climbs_a_toy_objective_from_antithetic_ranks():
    """The refinement script's update (centered ranks of antithetic pairs, then its Adam ascent step): on
    -|theta - target|^2 in
    40 dimensions, 150 steps of 8 pairs must close most of the gap, and ranks stay in [-0.5, 0.5]."""
    import numpy as np
    import torch

    es = load_script("finetune/es_refine.py")
    ranks = es.centered_ranks(np.array([3.0, -1.0, 10.0, 0.5]))
    assert np.allclose(ranks, [1 / 6, -0.5, 0.5, -1 / 6])
    rng = np.random.default_rng(0)
    target = rng.standard_normal(40)
    theta, sigma = np.zeros(40), 0.1
    moved = torch.zeros(40, dtype=torch.float64, requires_grad=True)
    adam = torch.optim.Adam([moved], lr=0.05)
    start = np.linalg.norm(theta - target)
    for _ in range(150):
        noise = rng.standard_normal((8, 40))
        members = [theta + s * sigma * e for e in noise for s in (1, -1)]
        fitness = np.array([-np.sum((m - target) ** 2) for m in members])
        theta = es.adam_ascent(adam, moved, es.es_gradient(fitness, noise, sigma)).copy()
    assert np.linalg.norm(theta - target) < 0.25 * start


def test_the_page_shows_the_finetune_tables_that_the_kept_files_give(tmp_path):
    named = re.findall(r"`python (results/finetune/finetune_table\.py [^`]+)`", PAGE.read_text())
    assert named, "the page names the command of each fine-tune table"
    for command in named:
        args = [str(ROOT / a) if a.startswith("results/") else a for a in command.split()[1:]]
        proc = run("finetune/finetune_table.py", *args)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() in PAGE.read_text() and proc.stdout.count("\n") >= 3, command
    missing = run("finetune/finetune_table.py", str(tmp_path), "wlllwl")
    assert missing.returncode == 2 and "finetune_table:" in missing.stderr and "Traceback" not in missing.stderr


def test_finetune_ratios_that_round_across_the_target_keep_a_third_decimal():
    module = load_script("finetune/finetune_table.py")
    assert module.TARGET_RATIO == 1.3
    assert module.ratio_text(1.2986) == "1.299×"  # a miss that two decimals would show as 1.30
    assert module.ratio_text(1.3004) == "1.30×"
    assert module.ratio_text(1.42) == "1.42×" and module.ratio_text(1.14) == "1.14×"


def test_the_paired_finetune_table_gives_each_seeds_difference_between_two_recipes(tmp_path):
    import numpy as np
    from scipy import stats

    module = load_script("finetune/finetune_table.py")

    def write(folder, stem, name, far, near, controller="policy"):
        folder.mkdir(parents=True, exist_ok=True)
        rows = [{"height_cm": h, "mean": m, "passed_mean": 0.0, "controller": controller}
                for h, m in ((2.0, near), (10.0, far))]
        (folder / f"{stem}-{name}.json").write_text(json.dumps(rows))
        if name == "finetuned":
            (folder / f"{stem}-time.txt").write_text("fine-tune wall time: 300 s\n")

    # Recipe A goes 1.4, 1.2, 1.5 m at 10 cm on seeds 0-2 and recipe B 1.2, 1.29, 1.2 m.
    for arm, far in (("a", (1.4, 1.2, 1.5)), ("b", (1.2, 1.29, 1.2))):
        write(tmp_path / arm, "lllnll-stairs", "zero-shot", 0.9, 1.6, "zero")
        write(tmp_path / arm, "lllnll-stairs", "tripod", 1.0, 3.8, "tripod")
        write(tmp_path / arm, "lllnll-stairs", "demonstrator", 1.0, 2.0, "tripod:lift=0.1")
        for seed, distance in enumerate(far):
            tag = "" if seed == 0 else f"-s{seed}"
            write(tmp_path / arm / ("" if seed == 0 else "seeds"), f"lllnll-stairs{tag}", "finetuned", distance, 2.0)
    text = module.paired_table(tmp_path / "a" / "seeds", tmp_path / "b" / "seeds", ["lllnll"], [0, 1, 2])
    row = text.splitlines()[2]
    differences = np.array([0.2, -0.09, 0.3])
    mean, half = differences.mean(), stats.t.ppf(0.975, 2) * differences.std(ddof=1) / np.sqrt(3)
    assert f"+0.14 ({mean - half:+.2f} to {mean + half:+.2f}), can't tell at 95 %" in row
    assert "| 1.37 / 1.23 |" in row and "+0.00 (+0.00 to +0.00)" in row  # 2 cm: the same on every seed
    assert row.endswith("| 2 of 3 / 0 of 3 |")  # A meets the target (>= 1.3x the tripod's 1.0 m) on seeds 0 and 2
    unseeded = run("finetune/finetune_table.py", str(tmp_path / "a"), "lllnll", "--against", str(tmp_path / "b"))
    assert unseeded.returncode == 2 and "--against" in unseeded.stderr and unseeded.stdout == ""


def test_the_page_shows_the_gait_grid_tables_of_the_kept_files():
    named = re.findall(r"`python results/finetune/gait_grid\.py --from\s+(\S+)`", PAGE.read_text())
    assert named, "the page names the kept file of each gait-grid table"
    for kept in named:
        proc = run("finetune/gait_grid.py", "--from", str(ROOT / kept))
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() in PAGE.read_text() and proc.stdout.count("\n") >= 6, kept
