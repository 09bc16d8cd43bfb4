"""The options and the run of ``modbot train`` (also behind ``modbot-serve --train`` and the studio's training
jobs): run, resume or fine-tune a training run headless. ``modbot.cli`` parses and reports errors."""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from modbot import paths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="smoke",
                        help="preset (smoke, paper, finetune) or YAML file; fields not given keep their defaults")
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
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def parse_overrides(items: list[str]) -> dict:
    out: dict = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected FIELD=VALUE, e.g. iterations=3")
        key, value = item.split("=", 1)
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = yaml.safe_load(value)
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
    from modbot.train.config import load_config, resume_config
    from modbot.train.trainer import BEST_POLICY, Trainer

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
        trainer = Trainer(config, run_dir, resume=True, progress=not args.quiet)
    else:
        overrides = parse_overrides(with_seed(args.set, args.seed))
        config = load_config(args.config, {**overrides, **picked})
        check_choices(config)
        run_dir = Path(args.run_dir) if args.run_dir else paths.home() / "runs" / config.name
        trainer = Trainer(config, run_dir, progress=not args.quiet)
    final = trainer.run()
    print(f"final policy: {final}; best: {final.with_name(BEST_POLICY)}")
    if args.export:
        import shutil

        Path(args.export).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(final.with_name(BEST_POLICY), args.export)
        print(f"exported the best policy to {args.export}")
    return 0

