"""PyBullet, imported once and quietly: every module that needs it calls :func:`pybullet`.

PyBullet's C module prints ``pybullet build time: ...`` through C stdio when it is first imported (to standard
error in the 3.2.7 wheel, to standard output in other builds): on every command and in every worker process.
Python's ``sys.stdout``/``sys.stderr`` cannot catch it, so the import runs with file descriptors 1 and 2 pointed
at the null device, and C's stdio buffers are flushed before the descriptors are given back (a buffered banner
would otherwise come out later).

Importing this module does not import PyBullet: commands that never simulate (``modbot urdf``, ``modbot designs``)
stay quick.
"""

from __future__ import annotations

import ctypes
import os
import sys
from types import ModuleType

_MODULE: ModuleType | None = None


def _flush_c_stdio() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library to ask (not expected on Linux or macOS)
        pass


def pybullet() -> ModuleType:
    """The ``pybullet`` module, imported on first use with its banner silenced."""
    global _MODULE
    if _MODULE is not None:
        return _MODULE
    if "pybullet" in sys.modules:  # someone imported it already: the banner is out, nothing left to hide
        _MODULE = sys.modules["pybullet"]
        return _MODULE
    sys.stdout.flush()
    sys.stderr.flush()
    _flush_c_stdio()
    try:
        saved = [os.dup(fd) for fd in (1, 2)]
    except OSError:  # no standard descriptors at all (a daemon): nothing to protect
        import pybullet as module

        _MODULE = module
        return module
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in (1, 2):
            os.dup2(devnull, fd)
        import pybullet as module
    finally:
        _flush_c_stdio()
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
    _MODULE = module
    return module
