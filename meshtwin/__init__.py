"""meshtwin: radio digital twins of a mmWave BS's surroundings, built from one camera image.

Importing the package only configures the libLLVM that Dr.Jit will use (see :mod:`meshtwin._llvm`);
every stage is imported on demand, e.g. ``from meshtwin import beams``.
"""

from meshtwin import _llvm

__version__ = "0.1.0"

_llvm.configure()

__all__ = ["__version__"]
