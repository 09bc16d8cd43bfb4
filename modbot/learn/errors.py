"""Error types of the learning code, so callers (the MBRL loop, the CLI) can catch them specifically."""

from __future__ import annotations


class NonFiniteLossError(FloatingPointError):
    """A loss (or its gradient) became NaN or infinite; the message says where and what to try."""
