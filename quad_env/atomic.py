"""Atomic files, the project's one way of writing a result: write a temporary file in the same
folder, then rename it onto the target (``os.replace``: atomic on one filesystem), so a reader or
a kill at any moment sees the old file or the new one, never half of one.

Standard library only at import (numpy is imported by the JSON encoder when it meets an array),
so every package (``quad_env``, ``policies``, ``train``, ``evaluate``) can use it without torch.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable

__all__ = ["atomic_write", "write_text", "write_json", "copy_file", "save_figure", "json_default"]


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` then rename ``tmp_path`` onto ``path`` (same folder, so the same
    filesystem); the folder is created. On any error (Ctrl-C included) the temporary file is
    removed and ``path`` is left as it was. Returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        # mkstemp creates 0600 files; published results get the usual umask-based mode
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_text(path: str | os.PathLike, text: str) -> Path:
    """``text`` into ``path`` (UTF-8), atomically."""
    def w(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    return atomic_write(path, w)


def json_default(o: Any):
    """JSON encoder fallback for numpy scalars and arrays and paths; anything else is an error
    (a result file must not hold a silent ``repr``)."""
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o)}")


def write_json(path: str | os.PathLike, data: Any,
               default: Callable[[Any], Any] = json_default) -> Path:
    """``data`` as indented JSON with sorted keys and a final newline, atomically. ``default``:
    the encoder fallback for other types (``json_default``: numpy and paths)."""
    return write_text(path, json.dumps(data, indent=2, sort_keys=True, default=default) + "\n")


def copy_file(src: str | os.PathLike, dst: str | os.PathLike) -> Path:
    """A copy of ``src`` at ``dst``, atomically."""
    return atomic_write(dst, lambda tmp: shutil.copyfile(src, tmp))


def save_figure(fig, path: str | os.PathLike, **kwargs) -> Path:
    """``fig.savefig`` (a matplotlib figure) through a temporary file; the format comes from
    ``path``'s suffix."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, **kwargs))
