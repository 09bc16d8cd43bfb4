"""Training: the MBRL loop (Algorithm 1) as a headless, resumable product."""

from modbot.train.cli import main

__all__ = ["main"]
