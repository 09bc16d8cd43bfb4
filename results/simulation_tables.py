"""The before/after tables of docs/simulation.md from the data files under results/simulation-v2/ and results/table1/.

    python results/simulation_tables.py                 # every table whose files exist
    python results/simulation_tables.py baseline        # one of: baseline, table1, speed, slip, contact, step
    python results/simulation_tables.py --root DIR ...  # the same files under DIR instead of results/

Every table is Markdown. A table whose files are missing is skipped with a note on stderr; a file that is not what
its table reads stops the script with a one-line error naming it (exit code 2).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent


class BadFile(Exception):
    pass


def load(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise BadFile(f"{path}: cannot read it as JSON ({err.__class__.__name__})") from err


def need(*paths: Path) -> bool:
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        print(f"skipped: missing {', '.join(missing)}", file=sys.stderr)
    return not missing


def _cells(path: Path) -> dict:
    """``modbot eval --out`` rows (a list) or measure_simulation's ``baseline_table`` -> {(design, terrain, h): row}."""
    data = load(path)
    rows = data if isinstance(data, list) else data.get("baseline_table", {}).get("rows")
    if not isinstance(rows, list) or not rows:
        raise BadFile(f"{path}: no baseline rows in it")
    try:
        return {(r["design"], r["terrain"], float(r["height_cm"])): r for r in rows}
    except (KeyError, TypeError) as err:
        raise BadFile(f"{path}: a row without design/terrain/height_cm") from err


def baseline_table(columns: list[tuple[str, Path]]) -> str:
    """One row per design and terrain cell, one column per file: mean (flips)."""
    tables = [(name, _cells(p)) for name, p in columns]
    keys = [k for k in tables[0][1] if k[1] != "flat" or k[2] == 2.0]  # flat ground is the same at 2 and 10 cm
    lines = ["| design | terrain | " + " | ".join(f"{n} (m)" for n, _ in tables) + " |",
             "|---|---|" + "---|" * len(tables)]
    for k in keys:
        label = "flat" if k[1] == "flat" else f"{k[1]} {k[2]:g} cm"
        vals = []
        for _, t in tables:
            r = t.get(k)
            vals.append("–" if r is None else f"{r['mean']:.2f}" + (f" ({r['flipped']} flips)" if r["flipped"] else ""))
        lines.append(f"| {k[0]} | {label} | " + " | ".join(vals) + " |")
    means = []
    for _, t in tables:
        rows = [t[k] for k in keys if k in t]
        means.append(f"**{sum(r['mean'] for r in rows) / len(rows):.2f}**")
    lines.append("| mean of the cells | | " + " | ".join(means) + " |")
    return "\n".join(lines)


def table1(columns: list[tuple[str, Path]]) -> str:
    """Table 1 rows: the policy and the tripod of each file."""
    tables = []
    for name, p in columns:
        data = load(p)
        if not isinstance(data, dict) or not isinstance(data.get("table"), list):
            raise BadFile(f"{p}: not a `modbot compare --out` file (no table)")
        tables.append((name, data["table"]))
    head = "| designs | terrains | height | " + " | ".join(
        f"{n}: policy (m) | {n}: tripod (m) | {n}: ratio" for n, _ in tables) + " |"
    lines = [head, "|---|---|---|" + "---|---|---|" * len(tables)]
    for i, row in enumerate(tables[0][1]):
        cells = []
        for _, t in tables:
            r = t[i]
            cells.append(f"{r['controller']:.2f} ± {r['controller_std']:.2f} | {r['baseline']:.2f} | "
                         f"{r['controller'] / r['baseline']:.2f}×" if r["baseline"] else "–")
        lines.append(f"| {row['designs']} | {row['terrains']} | {row['height_cm']:g} cm | " + " | ".join(cells) + " |")
    means = []
    for _, t in tables:
        pol, base = sum(r["controller"] for r in t) / len(t), sum(r["baseline"] for r in t) / len(t)
        means.append(f"**{pol:.2f}** | {base:.2f} | {pol / base:.2f}×")
    lines.append("| mean of the rows | | | " + " | ".join(means) + " |")
    return "\n".join(lines)


