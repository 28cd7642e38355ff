"""The one entry point through which meshtwin imports Sionna RT (and with it Mitsuba and Dr.Jit).

Adapters call :func:`import_sionna_rt` instead of ``import sionna.rt`` so that a missing or too old
libLLVM gives a clear :class:`meshtwin._llvm.LLVMNotFoundError` instead of a process abort deep
inside Dr.Jit.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

from meshtwin import _llvm


def import_sionna_rt() -> ModuleType:
    """Import and return :mod:`sionna.rt` after checking that Dr.Jit has a usable libLLVM.

    Raises
    ------
    meshtwin._llvm.LLVMNotFoundError
        When no libLLVM >= 19 is configured (the message names the package to install).
    ImportError
        When sionna-rt itself is not installed (the message says how to install it).
    """
    if "sionna.rt" in sys.modules:
        return sys.modules["sionna.rt"]
    _llvm.require_usable_llvm()
    try:
        return importlib.import_module("sionna.rt")
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError(
            "meshtwin needs sionna-rt 2.2; install the project with `make test` or "
            "`pip install -e .` (error: " + str(err) + ")"
        ) from err


def set_jit_threads(count: int) -> None:
    """Let Dr.Jit's LLVM backend use ``count`` threads in this process (its default: all cores).

    A LocalCluster runs one worker process per core, so each worker's ray tracing uses one
    thread instead of every worker using every core. Results do not depend on it (checked in the
    tests).
    """
    import_sionna_rt()
    import drjit as dr

    if dr.thread_count() != int(count):
        dr.set_thread_count(int(count))
