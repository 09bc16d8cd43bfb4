"""PPO against MBRL (in progress)."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True)


def run_from_args(args) -> int:
    raise NotImplementedError
