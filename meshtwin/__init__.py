"""meshtwin: radio digital twins of a mmWave BS's surroundings, built from one camera image.

Importing the package only configures the libLLVM that Dr.Jit will use (see :mod:`meshtwin._llvm`)
and one OpenBLAS thread (below); every stage is imported on demand, e.g.
``from meshtwin import beams``.
"""

import os

# One OpenBLAS thread per process, set before numpy loads its BLAS (a value the user set is kept).
# With numpy 2.4.6 (OpenBLAS 0.3.31) threadpoolctl's limit (meshtwin.parallel.single_threaded)
# no longer made an in-process run's samples equal to the Dask workers' in the last bits; this
# does (tests/test_parallel.py).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from meshtwin import _llvm

__version__ = "0.1.0"

_llvm.configure()

__all__ = ["__version__"]
