"""Small file helpers shared by the format modules: safe reads and atomic writes."""
from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from uavspline.errors import MissionFormatError


def read_text(path: str | os.PathLike, error=MissionFormatError) -> str:
    """Read a UTF-8 text file (a BOM is dropped), raising ``error`` with path and line.

    Parameters
    ----------
    path : path-like
        File to read.
    error : type
        A :class:`MissionFormatError` subclass to raise on failure.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise error(f"cannot read file: {exc.strerror or exc}", path=str(p)) from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"not UTF-8 text (byte 0x{data[exc.start]:02x})", path=str(p), line=line) from None


def _new_file_mode(path: Path) -> int:
    # Keep the mode of a file we replace; a new file gets the usual 0666 & ~umask.
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same directory.

    The temporary file is flushed, synced and then ``os.replace``-d onto ``path``, so a
    reader (or a crash) never sees a half-written file and a failed write leaves any
    existing file untouched.

    Raises
    ------
    MissionFormatError
        When the directory cannot be written (the message names the path).
    """
    p = Path(path)
    directory = p.parent if str(p.parent) else Path(".")
    mode = _new_file_mode(p)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise MissionFormatError(f"cannot write file: {exc.strerror or exc}", path=str(p)) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, p)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise MissionFormatError(f"cannot write file: {exc.strerror or exc}", path=str(p)) from None
        raise
