"""Small file helpers shared by every writer: nothing is ever left half-written, and nothing but
the writer's own files is ever replaced."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_write", "swap_in"]


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO]:
    """Open a temporary file beside ``path`` and rename it over ``path`` only on success.

    Parameters
    ----------
    path : path-like
        Final file name; its folder is created if needed.
    mode : {"w", "wb"}
        Text (UTF-8) or binary.

    If the body raises, the temporary file is removed and ``path`` keeps its previous content.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write(mode): expected 'w' or 'wb', got {mode!r}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as f:
            yield f
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def swap_in(stage: str | os.PathLike[str], final: str | os.PathLike[str]) -> Path:
    """Move the entries of the folder ``stage`` into ``final``, each replacing its namesake.

    Parameters
    ----------
    stage : path-like
        A fully written temporary folder beside ``final``; removed afterwards.
    final : path-like
        The output folder. Missing: ``stage`` is renamed to it (one atomic step). Existing:
        only the names in ``stage`` are replaced, file by file (a sub-folder as a whole: the new
        one is renamed in and the previous one removed); any other file in ``final`` is kept.

    Returns
    -------
    Path
        ``final``.
    """
    stage, final = Path(stage), Path(final)
    if not final.exists():
        os.replace(stage, final)
        return final
    for entry in sorted(stage.iterdir()):
        target = final / entry.name
        if target.is_dir() and not target.is_symlink():
            old = Path(tempfile.mkdtemp(prefix=f".{entry.name}.", suffix=".old", dir=final))
            os.replace(target, old / entry.name)
            os.replace(entry, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(entry, target)
    stage.rmdir()
    return final
