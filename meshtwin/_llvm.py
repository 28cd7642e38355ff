"""Find a libLLVM that Dr.Jit 1.5 (the JIT under Sionna RT 2.2) can use, and point Dr.Jit at it.

Dr.Jit's LLVM backend loads libLLVM at run time from ``DRJIT_LIBLLVM_PATH``. Dr.Jit 1.5 aborts
the whole process on LLVM 15 and 16 ("LLVM ERROR: Cannot select ... fmaximum"); LLVM 19 and 22
were seen to work, 17 and 18 are untested. :func:`configure` runs when :mod:`meshtwin` is
imported, before anything imports drjit, mitsuba or sionna, and sets ``DRJIT_LIBLLVM_PATH`` to the
newest usable library unless the user already set it. :func:`require_usable_llvm` is called on
the first use of Sionna and raises :class:`LLVMNotFoundError` with the package to install when no
usable library was found.

This module uses the standard library only, so the set-up script can run it before the virtual
environment exists: ``python3 meshtwin/_llvm.py`` prints the library it would use, or exits
with 1 and says what to install.
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys
from collections.abc import Iterable, MutableMapping, Sequence
from pathlib import Path

#: Environment variable Dr.Jit reads to locate libLLVM.
ENV_VAR = "DRJIT_LIBLLVM_PATH"

#: Oldest LLVM major version accepted. Dr.Jit 1.5 aborts on 15 and 16; 19 and 22 were seen to work
#: (docs/notes/sionna-rt-2.2-on-cpu.md); 17 and 18 are untested and therefore not accepted.
MIN_LLVM_VERSION = 19

#: Debian/Ubuntu package that provides a usable libLLVM on the machines this project targets.
SUGGESTED_PACKAGE = "libllvm19"

#: Environment variable that replaces the default search folders (separated by ``os.pathsep``).
SEARCH_ENV_VAR = "MESHTWIN_LLVM_SEARCH_DIRS"

#: Folders searched, in order, unless :data:`SEARCH_ENV_VAR` is set. ``llvm-*`` is expanded.
DEFAULT_SEARCH_DIRS: tuple[str, ...] = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/usr/lib/llvm-*/lib",
    "/usr/local/opt/llvm/lib",
    "/opt/homebrew/opt/llvm/lib",
)

# libLLVM-19.so, libLLVM-19.so.1, libLLVM-14.0.6.so.1
_DASH_NAME = re.compile(r"^libLLVM-(\d+)(?:\.\d+)*\.so(?:\.\d+)*$")
# libLLVM.so.19.1, libLLVM.so.22
_SOVERSION_NAME = re.compile(r"^libLLVM\.so\.(\d+)(?:\.\d+)*$")
# libLLVM.so / libLLVM.dylib inside .../llvm-19/lib or .../llvm@19/lib
_UNVERSIONED_NAME = re.compile(r"^libLLVM\.(?:so|dylib)$")
_VERSIONED_DIR = re.compile(r"llvm[-@](\d+)")


class LLVMNotFoundError(RuntimeError):
    """No libLLVM usable by Dr.Jit 1.5 was found (or the one configured is too old)."""


@dataclasses.dataclass(frozen=True, order=True)
class LLVMLibrary:
    """One libLLVM shared library found on disk.

    Attributes
    ----------
    version : int
        LLVM major version, parsed from the file or folder name.
    path : Path
        Absolute path of the shared library.
    """

    version: int
    path: Path


@dataclasses.dataclass(frozen=True)
class LLVMStatus:
    """Outcome of :func:`configure`.

    Attributes
    ----------
    path : str or None
        Value of ``DRJIT_LIBLLVM_PATH`` after configuration, ``None`` if it was left unset.
    source : str
        ``"user"`` (the variable was already set), ``"found"`` (set by meshtwin) or ``"none"``.
    version : int or None
        Major version of the selected library when it could be parsed.
    found : tuple of LLVMLibrary
        Every library found, newest first.
    """

    path: str | None
    source: str
    version: int | None
    found: tuple[LLVMLibrary, ...]


def parse_llvm_version(path: str | os.PathLike[str]) -> int | None:
    """Return the LLVM major version encoded in a library path, or ``None``.

    Parameters
    ----------
    path : str or PathLike
        A file such as ``/usr/lib/x86_64-linux-gnu/libLLVM-19.so.1`` or
        ``/usr/lib/llvm-19/lib/libLLVM.so``.
    """
    p = Path(path)
    for pattern in (_DASH_NAME, _SOVERSION_NAME):
        m = pattern.match(p.name)
        if m:
            return int(m.group(1))
    if _UNVERSIONED_NAME.match(p.name):
        for part in reversed(p.parts[:-1]):
            m = _VERSIONED_DIR.search(part)
            if m:
                return int(m.group(1))
    return None


def _expand(search_dirs: Iterable[str | os.PathLike[str]]) -> list[Path]:
    dirs: list[Path] = []
    for d in search_dirs:
        s = str(d)
        if "*" in s:
            head, _, tail = s.partition("*")
            parent = Path(head).parent
            prefix = Path(head).name
            if parent.is_dir():
                for child in sorted(parent.iterdir()):
                    if child.name.startswith(prefix):
                        dirs.append(Path(str(child) + tail))
        else:
            dirs.append(Path(s))
    return dirs


def find_llvm_libraries(
    search_dirs: Sequence[str | os.PathLike[str]] | None = None,
) -> tuple[LLVMLibrary, ...]:
    """List the libLLVM shared libraries in ``search_dirs``, newest version first.

    Parameters
    ----------
    search_dirs : sequence of path-like, optional
        Folders to scan (not recursively); an entry may contain one ``*`` wildcard in its last
        component but one (``/usr/lib/llvm-*/lib``). Defaults to the folders listed in the
        environment variable :data:`SEARCH_ENV_VAR` if it is set, else :data:`DEFAULT_SEARCH_DIRS`.

    Returns
    -------
    tuple of LLVMLibrary
        One entry per version (the first file seen for a version wins), sorted newest first.
    """
    if search_dirs is None:
        listed = os.environ.get(SEARCH_ENV_VAR)
        search_dirs = (
            [d for d in listed.split(os.pathsep) if d]
            if listed is not None
            else DEFAULT_SEARCH_DIRS
        )
    dirs = _expand(search_dirs)
    by_version: dict[int, LLVMLibrary] = {}
    for d in dirs:
        if not d.is_dir():
            continue
        for f in sorted(d.iterdir()):
            if not f.name.startswith("libLLVM"):
                continue
            version = parse_llvm_version(f)
            if version is None or version in by_version:
                continue
            if f.exists():  # skips dangling symlinks
                by_version[version] = LLVMLibrary(version, f.absolute())
    return tuple(sorted(by_version.values(), reverse=True))


_status: LLVMStatus | None = None


def configure(
    environ: MutableMapping[str, str] | None = None,
    search_dirs: Sequence[str | os.PathLike[str]] | None = None,
) -> LLVMStatus:
    """Set ``DRJIT_LIBLLVM_PATH`` to the newest usable libLLVM unless the user set it already.

    Parameters
    ----------
    environ : mutable mapping, optional
        Environment to read and update; defaults to :data:`os.environ`.
    search_dirs : sequence of path-like, optional
        Folders to scan, see :func:`find_llvm_libraries`.

    Returns
    -------
    LLVMStatus
        What was found and chosen. It is also remembered for :func:`require_usable_llvm`.
    """
    global _status
    env = os.environ if environ is None else environ
    found = find_llvm_libraries(search_dirs)
    user = env.get(ENV_VAR)
    if user:
        status = LLVMStatus(user, "user", parse_llvm_version(user), found)
    else:
        usable = [lib for lib in found if lib.version >= MIN_LLVM_VERSION]
        if usable:
            env[ENV_VAR] = str(usable[0].path)
            status = LLVMStatus(str(usable[0].path), "found", usable[0].version, found)
        else:
            status = LLVMStatus(None, "none", None, found)
    _status = status
    return status


def status() -> LLVMStatus:
    """Return the status of the last :func:`configure` call (running it if it never ran)."""
    return _status if _status is not None else configure()


def _install_hint() -> str:
    return (
        f"Install LLVM {MIN_LLVM_VERSION} or newer (Debian/Ubuntu: `apt-get install "
        f"{SUGGESTED_PACKAGE}`), or set {ENV_VAR} to the path of such a libLLVM shared library."
    )


def require_usable_llvm(current: LLVMStatus | None = None) -> str:
    """Check that Dr.Jit will load a usable libLLVM; return its path.

    Parameters
    ----------
    current : LLVMStatus, optional
        Status to check; defaults to :func:`status`.

    Raises
    ------
    LLVMNotFoundError
        When no library of version >= :data:`MIN_LLVM_VERSION` was found, or the user's
        ``DRJIT_LIBLLVM_PATH`` names a missing file or a version known to abort Dr.Jit.
    """
    st = status() if current is None else current
    problem = (
        "Dr.Jit 1.5 (used by Sionna RT 2.2) aborts the process on LLVM 15 and 16 "
        "('Cannot select ... fmaximum') and needs libLLVM "
        f"{MIN_LLVM_VERSION} or newer."
    )
    if st.source == "user":
        assert st.path is not None
        if not Path(st.path).exists():
            raise LLVMNotFoundError(
                f"{ENV_VAR}={st.path!r} does not exist. {problem} {_install_hint()}"
            )
        if st.version is not None and st.version < MIN_LLVM_VERSION:
            raise LLVMNotFoundError(
                f"{ENV_VAR}={st.path!r} is LLVM {st.version}. {problem} {_install_hint()}"
            )
        return st.path
    if st.path is None:
        seen = ", ".join(f"LLVM {lib.version} ({lib.path})" for lib in st.found) or "none"
        raise LLVMNotFoundError(
            f"No usable libLLVM found (seen: {seen}). {problem} {_install_hint()}"
        )
    return st.path


def _main(argv: Sequence[str]) -> int:
    env: dict[str, str] = dict(os.environ)
    st = configure(env, search_dirs=argv or None)
    try:
        path = require_usable_llvm(st)
    except LLVMNotFoundError as err:
        print(f"meshtwin: {err}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
