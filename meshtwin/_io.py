"""Small file helpers shared by the writers and readers.

Writers: nothing is ever left half-written, nothing but the writer's own files is ever replaced,
and what is written gets the permissions the process umask gives (``0666 & ~umask`` for files,
``0777 & ~umask`` for folders), not the 0600/0700 of :mod:`tempfile`. Readers: a file that is
missing, a directory, not UTF-8, not JSON or a damaged ``.npz`` raises a one-line error naming
the file (a ``FileNotFoundError`` or a ``ValueError``).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "atomic_write",
    "make_temp_dir",
    "read_json",
    "read_npz",
    "read_text",
    "remove_stale_temporaries",
    "require_file",
    "staged_folder",
    "swap_in",
    "umask",
]


#: Suffix of the temporary files of :func:`atomic_write` (named ``.<name>.<random>.tmp``).
TEMP_SUFFIX = ".tmp"


def umask() -> int:
    """The process's file-mode creation mask (read without changing it where Linux allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def make_temp_dir(prefix: str, parent: str | os.PathLike[str]) -> Path:
    """``tempfile.mkdtemp`` in ``parent``, with the folder mode ``0777 & ~umask`` (not 0700)."""
    path = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    os.chmod(path, 0o777 & ~umask())
    return path


def require_file(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` if it is a file; otherwise a one-line error naming it.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    ValueError
        ``path`` is a directory (or another non-file).
    """
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{what} {str(p)!r} is a directory, expected a file")
    if not p.exists():
        raise FileNotFoundError(f"{what} {str(p)!r} does not exist")
    if not p.is_file():
        raise ValueError(f"{what} {str(p)!r} is not a regular file")
    return p


def read_text(path: str | os.PathLike[str], what: str = "file") -> str:
    """The UTF-8 text of a file (a leading BOM dropped); a one-line error naming the file if it
    is missing, a directory or not UTF-8."""
    p = require_file(path, what)
    try:
        return p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise ValueError(
            f"{p}: {what} is not UTF-8 text (byte 0x{err.object[err.start]:02x} at offset "
            f"{err.start})"
        ) from None


def read_json(path: str | os.PathLike[str], what: str = "file") -> Any:
    """A JSON file's content; a one-line error naming the file if it is unreadable or not JSON."""
    p = Path(path)
    try:
        return json.loads(read_text(p, what))
    except json.JSONDecodeError as err:
        raise ValueError(f"{p}: not valid JSON: {err}") from None


def read_npz(path: str | os.PathLike[str], what: str = "file") -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, read into memory; a truncated or damaged file raises a
    one-line ``ValueError`` naming it."""
    p = require_file(path, what)
    try:  # opened here: np.load leaks its own handle when the zip is damaged
        with open(p, "rb") as f, np.load(f, allow_pickle=False) as z:
            return {k: np.array(z[k]) for k in z.files}
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, OSError, KeyError) as err:
        raise ValueError(f"{p}: {what} is damaged or not an .npz file ({err})") from None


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
    The file gets the mode ``0666 & ~umask``, as ``open`` would give it.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write(mode): expected 'w' or 'wb', got {mode!r}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=TEMP_SUFFIX, dir=p.parent)
    try:
        os.chmod(fd, 0o666 & ~umask())
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as f:
            yield f
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> int:
    """Remove the temporary files of :func:`atomic_write` under ``folder`` (any depth): what a
    process killed between creating one and renaming it left behind. Call it only when no other
    process writes there. Returns the number of files removed."""
    stale = [p for p in Path(folder).rglob(f".*{TEMP_SUFFIX}") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return len(stale)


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


@contextlib.contextmanager
def staged_folder(final: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary folder beside ``final`` to write into, swapped into ``final`` on success.

    Parameters
    ----------
    final : path-like
        The output folder (created or, existing, its namesakes replaced: :func:`swap_in`).

    If the body raises, the temporary folder is removed, and so are the parent folders this call
    created: nothing is left behind, not even an empty folder.
    """
    final = Path(final)
    created = []
    parent = final.parent
    while not parent.exists():
        created.append(parent)
        parent = parent.parent
    final.parent.mkdir(parents=True, exist_ok=True)
    stage = make_temp_dir(f".{final.name}.", final.parent)
    try:
        yield stage
        swap_in(stage, final)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        for folder in created:
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
