"""``modbot-serve``: the web studio (``app.server``), or with ``--train`` the headless trainer (``modbot train``).

    modbot-serve [--host 127.0.0.1] [--port 8080] [--design NAME|STRING] [--terrain NAME] [--height-cm H]
                 [--checkpoint PATH] [--max-sessions N] [--lite]
    modbot-serve --train --config FILE.yaml [trainer options...]
"""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    from app.server import add_arguments

    parser = argparse.ArgumentParser(prog="modbot-serve", description=__doc__.split("\n")[0])
    parser.add_argument("--train", action="store_true", help="run the headless trainer instead of the web app")
    parser.add_argument("--config", help="training config (YAML) for --train")
    add_arguments(parser)
    return parser


def run_trainer(argv: list[str]) -> int:
    """Hand ``--config FILE`` and any further options to ``modbot train``: one training entry point."""
    from modbot import cli

    return int(cli.main(["train", *argv]) or 0)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--train" in argv:
        return run_trainer([a for a in argv if a != "--train"])  # the trainer parses (and defaults) the rest
    args = build_parser().parse_args(argv)
    if args.config:
        print("modbot-serve: error: --config only applies with --train", file=sys.stderr)
        return 2
    from app.server import serve

    return serve(args)


if __name__ == "__main__":
    sys.exit(main())