def speed(columns: list[tuple[str, Path]]) -> str:
    lines = ["| simulator | controller | mean speed (m/s) | fastest episode (m/s) | flips |", "|---|---|---|---|---|"]
    for name, p in columns:
        for r in load(p).get("hexapod_flat_speed", []):
            lines.append(f"| {name} | {r['controller']} | {r['mean_speed_m_s']:.3f} | {r['fastest_episode_m_s']:.3f} | "
                         f"{r['flipped']} of {r['episodes']} |")
    return "\n".join(lines)


def slip(columns: list[tuple[str, Path]]) -> str:
    lines = ["| simulator | controller | slip ratio | tyre slip (m/s) | rim speed (m/s) | body speed (m/s) |",
             "|---|---|---|---|---|---|"]
    for name, p in columns:
        for r in load(p).get("wheel_slip_flat", []):
            lines.append(f"| {name} | {r['controller']} | {r['slip_ratio']:.3f} | {r['mean_slip_m_s']:.3f} | "
                         f"{r['mean_rim_speed_m_s']:.3f} | {r['mean_body_speed_m_s']:.3f} |")
    return "\n".join(lines)


def contact(columns: list[tuple[str, Path]]) -> str:
    lines = ["| physics step | terrain | penetration p95 (mm) | max (mm) | vertical accel. sd (m/s²) | flips | "
             "tripod distance (m) |", "|---|---|---|---|---|---|---|"]
    for name, p in columns:
        for r in load(p).get("contact", []):
            label = "flat" if r["terrain"] == "flat" else f"{r['terrain']} {r['height_cm']:g} cm"
            lines.append(f"| {name} | {label} | {r['penetration_p95_mm']:.2f} | {r['penetration_max_mm']:.2f} | "
                         f"{r['vertical_accel_std_m_s2']:.2f} | {r['flipped']} of {r['episodes']} | "
                         f"{r['mean_distance_m']:.2f} |")
    return "\n".join(lines)


def tables(root: Path) -> dict:
    sim = root / "simulation-v2"
    before, after, step = sim / "before", sim / "after", sim / "step"
    return {
        "baseline": lambda: need(before / "baseline.json", after / "baseline.json") and baseline_table(
            [("before", before / "baseline.json"), ("after", after / "baseline.json")]),
        "table1": lambda: need(root / "table1/shipped.json", after / "compare.json") and table1(
            [("before", root / "table1/shipped.json"), ("after", after / "compare.json")]),
        "speed": lambda: need(before / "measure.json", after / "measure.json") and speed(
            [("before", before / "measure.json"), ("after", after / "measure.json")]),
        "slip": lambda: need(before / "measure.json", after / "measure.json") and slip(
            [("before", before / "measure.json"), ("after", after / "measure.json")]),
        "contact": lambda: need(*(step / f"contact{d}-substeps{n}.json" for d in ("", "-wllllw") for n in (10, 5)))
        and contact([(f"{label}, {d or 'llllll'}", step / f"contact{'-' + d if d else ''}-substeps{n}.json")
                     for d in ("", "wllllw") for n, label in ((10, "1/120 s × 10"), (5, "1/60 s × 5"))]),
        "step": lambda: need(after / "baseline.json", step / "table-substeps5.json") and baseline_table(
            [("1/120 s × 10", after / "baseline.json"), ("1/60 s × 5", step / "table-substeps5.json")]),
    }


def main(argv: list[str]) -> int:
    root = ROOT
    if argv[:1] == ["--root"]:
        if len(argv) < 2 or not Path(argv[1]).is_dir():
            print(f"simulation_tables: --root {argv[1] if len(argv) > 1 else ''}: not a folder", file=sys.stderr)
            return 2
        root, argv = Path(argv[1]), argv[2:]
    known = tables(root)
    names = argv or list(known)
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"simulation_tables: unknown table {unknown[0]!r} (one of {', '.join(known)})", file=sys.stderr)
        return 2
    try:
        for n in names:
            text = known[n]()
            if text:
                print(f"### {n}\n\n{text}\n")
    except BadFile as err:
        print(f"simulation_tables: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
