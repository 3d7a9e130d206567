"""A note for the first run after installing, while numba compiles the kernels.

The compiled kernels of ``recon`` and ``tracking`` are built on first use and cached beside
their modules (numba ``cache=True``); the first ``monocap run`` after installing spends
about 100 s on it, once (2026-12-23, the kick sample: 101 s, then 4 s). Without a word the
terminal looks stuck, so the commands that use the kernels say so first.
"""

from __future__ import annotations

import os
from pathlib import Path

NOTE = ("first run after installing: compiling the numerical kernels, about 1-2 minutes "
        "(once; they are cached for later runs)")
KERNEL_MODULES = ("recon/mtp/compiled_solve.py", "tracking/blob_kernels.py")
"""A module of each package whose cached kernels tell that the package was compiled."""


def compiled_before(root: Path | None = None) -> bool:
    """Return True if every module of :data:`KERNEL_MODULES` under ``root`` (default: the
    installed packages' folder) has a numba cache index beside it, or numba caches
    elsewhere (``NUMBA_CACHE_DIR``), where this check cannot look."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    for module in KERNEL_MODULES:
        path = root / module
        cache = path.parent / "__pycache__"
        if not any(cache.glob(f"{path.stem}.*.nbi")):
            return False
    return True


def first_run_note(root: Path | None = None) -> str | None:
    """Return :data:`NOTE` if the kernels have not been compiled yet, else None."""
    return None if compiled_before(root) else NOTE
