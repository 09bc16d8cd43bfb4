"""A sweep's report: per arm the mean, sd and 95 % interval over seeds of the Table 1 mean and of every row; per
arm against the first, the seed-paired difference with its interval and a verdict; and a plot of every seed.

Beside the distances, the breadth figures (``breadth GROUP, TERRAIN, H cm``): per design group, terrain and
height, the share of the group's designs on which a trial's policy went at least as far as the baseline; they are
summarised and paired over seeds like the distances, as shares (0-1). And the climbs (``passed GROUP, TERRAIN,
10 cm``): features passed per episode at 10 cm, beside the baseline's on the same terrain draws.

Each arm's training time (minutes from a trial's start to its selected policy, from the run's ``progress.json``;
a resumed run counts from its resume) is given as median and range, beside the figures, not judged.

``report.json`` holds it all (the evidence a recipe change cites), ``report.md`` is the same for reading, and
``report.png`` shows per arm each seed's Table 1 mean and held-out-design 10 cm rows as points beside the arm's
mean and 95 % interval.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from modbot import files
from modbot.sweep.decide import DecisionRule, decide, explain
from modbot.sweep.figures import CLIMB_HEIGHT_CM, MEAN, breadth_key, climb_key, row_key
from modbot.sweep.spec import SweepSpec, load_spec, trial_dir
from modbot.sweep.stats import LEVEL, paired, summarise
from modbot.sweep.trial import BASELINE, TABLE, read_json, table1_mean, write_json_atomic
from modbot.train.run_log import RESUMED_WITH_TIME

REPORT_JSON, REPORT_MD, REPORT_PNG = "report.json", "report.md", "report.png"


def climb_figures(table: dict, baseline_cells: list[dict] = ()) -> tuple[dict[str, float], dict[str, float]]:
    """Features passed per episode (stair risers, curbs, blocks) at ``CLIMB_HEIGHT_CM`` on each terrain, averaged
    over every episode of a design group (Table 1's seen and unseen designs, each extra group): the trial's policy
    as ``passed GROUP, TERRAIN, 10 cm``, and the baseline on the same terrain draws (``baseline_cells``, the
    sweep's ``baseline.json``) under the same names. -> (policy figures, baseline figures)."""
    groups: dict[str, set[str]] = {}
    for row in table["table"] + table.get("extra", []):
        if "design_names" in row:
            groups.setdefault(row["designs"], set(row["design_names"]))
    policy_cells = [c for c in table.get("cells", []) if c.get("controller") == table.get("controller")]
    out: tuple[dict[str, float], dict[str, float]] = ({}, {})
    for figures, cells in zip(out, (policy_cells, baseline_cells)):
        for group, names in groups.items():
            for terrain in dict.fromkeys(c["terrain"] for c in cells):
                passed = [x for c in cells if c["design"] in names and c["terrain"] == terrain
                          and float(c["height_cm"]) == CLIMB_HEIGHT_CM for x in c.get("passed", [])]
                if passed:
                    figures[climb_key(group, terrain)] = float(np.mean(passed))
    return out


def collect(spec: SweepSpec, sweep_dir: Path) -> tuple[dict, list[str], list[str], list[str], list[str], dict]:
    """-> ({arm: {seed: {figure: value}}}, Table 1's row names in order, the extra rows' names, the breadth
    figures' names, the climb figures' names, {climb figure: the baseline's value}) over the trials that have a
    table."""
    figures: dict[str, dict[int, dict[str, float]]] = {a.name: {} for a in spec.arms}
    rows: list[str] = []
    extra: list[str] = []
    shares: list[str] = []
    climbs: list[str] = []
    baseline_climbs: dict[str, float] = {}
    baseline_cells = (read_json(sweep_dir / BASELINE) or {}).get("cells", [])
    for arm, seed in spec.trials():
        table = read_json(trial_dir(sweep_dir, arm, seed) / TABLE)
        if table is None:
            continue
        values = {MEAN: table1_mean(table)}
        ours, theirs = climb_figures(table, baseline_cells)
        values.update(ours)
        climbs += [k for k in ours if k not in climbs]
        baseline_climbs.update(theirs)
        for names, source in ((rows, table["table"]), (extra, table.get("extra", []))):
            for row in source:
                key = row_key(row)
                values[key] = float(row["controller"])
                if key not in names:
                    names.append(key)
        for figure in table.get("breadth", []):  # absent from tables written before breadth was measured
            key = breadth_key(figure)
            values[key] = float(figure["share"])
            if key not in shares:
                shares.append(key)
        figures[arm][seed] = values
    return figures, rows, extra, shares, climbs, baseline_climbs


def _time_lost_at_resume(run: Path) -> bool:
    try:
        rows = list(csv.reader((run / "events.csv").read_text(encoding="utf-8").splitlines()))
    except OSError:
        return False
    return any(len(r) >= 4 and r[2] == "resumed" and RESUMED_WITH_TIME not in r[3] for r in rows)


def training_minutes(spec: SweepSpec, sweep_dir: Path) -> dict[str, dict]:
    """{arm: {"values": {seed: minutes}, "median", "min", "max"}} over the trials whose training is done: the
    wall time of the training and its final selection, as the run's progress file last recorded it. A run resumed
    by a version that did not yet carry the time of the work kept across the resume (its ``resumed`` event does
    not say how much) recorded only the time since then, and is left out."""
    out = {}
    for arm in spec.arms:
        values = {}
        for seed in spec.seeds:
            run = trial_dir(sweep_dir, arm.name, seed)
            progress = read_json(run / "progress.json") or {}
            if progress.get("status") == "done" and "elapsed_s" in progress and not _time_lost_at_resume(run):
                values[str(seed)] = float(progress["elapsed_s"]) / 60.0
        times = list(values.values())
        out[arm.name] = {"values": values, "median": float(np.median(times)) if times else None,
                         "min": min(times, default=None), "max": max(times, default=None)}
    return out


def held_out_rows(rows: list[str], height_cm: float = 10.0) -> list[str]:
    return [r for r in rows if r.startswith("unseen designs") and r.endswith(f", {height_cm:g} cm")]


def build_report(sweep_dir: str | Path) -> dict:
    """Read every finished trial of the sweep in ``sweep_dir`` and write report.json, report.md and report.png."""
    sweep_dir = Path(sweep_dir)
    spec = load_spec(sweep_dir)
    figures, rows, extra, shares, climbs, baseline_climbs = collect(spec, sweep_dir)
    names = [MEAN] + rows + extra + shares + climbs
    reference = spec.arms[0].name
    per_arm = {}
    for arm in spec.arms:
        seeds = sorted(figures[arm.name])
        per_arm[arm.name] = {
            "set": arm.set, "seeds": seeds,
            "figures": {n: {**summarise([figures[arm.name][s][n] for s in seeds if n in figures[arm.name][s]]),
                            "values": {str(s): figures[arm.name][s].get(n) for s in seeds}} for n in names}}
    comparisons = {}
    for arm in spec.arms[1:]:
        comparisons[arm.name] = {
            n: paired({s: v[n] for s, v in figures[arm.name].items() if n in v},
                      {s: v[n] for s, v in figures[reference].items() if n in v}) for n in names}
    decisions = {} if spec.decide is None else {
        arm.name: decide(spec.decide, figures[arm.name], figures[reference], spec.seeds) for arm in spec.arms[1:]}
    missing = [f"{a}-s{s}" for a, s in spec.trials() if s not in figures[a]]
    report = {"sweep": sweep_dir.name, "config": spec.config, "set": spec.set, "level": LEVEL,
              "arms": [a.name for a in spec.arms], "reference": reference, "seeds": spec.seeds,
              "eval": spec.eval.model_dump(mode="json"), "rows": names, "breadth": shares, "climbs": climbs,
              "baseline_climbs": baseline_climbs,
              "held_out_10cm": held_out_rows(rows),
              "missing_trials": missing, "per_arm": per_arm, "against_reference": comparisons,
              "rule": None if spec.decide is None else spec.decide.model_dump(), "decisions": decisions,
              "training_minutes": training_minutes(spec, sweep_dir)}
    write_json_atomic(sweep_dir / REPORT_JSON, report)
    _write_text(sweep_dir / REPORT_MD, markdown(report))
    plot(report, sweep_dir / REPORT_PNG)
    return report


def _write_text(path: Path, text: str) -> None:
    files.write_text(path, text)


def _m(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f}"


def _ci(ci: list[float] | None) -> str:
    return "–" if ci is None else f"[{ci[0]:.2f}, {ci[1]:.2f}]"


def _names(figures: list[str]) -> str:
    return ", ".join(f"`{name}`" for name in figures)


def markdown(report: dict) -> str:
    level = f"{report['level']:.0%}".replace("%", " %")
    p = report["eval"]
    lines = [f"# Sweep `{report['sweep']}`", "",
             f"Base config `{report['config']}`" + (f" with {', '.join(f'`{s}`' for s in report['set'])}"
                                                    if report["set"] else "")
             + f"; seeds {', '.join(map(str, report['seeds']))}; evaluation: {p['episodes']} episode(s) × "
             f"{p['steps']} steps per cell (eval seed {p['seed']}; terrain: "
             f"{'each episode its own evaluation draw' if p.get('terrain_draw') == 'episode' else 'one instance'}"
             f"). Distances in metres; breadth figures are shares of a group's designs where the policy goes at least "
             f"as far as the baseline (0-1); `passed` figures are features passed per episode at 10 cm; intervals are "
             f"{level} t intervals over seeds (a difference that is the same on every seed is decided by the exact "
             f"sign test, which takes six seeds at 95 %).", ""]
    if report["missing_trials"]:
        lines += [f"Not finished (left out): {', '.join(report['missing_trials'])}.", ""]
    if report.get("rule"):
        rule = DecisionRule(**report["rule"])
        lines += ["## The decision rule", "",
                  f"Written before the trials ran (the sweep file's `decide`): an arm replaces `{report['reference']}` "
                  f"when, over all planned seeds, its seed-paired gain in the mean of {_names(rule.gain)} is above "
                  f"zero at {level}" + (f", and none of {_names(rule.guard)} has its paired interval wholly below "
                                       f"{rule.guard_floor:+.2f}" if rule.guard else "") + ".", ""]
        lines += [f"- {explain(arm, report['reference'], result, rule)}" for arm, result in report["decisions"].items()]
        lines.append("")
    lines += ["## Verdicts against " + f"`{report['reference']}`", ""]
    if not report["against_reference"]:
        lines.append("One arm only: nothing to compare.")
    for arm, figures in report["against_reference"].items():
        at_10cm = [b for b in report.get("breadth", []) if b.endswith(", 10 cm")]
        stairs = [c for c in report.get("climbs", []) if ", stairs, " in c]
        for name in [MEAN, *report["held_out_10cm"], *at_10cm, *stairs]:
            d = figures[name]
            unit = "" if name.startswith("breadth ") else " risers" if name.startswith("passed ") else " m"
            lines.append(f"- **{arm}** − {report['reference']}, {name}: {_m(d['mean'])}{unit}, {level} interval "
                         f"{_ci(d['ci'])} over {d['n']} paired seeds: **{d['verdict']}**")
    lines += ["", "## Per arm (mean, sd, interval over seeds)", "",
              "| figure | " + " | ".join(f"{a} (n={report['per_arm'][a]['figures'][MEAN]['n']})"
                                       for a in report["arms"]) + " |",
              "|---" * (len(report["arms"]) + 1) + "|"]
    for name in report["rows"]:
        cells = []
        for arm in report["arms"]:
            s = report["per_arm"][arm]["figures"][name]
            cells.append(f"{_m(s['mean'])} ± {_m(s['sd'])} {_ci(s['ci'])}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    times = report.get("training_minutes", {})
    if any(t["values"] for t in times.values()):
        lines += ["", "Training time (training and final selection, minutes): " + "; ".join(
            f"{arm} median {t['median']:.1f} ({t['min']:.1f}–{t['max']:.1f}, n={len(t['values'])})"
            for arm, t in times.items() if t["values"]) + "."]
    climbs = report.get("baseline_climbs", {})
    if climbs:
        lines += ["", "The baseline on the same terrain draws (the same for every trial), features passed per "
                  "episode: " + "; ".join(f"{name[len('passed '):]} {value:.2f}" for name, value in climbs.items())
                  + "."]
    if report["against_reference"]:
        lines += ["", f"## Seed-paired differences against `{report['reference']}`", "",
                  "| figure | " + " | ".join(report["against_reference"]) + " |",
                  "|---" * (len(report["against_reference"]) + 1) + "|"]
        for name in report["rows"]:
            cells = [f"{_m(f[name]['mean'])} {_ci(f[name]['ci'])} {f[name]['verdict']}"
                     for f in report["against_reference"].values()]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "## Every seed", "", "| arm | seed | " + " | ".join(report["rows"]) + " |",
              "|---" * (len(report["rows"]) + 2) + "|"]
    for arm in report["arms"]:
        figures = report["per_arm"][arm]["figures"]
        for seed in report["per_arm"][arm]["seeds"]:
            lines.append(f"| {arm} | {seed} | " + " | ".join(_m(figures[n]["values"][str(seed)])
                                                           for n in report["rows"]) + " |")
    return "\n".join(lines) + "\n"


def plot(report: dict, path: Path) -> None:
    """One panel per figure (Table 1 mean, then the held-out 10 cm rows): per arm every seed as a point, and the
    arm's mean with its interval as a bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [MEAN, *report["held_out_10cm"]]
    arms = report["arms"]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 + 1.1 * len(arms) * len(panels), 3.8), squeeze=False)
    for ax, name in zip(axes[0], panels):
        for i, arm in enumerate(arms):
            s = report["per_arm"][arm]["figures"][name]
            values = [v for v in s["values"].values() if v is not None]
            offsets = [(k - (len(values) - 1) / 2) * 0.06 for k in range(len(values))]
            ax.scatter([i - 0.15 + o for o in offsets], values, s=18, color="tab:gray", zorder=3,
                       label="one seed" if i == 0 else None)
            if s["mean"] is not None:
                lo, hi = s["ci"] if s["ci"] is not None else (s["mean"], s["mean"])
                ax.errorbar([i + 0.15], [s["mean"]], yerr=[[s["mean"] - lo], [hi - s["mean"]]], fmt="o",
                            color="tab:blue", capsize=4, zorder=4,
                            label=f"mean, {report['level']:.0%} interval" if i == 0 else None)
        ax.set_xticks(range(len(arms)), arms, rotation=20)
        ax.set_xlim(-0.6, len(arms) - 0.4)
        ax.set_title(name if name == MEAN else name.replace(", ", "\n", 1), fontsize=9)
        ax.set_ylabel("distance (m)")
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(f"sweep {report['sweep']}", fontsize=10)
    fig.tight_layout()
    image = io.BytesIO()
    fig.savefig(image, dpi=110, format="png")
    plt.close(fig)
    files.write_bytes(path, image.getvalue())
