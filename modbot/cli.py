"""``modbot``: the library's command line (designs, URDFs, terrains, evaluation, benchmarks)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from modbot import __version__
from modbot.files import check_output_path


def _cmd_designs(args: argparse.Namespace) -> int:
    from modbot.design.library import available, groups, resolve

    if args.check:
        from modbot.design.stability import check_design, format_report

        designs = resolve(args.check)
        print("\n".join(format_report(check_design(d)) for d in designs))
        return 0
    for name in available():
        design = resolve(name)[0]
        print(f"{name:<12} {design.to_string()}  {design.description}")
    for group, names in groups().items():
        print(f"group {group}: {' '.join(names)}")
    return 0


def _cmd_terrains(args: argparse.Namespace) -> int:
    from modbot.terrain import available_terrains, load_terrain_spec

    for name in available_terrains():
        spec = load_terrain_spec(name)
        print(f"{name:<12} {spec.type:<10} {spec.description}")
    return 0


def _cmd_urdf(args: argparse.Namespace) -> int:
    from modbot.design.library import resolve
    from modbot.design.urdf import write_urdf

    designs = resolve(args.design)
    if len(designs) != 1:
        raise ValueError(f"design {args.design!r} names {len(designs)} designs; `modbot urdf` writes one")
    out = check_output_path(args.output or f"{designs[0].to_string()}.urdf", "-o/--output")
    write_urdf(designs[0], out)
    print(f"wrote {out} ({designs[0].num_joints} actuated joints)")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from modbot.design.library import resolve_all
    from modbot.evaluate import (breadth, evaluate, format_breadth, format_table, refuse_designs_that_cannot_walk,
                                 write_json)
    from modbot.terrain import load_terrain_spec

    from modbot.paths import default_policy_spec

    designs = resolve_all(args.design)
    for terrain in args.terrain:
        load_terrain_spec(terrain)  # fail before any episode runs
    if args.controller is None:
        args.controller = default_policy_spec()
    _check_controller(args.controller, designs, "--controller")
    if args.breadth:
        if args.breadth == args.controller:
            raise ValueError(f"--breadth {args.breadth}: the baseline must differ from --controller")
        _check_controller(args.breadth, designs, "--breadth")
        if args.breadth == "tripod" or args.breadth.startswith("tripod:"):
            refuse_designs_that_cannot_walk(designs)  # before the controller's episodes are spent
    if args.out:
        check_output_path(args.out, "--out")
    protocol = dict(episodes=args.episodes, steps=args.steps, seed=args.seed, workers=args.workers,
                    progress=not args.quiet, ray=args.ray, blind=args.blind, terrain_draw=args.terrain_draw)
    rows = evaluate(args.controller, designs, args.terrain, args.height_cm, **protocol)
    figures = None
    if args.breadth:
        rows += evaluate(args.breadth, designs, args.terrain, args.height_cm, **protocol)
        figures = breadth(rows, args.controller, args.breadth)
    print(format_table(rows))
    if figures is not None:
        print(format_breadth(figures))
    if args.out:
        write_json(rows if figures is None else {"controller": args.controller, "baseline": args.breadth,
                                                 "terrain_draw": args.terrain_draw, "rows": rows,
                                                 "breadth": figures}, args.out)
        print(f"wrote {args.out}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from modbot.compare import compare, format_markdown, format_notes
    from modbot.design.library import resolve_all
    from modbot.evaluate import write_json
    from modbot.terrain import load_terrain_spec

    for terrain in args.seen_terrain + args.unseen_terrain:
        load_terrain_spec(terrain)
    seen, unseen = resolve_all(args.seen_design), resolve_all(args.unseen_design)
    _check_controller(args.controller, seen + unseen, "--controller")
    if not args.baseline_from:
        _check_controller(args.baseline, seen + unseen, "--baseline")
    if args.out:
        check_output_path(args.out, "--out")
    result = compare(args.controller, args.baseline, seen, unseen,
                     args.seen_terrain, args.unseen_terrain, args.height_cm, episodes=args.episodes,
                     steps=args.steps, seed=args.seed, workers=args.workers, progress=not args.quiet,
                     baseline_from=args.baseline_from, ray=args.ray, terrain_draw=args.terrain_draw)
    print(format_markdown(result))
    print(format_notes(result))
    if args.out:
        write_json(result, args.out)
        print(f"wrote {args.out}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from modbot.train.cli import run

    return run(args)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from modbot.sweep.cli import run

    return run(args)


def _cmd_table2(args: argparse.Namespace) -> int:
    from modbot.sweep.spec import parse_seeds
    from modbot.table2 import REPORT_JSON, REPORT_MD, format_table, run_table2

    report = run_table2(args.config, args.set or [], parse_seeds(args.seeds), Path(args.out), args.episodes,
                        args.steps, args.height_cm or [2.0, 10.0], workers_per_trial=args.workers_per_trial,
                        eval_workers=args.workers, address=args.address)
    print(format_table(report))
    print(f"wrote {Path(args.out) / REPORT_JSON}, {Path(args.out) / REPORT_MD}")
    return 0


def _cmd_ppo(args: argparse.Namespace) -> int:
    from modbot.bench.ppo import run_from_args

    return run_from_args(args)


def _cmd_model_report(args: argparse.Namespace) -> int:
    from modbot.design.library import resolve_all
    from modbot.evaluate import write_json
    from modbot.train.model_report import format_report, model_report

    from modbot.terrain import load_terrain_spec
    from modbot.learn.policy_file import CheckpointError, load_policy_file

    designs = resolve_all(args.design)
    for terrain in args.terrain:
        load_terrain_spec(terrain)
    if load_policy_file(Path(args.checkpoint))["model"] is None:
        raise CheckpointError(f"checkpoint {args.checkpoint}: has no dynamics model to report on")
    for spec in args.controller or ():
        _check_controller(spec, designs, "--controller")
    if args.out:
        check_output_path(args.out, "--out")
    rows = model_report(args.checkpoint, designs, args.terrain, args.height_cm, episodes=args.episodes,
                        steps=args.steps, horizon=args.horizon, seed=args.seed, controllers=args.controller)
    print(format_report(rows))
    if args.out:
        write_json(rows, args.out)
        print(f"wrote {args.out}")
    return 0


def _torque_common(args: argparse.Namespace):
    import torch

    from modbot.design.library import resolve_all
    from modbot.terrain import make_terrain

    if args.threads < 1:
        raise ValueError(f"--threads {args.threads}: must be at least 1")
    torch.set_num_threads(args.threads)
    if args.episodes < 1 or args.steps < 1:
        raise ValueError(f"--episodes {args.episodes} / --steps {args.steps}: both must be at least 1")
    terrains, heights = args.terrain or ["stairs", "curbs"], args.height_cm or [2.0, 10.0]
    for t in terrains:
        for h in heights:
            make_terrain(t, h)  # unknown terrains and impossible heights fail before any episode runs
    return resolve_all(args.design), terrains, heights


def _cmd_train_torque(args: argparse.Namespace) -> int:
    from modbot.train.torque import train_torque

    if args.epochs < 1:
        raise ValueError(f"--epochs {args.epochs}: must be at least 1")
    designs, terrains, heights = _torque_common(args)
    trained = train_torque(args.checkpoint, args.output, designs, terrains, heights, args.episodes, args.steps,
                           args.epochs, seed=args.seed, workers=args.workers, progress=not args.quiet)
    print(f"wrote {args.output}: the policy file with a torque estimator ({trained})")
    return 0


def _cmd_torque_report(args: argparse.Namespace) -> int:
    from modbot.evaluate import write_json
    from modbot.train.torque import format_report, load_estimator, torque_report

    load_estimator(args.checkpoint)  # no estimator: fail before any episode runs
    designs, terrains, heights = _torque_common(args)
    report = torque_report(args.checkpoint, designs, terrains, heights, args.episodes, args.steps, args.seed,
                           workers=args.workers, progress=not args.quiet)
    print(format_report(report))
    if args.out:
        write_json(report, args.out)
        print(f"wrote {args.out}")
    return 0


def _cmd_curb_trial(args: argparse.Namespace) -> int:
    from modbot.curb_trial import curb_trial, format_trial
    from modbot.design.library import resolve
    from modbot.evaluate import write_json

    designs = resolve(args.design)
    if len(designs) != 1:
        raise ValueError(f"--design {args.design!r} names {len(designs)} designs; the trial runs one")
    if args.starts < 1 or args.steps < 1:
        raise ValueError(f"--starts {args.starts} / --steps {args.steps}: both must be at least 1")
    if args.baseline_lift is not None and not 0 <= args.baseline_lift <= 0.5:
        raise ValueError(f"--baseline-lift {args.baseline_lift}: must be in [0, 0.5] m")
    if args.controller is None:
        from modbot.paths import shipped_policy

        args.controller = str(shipped_policy())
    rows = curb_trial(args.controller, args.height_cm or [19.0], starts=args.starts, steps=args.steps,
                      design=designs[0].to_string(), baseline_lift_m=args.baseline_lift, seed=args.seed,
                      workers=args.workers, progress=not args.quiet)
    print(format_trial(rows))
    if args.out:
        write_json(rows, args.out)
        print(f"wrote {args.out}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from modbot.design.library import resolve
    from modbot.export import export_policy, output_format

    output_format(args.output, args.format)  # a bad suffix fails before the checkpoint is read
    designs = resolve(args.design)
    if len(designs) != 1:
        raise ValueError(f"--design {args.design!r} names {len(designs)} designs; an export is for one design")
    summary = export_policy(args.checkpoint, designs[0], args.output, args.format)
    inputs = ", ".join(f"{k} {tuple(v)}" for k, v in summary["inputs"].items())
    print(f"wrote {summary['output']} ({summary['format']}, {summary['bytes'] / 1024:.0f} KiB) for design "
          f"{summary['design']}: inputs {inputs}; outputs {', '.join(summary['outputs'])}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from modbot.bench import run_benchmark
    from modbot.design.library import resolve_all

    options = {"run_dir": args.run_dir} if args.what == "learn" and args.run_dir else {}
    if args.out:
        check_output_path(args.out, "--out")
    if args.what == "gaits":
        for name in ("episodes", "steps", "sample"):
            value = getattr(args, name)
            if value is not None and value < 1:
                raise ValueError(f"--{name}: expected a positive integer, got {value}")
        options = {"episodes": args.episodes or 2, "steps": args.steps or 200, "sample": args.sample,
                   "designs": [d.to_string() for d in resolve_all(args.design)] if args.design else None}
    if args.what == "collect":
        options["quick"] = args.quick
    elif args.quick:
        raise ValueError(f"bench {args.what}: --quick is an option of `modbot bench collect` only")
    return run_benchmark(args.what, args.out, **options)


def _check_controller(spec: str, designs: list, option: str) -> None:
    """Build ``spec`` for every design here, before any worker starts: an unknown name, a damaged or foreign
    checkpoint or one that never saw a design's modules fails in one line, not in a worker's traceback."""
    from modbot.control.registry import make_controller

    for design in designs:
        try:
            make_controller(spec, design)
        except KeyError as err:  # e.g. a checkpoint whose config lacks a field the controller reads
            raise ValueError(f"{option} {spec}: unusable ({err})") from None


def positive_int(text: str) -> int:
    """argparse type: a whole number of at least 1 (``--episodes 0`` would average no episodes into NaN)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text}")
    return value


