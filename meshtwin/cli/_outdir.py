"""The ``--out`` check every writing command makes before any heavy work.

Rule: ``--out`` may be a missing folder (created), an empty folder, or a folder holding this
command's own earlier output (recognised by its marker files: :data:`OWN_OUTPUT`), whose own files
are replaced. Any other existing folder is refused unless ``--force``, and even then only the
command's own files are written into it. An existing file, a path under a file, or a folder that
cannot be written is always refused. Nothing is touched by the check.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "LOCK_FILE",
    "OWN_OUTPUT",
    "RUN_MARKERS",
    "OutputFolderError",
    "check_out",
    "force_option",
    "lock_out",
]

#: The lock file a writing command holds in its --out while it runs (:func:`lock_out`).
LOCK_FILE = ".meshtwin.lock"

#: Per command: (marker files, any of which marks its output; files that mark another
#: command's output instead).
OWN_OUTPUT: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "build": (("twin.json",), ("site_twin.json",)),
    "build-site": (("site_twin.json",), ()),
    "simulate": (("result.json",), ()),
    "view": (("paths.csv",), ("twin.json", "result.json", "site.json")),
    "adapt": (("adapt_run.json",), ("site.json", "summary.json")),
    "synth": (("site.json",), ()),
    "demo": ((".meshtwin-demo", "results.json", "report.md"), (".meshtwin-paper-tables",)),
    "paper_tables": (
        (".meshtwin-paper-tables", "results.json", "report.md"),
        (".meshtwin-demo",),
    ),
}

#: The marker file a benchmark command writes into its --out before anything else
#: (:func:`meshtwin.benchmark.run_benchmark`'s ``marker``), so that a run stopped at any point is
#: recognised as the command's own and resumed.
RUN_MARKERS: dict[str, str] = {"demo": ".meshtwin-demo", "paper_tables": ".meshtwin-paper-tables"}


#: Per command: folders that mark its output too when the folder holds nothing else (a run
#: stopped before its first result: ``meshtwin demo`` generates its data cache first, then
#: keeps its finished stages).
OWN_CACHE: dict[str, tuple[str, ...]] = {
    "demo": ("data", "data-eval", "stages"),
    "paper_tables": ("data", "data-eval", "stages"),
}


#: How a command that is not a ``meshtwin`` subcommand is named in the messages.
_LABELS = {"paper_tables": "compare/paper_tables.py"}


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
    entries = {e.name for e in folder.iterdir()} - {LOCK_FILE}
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
        busy = _lock_holder(path)
        if busy is not None:
            raise OutputFolderError(
                f"{where}: another meshtwin run (pid {busy}) is writing into this folder; wait "
                "for it to finish, or choose another --out"
            )
        entries = [e for e in path.iterdir() if e.name != LOCK_FILE]
        if not force and entries and not _is_own(path, command):
            markers = " or ".join(OWN_OUTPUT[command][0])
            label = _LABELS.get(command, f"meshtwin {command}")
            raise OutputFolderError(
                f"{where}: existing folder is not the output of '{label}' (no "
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


def _lock_holder(folder: Path) -> int | None:
    """The pid recorded in ``folder``'s lock file while another process holds the lock, else
    None (no lock file, or a stale one that no process holds)."""
    import fcntl

    path = folder / LOCK_FILE
    if not path.is_file():
        return None
    try:
        with open(path, "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                text = fh.read().strip()
                return int(text) if text.isdigit() else -1
            fcntl.flock(fh, fcntl.LOCK_UN)
    except OSError:
        return None
    return None


@contextlib.contextmanager
def lock_out(out: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold an exclusive lock on ``--out`` while a command writes into it: two runs started
    together into one folder (``synth --seed 1`` and ``--seed 2``) would otherwise both succeed
    while one's samples overwrite the other's. The folder is created; the lock file
    (:data:`LOCK_FILE`, holding this process's pid) is removed when the block ends, and so is
    the folder if this call created it and nothing was written into it; a stale lock file that
    no process holds (after a kill) is taken over.

    Raises
    ------
    OutputFolderError
        Another process holds the lock.
    """
    import fcntl

    folder = Path(out)
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    fh = open(folder / LOCK_FILE, "a+")
    locked = False
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "?"
            raise OutputFolderError(
                f"--out {out}: another meshtwin run (pid {holder}) is writing into this folder; "
                "wait for it to finish, or choose another --out"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        locked = True
        yield folder
    finally:
        if locked:  # a finished run leaves no lock file behind; a killed one leaves a stale one
            with contextlib.suppress(OSError):
                (folder / LOCK_FILE).unlink()
        fh.close()  # releases the lock
        if created:  # a run that failed before writing anything leaves no folder either
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty
