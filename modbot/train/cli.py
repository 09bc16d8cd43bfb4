"""The options and the run of ``modbot train`` (also behind ``modbot-serve --train`` and the studio's training
jobs): run, resume or fine-tune a training run headless. ``modbot.cli`` parses and reports errors."""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from modbot import files, paths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="smoke",
                        help="preset (smoke, paper, wide, finetune, learn-check) or YAML file; fields not given keep "
                        "their defaults")
    parser.add_argument("--run-dir", help="where the run writes checkpoints and logs (default: runs/NAME)")
    parser.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its last checkpoint")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a config field, e.g. --set iterations=3 --set policy_opt.batch_size=64; "
                        "with --resume only iterations, select_*, workers and torch_threads (go on longer, pick the "
                        "final policy anew)")
    parser.add_argument("--seed", type=int, metavar="N",
                        help="run the recipe on seed N: sets seed, model.seed and policy_opt.seed together, so that "
                        "a second seed of a preset differs in every random choice, e.g. --config paper --seed 3")
    parser.add_argument("--design", action="append", default=None, metavar="DESIGN",
                        help="train on this design instead of the config's (name, group or port string; "
                        "repeatable), e.g. --config finetune --design lwwlll")
    parser.add_argument("--terrain", action="append", default=None, metavar="TERRAIN",
                        help="train on this terrain instead of the config's (repeatable)")
    parser.add_argument("--export", metavar="FILE.pt",
                        help="copy the run's best policy (policy-best.pt) here, e.g. checkpoints/NAME.pt")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="simulate the data, eval and selection episodes in Ray actors: alone, on a local Ray "
                        "with this machine's cores; with an address (auto, ray://HOST:10001), on that cluster "
                        "(default: a process pool of `workers`)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def parse_overrides(items: list[str]) -> dict:
    """``--set FIELD=VALUE`` items as nested overrides; VALUE is YAML. A malformed item, a VALUE that is not YAML
    and a FIELD given both as a value and as a group of fields (``iterations=3`` and ``iterations.x=1``) raise
    ``ConfigError`` naming the item."""
    from modbot.train.config import ConfigError

    out: dict = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected FIELD=VALUE, e.g. iterations=3")
        key, value = item.split("=", 1)
        *parents, leaf = key.split(".")
        if not all(key.split(".")):
            raise ConfigError(f"--set {item!r}: empty field name in {key!r}; fields are separated by single dots, "
                              "e.g. policy_opt.lr=1e-3")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = f" at column {mark.column + 1}" if mark else ""
            raise ConfigError(f"--set {item!r}: the value is not valid YAML{where} (e.g. a list is [a, b])") \
                from None
        except RecursionError:
            raise ConfigError(f"--set {item!r}: the value is nested too deeply") from None
        node = out
        for depth, p in enumerate(parents):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                field = ".".join(parents[:depth + 1])
                raise ConfigError(f"--set {item!r}: {field} was set to a value, so it has no field {leaf!r}")
        if isinstance(node.get(leaf), dict) and not isinstance(parsed, dict):
            raise ConfigError(f"--set {item!r}: fields of {key} were set too; set either {key} or its fields")
        node[leaf] = parsed
    return out


SEED_FIELDS = ("seed", "model.seed", "policy_opt.seed")


def with_seed(items: list[str], seed: int | None) -> list[str]:
    """The ``--set`` items with ``--seed``'s put first: every field of ``SEED_FIELDS`` set to ``seed`` (None adds
    nothing). A ``--set`` of one of those fields beside ``--seed`` is refused rather than silently overwritten."""
    if seed is None:
        return items
    clash = next((item for item in items if item.split("=", 1)[0] in SEED_FIELDS), None)
    if clash is not None:
        raise ValueError(f"--seed {seed} and --set {clash}: --seed sets {', '.join(SEED_FIELDS)}; "
                         "give either --seed or --set for them")
    return [f"{field}={seed}" for field in SEED_FIELDS] + items


def check_choices(config) -> None:
    """Designs and terrains that name nothing fail here, before the run directory is made."""
    from modbot.design.library import resolve_all
    from modbot.terrain import load_terrain_spec

    resolve_all(config.designs)
    for terrain in config.terrains:
        load_terrain_spec(terrain)


def run(args: argparse.Namespace) -> int:
    from modbot.learn.policy_file import load_policy_file
    from modbot.train.config import load_config, resume_config
    from modbot.train.trainer import BEST_POLICY, Trainer

    if args.export:
        files.check_output_path(args.export, "--export")  # before hours of training, not after

    picked = {"designs": getattr(args, "design", None), "terrains": getattr(args, "terrain", None)}
    picked = {k: v for k, v in picked.items() if v}
    if args.resume:
        if picked:
            raise ValueError(f"--{'design' if 'designs' in picked else 'terrain'} with --resume: a resumed run "
                             "keeps what it trains on (its config.yaml); fine-tune from its policy instead")
        if args.seed is not None:
            raise ValueError(f"--seed {args.seed} with --resume: a resumed run keeps the seeds it started with (its "
                             "config.yaml); start a new run for another seed")
        run_dir = Path(args.resume)
        config = resume_config(run_dir, parse_overrides(args.set))
        trainer = Trainer(config, run_dir, resume=True, progress=not args.quiet, ray=args.ray)
    else:
        overrides = parse_overrides(with_seed(args.set, args.seed))
        config = load_config(args.config, {**overrides, **picked})
        check_choices(config)
        run_dir = Path(args.run_dir) if args.run_dir else paths.home() / "runs" / config.name
        trainer = Trainer(config, run_dir, progress=not args.quiet, ray=args.ray)
    final = trainer.run()
    print(f"final policy: {final}; best: {final.with_name(BEST_POLICY)}")
    if args.export:
        best = final.with_name(BEST_POLICY)
        load_policy_file(best)  # a damaged policy-best.pt is refused, never exported
        files.copy_file(best, args.export)
        print(f"exported the best policy to {args.export}")
    return 0
