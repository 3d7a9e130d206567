"""One BLAS thread for the banded factorizations of mtp+'s refinement.

OpenBLAS threads its level-3 kernels, which the banded Cholesky of
:func:`recon.mtp.positions.solve_banded_spd` calls on blocks of about a hundred
rows. At that size the threads cost more than they bring: on a 2-core machine a
57-frame clip's refinement took 3.7 times the CPU time with two BLAS threads that
it takes with one, and when another process kept the second core busy the threads'
hand-offs made a run of a few seconds take 20-90 s (``monocap eval --all-shared``:
fair1 zombie walk mtp+ 55 s). threadpoolctl sets the thread count of whichever
BLAS numpy and scipy loaded, for the duration of a ``with`` block, and puts it back.
"""

from __future__ import annotations

from threadpoolctl import ThreadpoolController

_controller: ThreadpoolController | None = None


def one_blas_thread():
    """Return a context manager under which BLAS runs on one thread.

    The first call inspects the loaded libraries (about 1 ms); later ones reuse it.
    """
    global _controller
    if _controller is None:
        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")
