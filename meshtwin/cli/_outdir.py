"""The ``--out`` check every writing command makes before any heavy work.

Rule: ``--out`` may be a missing folder (created), an empty folder, or a folder holding this
command's own earlier output (recognised by its marker files: :data:`OWN_OUTPUT`), whose own files
are replaced. Any other existing folder is refused unless ``--force``, and even then only the
command's own files are written into it. An existing file, a path under a file, or a folder that
cannot be written is always refused. Nothing is touched by the check.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

__all__ = ["OWN_OUTPUT", "OutputFolderError", "check_out", "force_option"]

#: Per command: (marker files, any of which marks its output; files that mark another
#: command's output instead).
OWN_OUTPUT: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "build": (("twin.json",), ("site_twin.json",)),
    "build-site": (("site_twin.json",), ()),
    "simulate": (("result.json",), ()),
    "adapt": (("summary.json",), ("site.json",)),
    "synth": (("site.json",), ()),
    "demo": (("results.json", "report.md"), ()),
}


#: Per command: folders that mark its output too when the folder holds nothing else (a run
#: stopped before its first result: ``meshtwin demo`` generates its data cache first, then
#: keeps its finished stages).
OWN_CACHE: dict[str, tuple[str, ...]] = {"demo": ("data", "stages")}


class OutputFolderError(ValueError):
    """``--out`` names something the command must not write to."""


def force_option() -> argparse.ArgumentParser:
    """``--force``: write into an existing folder that is not this command's output."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into an existing --out folder that is not this command's output (only the "
        "command's own files are written; no other file there is touched)",
    )
    return parser


def _is_own(folder: Path, command: str) -> bool:
    markers, others = OWN_OUTPUT[command]
    cache = OWN_CACHE.get(command, ())
    entries = {e.name for e in folder.iterdir()}
    if cache and entries and entries <= set(cache) and all((folder / c).is_dir() for c in entries):
        return True
    return any((folder / m).is_file() for m in markers) and not any(
        (folder / o).exists() for o in others
    )


def check_out(out: str | os.PathLike[str], command: str, *, force: bool = False) -> Path:
    """Check ``--out`` of ``command`` before writing anything.

    Parameters
    ----------
    out : path-like
        The ``--out`` value.
    command : str
        A key of :data:`OWN_OUTPUT`.
    force : bool
        Accept an existing folder that is not the command's output.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    OutputFolderError
        The message starts with ``--out OUT:`` and says why.
    """
    path = Path(out)
    where = f"--out {out}"
    if path.exists() and not path.is_dir():
        raise OutputFolderError(f"{where}: is an existing file, not a folder; nothing was written")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputFolderError(f"{where}: folder is not writable")
        if not force and any(path.iterdir()) and not _is_own(path, command):
            markers = " or ".join(OWN_OUTPUT[command][0])
            raise OutputFolderError(
                f"{where}: existing folder is not the output of 'meshtwin {command}' (no "
                f"{markers}); choose another folder, or pass --force to write only this "
                "command's files into it"
            )
        return path
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputFolderError(f"{where}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputFolderError(f"{where}: cannot create it ({parent} is not writable)")
    return path
