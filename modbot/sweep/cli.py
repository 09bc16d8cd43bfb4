"""``modbot sweep``: train every arm on every seed on Ray, evaluate each trial with Table 1's protocol, report."""

from __future__ import annotations

import argparse
from pathlib import Path



def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--file", metavar="SWEEP.yaml", help="a sweep file: config, set, arms, seeds, eval (options "
                   "given on the command line take precedence)")
    p.add_argument("--config", help="base preset (smoke, paper, learn-check, ...) or YAML file (default: paper)")
    p.add_argument("--set", action="append", default=None, metavar="FIELD=VALUE",
                   help="override of the base config for every arm; repeatable")
    p.add_argument("--arm", action="append", default=None, metavar="NAME[:FIELD=VALUE,...]",
                   help="an arm: a name and its overrides against the base, e.g. --arm base --arm wide:designs=wide; "
                   "the first arm is the reference the others are paired against; repeatable")
    p.add_argument("--seeds", help="seeds every arm runs on: a range or list, e.g. 0-5 or 0,2,4 (default: 0-1)")
    p.add_argument("--out", metavar="DIR", help="the sweep's folder, e.g. sweeps/wide-vs-paper; running the same "
                   "command again resumes unfinished trials there and skips finished ones")
    p.add_argument("--address", default=None, metavar="ADDRESS",
                   help="Ray cluster to run on: auto (the one `ray start --head` runs here), HOST:6379 or "
                   "ray://HOST:10001 (default: start Ray locally with this machine's cores)")
    p.add_argument("--workers-per-trial", type=int, default=1, metavar="N",
                   help="simulation worker processes (and Ray CPUs) per trial; trials at once = CPUs / N (default 1)")
    p.add_argument("--eval-design", action="append", default=None, metavar="GROUP",
                   help="also evaluate each trial on this design group (e.g. val), rows of its own; repeatable")
    p.add_argument("--eval-episodes", type=int, default=None, help="episodes per cell of the evaluation (default 10)")
    p.add_argument("--eval-steps", type=int, default=None, help="control steps per episode (default 200)")
    p.add_argument("--eval-seed", type=int, default=None, help="seed of the evaluation starts (default 0)")
    p.add_argument("--eval-terrain-draw", choices=["fixed", "episode"], default=None,
                   help="fixed: each row on the instance of the eval seed (the paper's protocol, the default); "
                   "episode: each episode its own evaluation draw, never used by training or selection")
    p.add_argument("--reuse", action="append", metavar="DIR", default=None,
                   help="another sweep folder: its finished trials of the same recipe, seed and protocol are copied "
                        "instead of trained again; repeatable")
    p.add_argument("--report-only", metavar="DIR", help="rebuild DIR's report from its finished trials; run nothing")


def spec_from_args(args: argparse.Namespace):
    """The sweep the options ask for, or the stored one when only ``--out`` names an existing sweep."""
    from modbot.sweep.spec import SPEC_FILE, build_spec, load_spec, parse_arm, parse_seeds, read_sweep_file, reconcile

    out = Path(args.out)
    fields = read_sweep_file(args.file) if args.file else {}
    given = any(v is not None for v in (args.file, args.config, args.arm, args.seeds, args.set, args.reuse))
    if not given and (out / SPEC_FILE).exists():
        return load_spec(out)  # `modbot sweep --out DIR` resumes DIR as it was started
    if args.config is not None:
        fields["config"] = args.config
    fields.setdefault("config", "paper")
    if args.set is not None:
        fields["set"] = args.set
    if args.arm is not None:
        fields["arms"] = [parse_arm(a) for a in args.arm]
    if args.seeds is not None:
        fields["seeds"] = parse_seeds(args.seeds)
    fields.setdefault("seeds", [0, 1])
    protocol = dict(fields.get("eval") or {})
    for key, value in (("episodes", args.eval_episodes), ("steps", args.eval_steps), ("seed", args.eval_seed),
                       ("extra_designs", args.eval_design), ("terrain_draw", args.eval_terrain_draw)):
        if value is not None:
            protocol[key] = value
    fields["eval"] = protocol
    if args.reuse is not None:
        fields["reuse"] = args.reuse
    fields.setdefault("arms", [])
    spec = build_spec(fields)
    if (out / SPEC_FILE).exists():
        spec = reconcile(load_spec(out), spec, out)
    return spec


def run(args: argparse.Namespace) -> int:
    from modbot.sweep.report import REPORT_JSON, REPORT_MD, REPORT_PNG, build_report
    from modbot.sweep.spec import SweepError, save_spec

    if args.report_only:
        report = build_report(args.report_only)
        _print_verdicts(report)
        print(f"wrote {Path(args.report_only) / REPORT_JSON}, {REPORT_MD}, {REPORT_PNG}")
        return 0
    if not args.out:
        raise SweepError("modbot sweep needs --out DIR (the sweep's folder) or --report-only DIR")
    if args.workers_per_trial < 1:
        raise SweepError(f"--workers-per-trial {args.workers_per_trial}: allowed: 1 or more")
    for name, value in (("--eval-episodes", args.eval_episodes), ("--eval-steps", args.eval_steps)):
        if value is not None and value < 1:
            raise SweepError(f"{name} {value}: allowed: 1 or more")
    spec = spec_from_args(args)
    from modbot.sweep.runner import run_sweep

    from modbot.sweep.reuse import reuse_trials

    out = Path(args.out)
    save_spec(spec, out)
    reuse_trials(spec, out, [Path(r) for r in spec.reuse])
    result = run_sweep(spec, out, address=args.address, workers_per_trial=args.workers_per_trial)
    report = build_report(out)
    _print_verdicts(report)
    print(f"wrote {out / REPORT_JSON}, {REPORT_MD}, {REPORT_PNG}")
    if result["failed"]:
        print(f"{len(result['failed'])} trial(s) failed: {', '.join(result['failed'])}; run the same command again "
              "to resume them")
        return 1
    return 0


def _print_verdicts(report: dict) -> None:
    from modbot.sweep.figures import MEAN

    for arm in report["arms"]:
        s = report["per_arm"][arm]["figures"][MEAN]
        ci = "" if s["ci"] is None else f", 95 % interval [{s['ci'][0]:.2f}, {s['ci'][1]:.2f}]"
        mean = "–" if s["mean"] is None else f"{s['mean']:.2f} m"
        print(f"{arm}: Table 1 mean {mean} over {s['n']} seeds{ci}")
    for arm, figures in report["against_reference"].items():
        d = figures[MEAN]
        ci = "no interval" if d["ci"] is None else f"[{d['ci'][0]:+.2f}, {d['ci'][1]:+.2f}]"
        mean = "–" if d["mean"] is None else f"{d['mean']:+.2f} m"
        print(f"{arm} vs {report['reference']}: {mean} ({ci}, {d['n']} paired seeds): {d['verdict']}")
    if report.get("rule"):
        from modbot.sweep.decide import DecisionRule, explain

        rule = DecisionRule(**report["rule"])
        for arm, result in report["decisions"].items():
            print("decision rule: " + explain(arm, report["reference"], result, rule))