def add_ray_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the episodes in Ray actors: alone, on a local Ray started with this machine's cores; "
                   "with an address (auto, HOST:6379, ray://HOST:10001), on that cluster (default: a process pool)")


def _protocol_arguments(p: argparse.ArgumentParser, out_help: str) -> None:
    """The evaluation protocol's options, shared by ``eval`` and ``compare``."""
    p.add_argument("--episodes", type=positive_int, default=10, help="perturbed starts per cell")
    p.add_argument("--steps", type=positive_int, default=200, help="control steps per episode (12 per second)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbations and terrain jitter")
    p.add_argument("--terrain-draw", choices=["fixed", "episode"], default="fixed",
                   help="fixed: every episode of a row on the one terrain instance of --seed (the paper's protocol, "
                   "Table 1 as shipped); episode: each episode its own instance (riser heights and where the "
                   "features start), drawn from seeds no training, validation or selection uses (default: fixed)")
    p.add_argument("--workers", type=positive_int, default=None, help="worker processes (default: one per core); "
                   "with --ray, actors (default: one per CPU of the cluster)")
    add_ray_argument(p)
    p.add_argument("--out", help=out_help)
    p.add_argument("--quiet", action="store_true", help="no progress bar")


class OneLineParser(argparse.ArgumentParser):
    """Bad arguments are one line on stderr (``modbot eval: error: argument --episodes: ...``) and exit code 2, as
    every other bad input; ``--help`` shows the usage."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="modbot", description=__doc__)
    parser.add_argument("--version", action="version", version=f"modbot {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("designs", help="list shipped designs and groups, or check one's stability")
    p.add_argument("--check", metavar="DESIGN",
                   help="print the static stability check of a design (name, group, JSON path or port string): "
                        "support margin, contacts, gait family and verdict")
    p.set_defaults(func=_cmd_designs)
    p = sub.add_parser("terrains", help="list terrain specs")
    p.set_defaults(func=_cmd_terrains)

    p = sub.add_parser("urdf", help="write the URDF of a design")
    p.add_argument("design", help="design name, JSON path or port string (e.g. lwllwl)")
    p.add_argument("-o", "--output", help="output file (default: PORTSTRING.urdf)")
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("eval", help="the paper's protocol: perturbed starts, N steps, distance forward")
    p.add_argument("--controller", default=None,
                   help="a policy checkpoint path (.pt; default the shipped checkpoints/modbot-wide.pt, or tripod "
                        "where it is missing), tripod (the hand-made gait for the design: tripod, trot, pentapod, "
                        "legs+wheels or differential drive) or zero")
    p.add_argument("--design", action="append", required=True,
                   help="design name, group (train/test), JSON path or port string; repeatable")
    p.add_argument("--terrain", action="append", required=True, help="terrain name or spec path; repeatable")
    p.add_argument("--height-cm", action="append", type=non_negative_float, default=None,
                   help="feature height, cm; repeatable (default 10)")
    p.add_argument("--blind", action="store_true",
                   help="blindfold: the controller sees level ground at the height under its body instead of the "
                        "terrain (the paper's ablation; the studio's Blindfold)")
    p.add_argument("--breadth", nargs="?", const="tripod", default=None, metavar="BASELINE",
                   help="also run BASELINE (default: tripod) under the same protocol and print, per terrain and "
                   "height, the share of the designs on which the controller goes at least as far (zero-shot "
                   "breadth, e.g. over --design fourleg-unseen)")
    _protocol_arguments(p, "write the rows as JSON here (with --breadth: an object with rows and breadth)")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("compare", help="the paper's Table 1: a controller vs the baseline, seen/unseen designs "
                       "and terrains")
    p.add_argument("--controller", required=True, help="policy checkpoint (.pt) or built-in controller")
    p.add_argument("--baseline", default="tripod", help="controller to compare against (default: tripod)")
    p.add_argument("--baseline-from", default=None, metavar="FILE.json",
                   help="take the baseline's cells from an earlier compare --out file of the same protocol "
                        "instead of rerunning it")
    p.add_argument("--seen-design", action="append", default=None, help="training designs (default: group train)")
    p.add_argument("--unseen-design", action="append", default=None, help="held-out designs (default: group test)")
    p.add_argument("--seen-terrain", action="append", default=None,
                   help="training terrains (default: stairs, curbs)")
    p.add_argument("--unseen-terrain", action="append", default=None, help="held-out terrains (default: staggered)")
    p.add_argument("--height-cm", action="append", type=non_negative_float, default=None,
                   help="feature heights, cm; repeatable (default: 2 and 10)")
    _protocol_arguments(p, "write cells and table as JSON here")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("train", help="train or fine-tune a policy (the paper's MBRL loop), headless and resumable")
    from modbot.train.cli import add_arguments

    add_arguments(p)
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("sweep", help="train arms × seeds on Ray, evaluate each with Table 1, report paired "
                       "differences with 95 % intervals")
    from modbot.sweep.cli import add_arguments as add_sweep_arguments

    add_sweep_arguments(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("table2", help="the paper's Table 2: designs individual vs joint × environments individual "
                       "vs joint, trained as a sweep on several seeds, with the joint learning delta")
    p.add_argument("--config", default="table2", help="base preset or YAML (default: table2, the reduced one)")
    p.add_argument("--set", action="append", default=None, metavar="FIELD=VALUE",
                   help="override of the base config for every trial; repeatable")
    p.add_argument("--seeds", default="0-2", help="seeds: a range or list (default 0-2)")
    p.add_argument("--out", required=True, metavar="DIR", help="the table's folder (a sweep folder; the same "
                   "command again resumes it)")
    p.add_argument("--episodes", type=positive_int, default=10, help="evaluation starts per cell (default 10)")
    p.add_argument("--steps", type=positive_int, default=200, help="control steps per episode (default 200)")
    p.add_argument("--height-cm", action="append", type=non_negative_float, default=None,
                   help="evaluation feature heights, cm; repeatable (default 2 and 10, the paper's)")
    p.add_argument("--workers-per-trial", type=positive_int, default=1, help="simulation workers per training")
    p.add_argument("--workers", type=positive_int, default=None, help="evaluation worker processes")
    p.add_argument("--address", default=None, help="Ray cluster (default: local)")
    p.set_defaults(func=_cmd_table2)

    p = sub.add_parser("ppo", help="model-free baseline: PPO (stable-baselines3) on the gymnasium env with the MBRL "
                       "reward terms, evaluated with the paper's protocol at intervals (CSV)")
    from modbot.bench.ppo import add_arguments as add_ppo_arguments

    add_ppo_arguments(p)
    p.set_defaults(func=_cmd_ppo)

    p = sub.add_parser("model-report", help="one- and multi-step prediction error of a checkpoint's model")
    p.add_argument("checkpoint", help="policy file (.pt) with a model")
    p.add_argument("--design", action="append", required=True, help="designs or groups; repeatable")
    p.add_argument("--terrain", action="append", default=None, help="terrains (default: flat); repeatable")
    p.add_argument("--height-cm", type=non_negative_float, default=0.0, help="feature height, cm")
    p.add_argument("--episodes", type=positive_int, default=4,
                   help="held-out episodes per design × terrain × controller")
    p.add_argument("--steps", type=positive_int, default=60, help="control steps per held-out episode")
    p.add_argument("--horizon", type=positive_int, default=10, help="open-loop prediction horizon, steps")
    p.add_argument("--seed", type=int, default=12345, help="seed of the held-out episodes")
    p.add_argument("--controller", action="append", default=None,
                   help="controller of the held-out episodes, any of modbot eval's (e.g. tripod); repeatable "
                        "(default: the checkpoint's policy and random spline commands)")
    p.add_argument("--out", help="write the report as JSON here")
    p.set_defaults(func=_cmd_model_report)

    for name in ("train-torque", "torque-report"):
        train = name == "train-torque"
        p = sub.add_parser(name, help="train the torque estimator (a GNN with the policy's structure) on the joint "
                           "torques of the policy's own simulated episodes; stored in a copy of the policy file"
                           if train else "the torque estimator's held-out error per module type against zero and "
                           "the stance's gravity torques (JSON)")
        p.add_argument("checkpoint", help="policy file (.pt)" + ("" if train else " with a torque estimator"))
        p.add_argument("--design", action="append", required=True, help="designs or groups; repeatable")
        p.add_argument("--terrain", action="append", default=None, help="terrains (default stairs, curbs)")
        p.add_argument("--height-cm", action="append", type=float, default=None,
                       help="feature heights, cm (default 2 and 10)")
        p.add_argument("--episodes", type=int, default=4 if train else 2, help="episodes per design × terrain × height")
        p.add_argument("--steps", type=int, default=120, help="control steps per episode")
        p.add_argument("--seed", type=int, default=0 if train else 7,
                       help="seed of the episodes" + ("" if train else " (held out: not the training seed)"))
        p.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
        p.add_argument("--quiet", action="store_true", help="no progress output")
        p.add_argument("--threads", type=int, default=1, help="torch threads for the network (default 1)")
        if train:
            p.add_argument("-o", "--output", required=True, help="the policy file with the estimator (.pt)")
            p.add_argument("--epochs", type=int, default=30, help="passes over the episodes")
            p.set_defaults(func=_cmd_train_torque)
        else:
            p.add_argument("--out", help="write the report as JSON here")
            p.set_defaults(func=_cmd_torque_report)

    p = sub.add_parser("curb-trial", help="the paper's curb trial: policy, raised-step tripod and blindfolded "
                       "policy, N starts 1 m before a curb, 20 s each; successes = body past the curb")
    p.add_argument("--controller", default=None,
                   help="policy checkpoint (.pt; default the shipped checkpoints/modbot-wide.pt)")
    p.add_argument("--height-cm", action="append", type=float, default=None,
                   help="curb height, cm; repeatable (default 19, the paper's)")
    p.add_argument("--starts", type=int, default=5, help="perturbed starts per arm and height (default 5)")
    p.add_argument("--steps", type=int, default=240, help="control steps per start (default 240 = 20 s)")
    p.add_argument("--design", default="llllll", help="design (default the hexapod, llllll)")
    p.add_argument("--baseline-lift", type=float, default=None, metavar="M",
                   help="the tripod baseline's swing lift, m (default: the curb height + 3 cm)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbed starts")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    p.add_argument("--out", help="write the rows as JSON here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_curb_trial)

    p = sub.add_parser("export", help="a policy as an ONNX (or TorchScript) graph for one design, with its layout "
                       "in the file; run it with modbot.runtime (numpy + onnxruntime only)")
    p.add_argument("checkpoint", help="policy file (.pt)")
    p.add_argument("--design", required=True, help="design name, JSON path or port string (one design)")
    p.add_argument("-o", "--output", required=True, help="output file: .onnx (ONNX) or .ts (TorchScript)")
    p.add_argument("--format", choices=["onnx", "torchscript"], default=None,
                   help="output format (default: from the suffix of --output)")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("bench", help="benchmarks that print and save JSON figures")
    p.add_argument("what", choices=["sim", "learn", "gaits", "collect", "sweep", "export"],
                   help="sim: simulator throughput; learn: learning phases; gaits: the baseline on every design; "
                        "collect: the training data phase against a raw PyBullet loop; sweep: Ray's overhead on "
                        "four small trainings, and the faster trial layout; export: the exported policy's cost per "
                        "step")
    p.add_argument("--out", default=None, help="JSON output (default: bench/results/WHAT.json)")
    p.add_argument("--run-dir", help="learn: read MBRL phase times from this training run's metrics.csv")
    p.add_argument("--episodes", type=int, default=None, help="gaits: episodes per design (default 2)")
    p.add_argument("--steps", type=int, default=None, help="gaits: control steps per episode (default 200)")
    p.add_argument("--sample", type=int, default=None,
                   help="gaits: evaluate this many accepted designs per gait family instead of all")
    p.add_argument("--design", action="append", default=None,
                   help="gaits: only these designs (names, groups or port strings; repeatable; default: all 728)")
    p.add_argument("--quick", action="store_true", help="collect: one short round (under a minute)")
    p.set_defaults(func=_cmd_bench)
    return parser


def user_errors() -> tuple[type[Exception], ...]:
    """The errors that bad input (a design, terrain, config, path) raises: reported in one line, not a traceback."""
    from modbot.design.design import DesignError
    from modbot.terrain import TerrainError

    return DesignError, TerrainError, ValueError, FileNotFoundError, FileExistsError, NotADirectoryError


def _one_line(err: Exception) -> str:
    """The error's message on one line (a message quoting a multi-line input stays one line of stderr)."""
    return " ".join(str(err).split()) or type(err).__name__


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "eval" and args.height_cm is None:
        args.height_cm = [10.0]
    if args.command == "compare":
        defaults = {"seen_design": ["train"], "unseen_design": ["test"], "seen_terrain": ["stairs", "curbs"],
                    "unseen_terrain": ["staggered"], "height_cm": [2.0, 10.0]}
        for key, value in defaults.items():
            if getattr(args, key) is None:
                setattr(args, key, value)
    if args.command == "model-report" and args.terrain is None:
        args.terrain = ["flat"]
    stop_on_sigterm()
    try:
        return args.func(args)
    except user_errors() as err:
        print(f"modbot {args.command}: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"modbot {args.command}: stopped", file=sys.stderr)
        return 130


def stop_on_sigterm() -> None:
    """SIGTERM (``kill``, a studio cancelling its job, a service manager) stops the command as Ctrl-C does:
    through its ``finally`` blocks, so a trainer closes its workers and marks its progress stopped."""
    import signal
    import threading

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, interrupt)


if __name__ == "__main__":
    sys.exit(main())
