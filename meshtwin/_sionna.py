"""The one entry point through which meshtwin imports Sionna RT (and with it Mitsuba and Dr.Jit).

Adapters call :func:`import_sionna_rt` instead of ``import sionna.rt`` so that a missing or too old
libLLVM gives a clear :class:`meshtwin._llvm.LLVMNotFoundError` instead of a process abort deep
inside Dr.Jit, and so that one place picks the Mitsuba variant Sionna RT runs on
(:func:`choose_variant`): the CUDA one where Dr.Jit finds a CUDA device, else the LLVM (CPU) one;
``MESHTWIN_RT_DEVICE=cpu`` or ``cuda`` forces it.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType

from meshtwin import _llvm

__all__ = [
    "DEVICE_ENV_VAR",
    "RT_VARIANTS",
    "choose_variant",
    "import_sionna_rt",
    "rt_variant",
    "set_jit_threads",
]

#: The Mitsuba variant of each device Sionna RT can run on (mono, polarized: Sionna RT 2.2's).
RT_VARIANTS = {"cuda": "cuda_ad_mono_polarized", "cpu": "llvm_ad_mono_polarized"}

#: Environment variable that forces the device: ``auto`` (default), ``cpu`` or ``cuda``.
DEVICE_ENV_VAR = "MESHTWIN_RT_DEVICE"


def choose_variant(requested: str | None, cuda_available: bool) -> str:
    """The Mitsuba variant to run Sionna RT on.

    Parameters
    ----------
    requested : {"auto", "cpu", "cuda"} or None
        The value of :data:`DEVICE_ENV_VAR` (None or "" mean ``auto``).
    cuda_available : bool
        Whether Dr.Jit finds a CUDA device.

    Raises
    ------
    ValueError
        An unknown request, or ``cuda`` without a CUDA device.

    Examples
    --------
    >>> choose_variant(None, False), choose_variant("auto", True)
    ('llvm_ad_mono_polarized', 'cuda_ad_mono_polarized')
    """
    req = (requested or "auto").strip().lower()
    if req not in ("auto", *RT_VARIANTS):
        raise ValueError(f"{DEVICE_ENV_VAR}={requested!r}: expected auto, cpu or cuda")
    if req == "cuda" and not cuda_available:
        raise ValueError(
            f"{DEVICE_ENV_VAR}=cuda, but Dr.Jit finds no CUDA device (driver and GPU needed); "
            "unset it to run on the CPU"
        )
    if req == "auto":
        req = "cuda" if cuda_available else "cpu"
    return RT_VARIANTS[req]


def _cuda_available() -> bool:
    import drjit as dr

    try:
        return bool(dr.has_backend(dr.JitBackend.CUDA))
    except Exception:  # pragma: no cover - a broken CUDA install reads as none
        return False


def rt_variant() -> str:
    """The Mitsuba variant Sionna RT runs on in this process (imports it)."""
    import_sionna_rt()
    import mitsuba as mi

    return str(mi.variant())


def import_sionna_rt() -> ModuleType:
    """Import and return :mod:`sionna.rt` after checking that Dr.Jit has a usable libLLVM.

    Raises
    ------
    meshtwin._llvm.LLVMNotFoundError
        When no libLLVM >= 19 is configured (the message names the package to install).
    ImportError
        When sionna-rt itself is not installed (the message says how to install it).
    ValueError
        :data:`DEVICE_ENV_VAR` asks for an unknown device, or CUDA where there is none.
    """
    if "sionna.rt" in sys.modules:
        return sys.modules["sionna.rt"]
    _llvm.require_usable_llvm()
    try:
        import mitsuba as mi

        if mi.variant() is None:  # else someone chose already: Sionna RT runs on that
            mi.set_variant(choose_variant(os.environ.get(DEVICE_ENV_VAR), _cuda_available()))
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
