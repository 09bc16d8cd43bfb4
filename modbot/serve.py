"""``modbot-serve``: the web studio, or (``--train``) the headless trainer."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="modbot-serve", description=__doc__)
    parser.add_argument("--train", action="store_true", help="run the headless trainer instead of the web app")
    parser.add_argument("--config", help="training config (YAML) for --train")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    print("modbot-serve: the web studio and the headless trainer are not built yet; "
          "see `modbot --help` for what works today.", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
