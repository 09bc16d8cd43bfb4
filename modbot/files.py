"""Atomic file writes: the one way modbot writes a file that something later reads; and the one way it reads a
text file a user named (``read_text``).

Each write goes to a temporary file in the target's folder, is flushed and fsync'ed, then renamed over the target
(``os.replace``, atomic on POSIX and Windows), and the folder is fsync'ed so the rename itself survives a power cut.
A crash or ``kill -9`` at any point leaves either the old file or the new one, never a torn one. Streams that only
grow (a job's ``log.txt``) are the exception: they are appended, and readers skip a torn last line.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # once, at import: os.umask only reads by writing, which races other threads' writes

def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows cannot open folders: the rename is still atomic there
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", newline: str | None = None) -> Iterator[IO]:
    """A file object to write ``path`` through; the target appears (whole) only when the block ends without error."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode {mode!r}; allowed: 'w', 'wb'")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8", "newline": newline})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; a written file gets the usual mode
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def write_text(path: str | Path, text: str) -> None:
    """``text`` as it is (UTF-8, line ends not translated)."""
    with atomic_open(path, "w", newline="") as f:
        f.write(text)


def read_text(path: str | Path, limit: int = -1) -> str:
    """A text file as UTF-8, at most ``limit`` characters (all by default).

    Any path that cannot be opened raises ``OSError``, a path the operating system refuses outright (one with a NUL
    character, which Python reports as ``ValueError``) included, so a caller's one ``except OSError`` names every
    unusable path; bytes that are not UTF-8 raise ``UnicodeDecodeError``."""
    try:
        f = open(path, encoding="utf-8")
    except ValueError:
        raise OSError(errno.EINVAL, "not a usable file path: it holds a NUL character", str(path)) from None
    with f:
        return f.read(limit)


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_open(path, "wb") as f:
        f.write(data)


def copy_file(source: str | Path, target: str | Path) -> None:
    """Copy ``source`` to ``target`` atomically (a reader of ``target`` sees the old file or the whole copy)."""
    with open(source, "rb") as src, atomic_open(target, "wb") as dst:
        shutil.copyfileobj(src, dst)


def torch_save(obj: object, path: str | Path) -> None:
    import torch

    with atomic_open(path, "wb") as f:
        torch.save(obj, f)


def check_output_path(path: str | Path, what: str) -> Path:
    """``path`` as a file modbot may write, checked before any work starts: not a folder, not a special file, in a
    folder that exists (or can be made) and is writable. Raises ``ValueError`` naming ``what`` and the problem."""
    path = Path(path)
    if str(path) == "" or path.name in ("", ".", ".."):
        raise ValueError(f"{what} {str(path)!r}: not a file name")
    if path.is_dir():
        raise ValueError(f"{what} {path}: is a directory; give a file path")
    if path.exists() and not path.is_file():
        raise ValueError(f"{what} {path}: not a regular file")
    existing = path.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{what} {path}: {existing} is not a directory")
    try:  # the real test (permissions, read-only or special file systems such as /proc): make a file there
        fd, probe = tempfile.mkstemp(prefix=".modbot-probe.", dir=existing)
    except OSError as err:
        raise ValueError(f"{what} {path}: cannot write in {existing} ({err.strerror})") from None
    os.close(fd)
    os.unlink(probe)
    return path
