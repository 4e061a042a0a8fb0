"""Progress for long jobs: one line at once, then a line at least every ``every`` seconds.

``Heartbeat`` prints through ``log`` and, from a daemon thread, a "still working" line naming
the current stage whenever nothing was printed for ``every`` seconds (numba compiles through
llvmlite's ctypes calls and the kernels are ``nogil``, so the thread gets to run).
``jit_cache_is_cold()`` tells whether the compiled kernels still have to be built: the first
run then announces the compilation and how long it takes (``COLD_COMPILE_SECONDS``).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path
from typing import Callable

__all__ = ["Heartbeat", "jit_cache_is_cold", "COLD_COMPILE_SECONDS", "compile_notice"]

#: wall time of ``python -m quad_env.warmup`` on an empty cache (2-core Xeon VM, numba 0.68,
#: December 2026: two jobs 112-146 s, one process 150-204 s): ``(low, high)`` seconds
COLD_COMPILE_SECONDS = (100, 240)

_ROOT = Path(__file__).resolve().parent
#: modules whose kernels every simulation needs (cached as ``<module>.<function>-<line>.py*.nbi``)
_CORE_MODULES = [(_ROOT, "rng"), (_ROOT, "dynamics"), (_ROOT / "envs", "task"),
                 (_ROOT.parent / "policies", "core")]


def _cache_dirs(src_dir: Path) -> list[Path]:
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:  # numba then looks nowhere else
        return [Path(env)]
    dirs = [src_dir / "__pycache__"]
    try:
        from numba.misc.appdirs import AppDirs

        dirs.append(Path(AppDirs(appname="numba", appauthor=False).user_cache_dir))
    except ImportError:
        pass
    return dirs


def jit_cache_is_cold() -> bool:
    """True when some core module has no cached kernel index anywhere numba looks (a first
    run, or after the caches were deleted): its kernels compile on first use."""
    for src_dir, mod in _CORE_MODULES:
        if not (src_dir / f"{mod}.py").exists():
            continue
        found = False
        for d in _cache_dirs(src_dir):
            if not d.is_dir():
                continue
            # in-tree: __pycache__/<mod>.*.nbi; elsewhere numba nests by source path
            pattern = f"{mod}.*.nbi"
            if next(d.glob(pattern), None) is not None or (
                    d != src_dir / "__pycache__" and next(d.rglob(pattern), None) is not None):
                found = True
                break
        if not found:
            return True
    return False


def compile_notice(prefix: str) -> str | None:
    """The line announcing a first-time compilation (None when the cache is warm)."""
    if not jit_cache_is_cold():
        return None
    lo, hi = COLD_COMPILE_SECONDS
    return (f"{prefix} first run on this machine: compiling the numba kernels, about {lo}-{hi} s "
            f"on 2 cores (once: later runs load them from the cache)")


class Heartbeat:
    """Context manager: ``hb.log(msg)`` prints a line; ``hb.stage(name)`` names what runs now;
    a line ``"{prefix} ... {stage} ({elapsed} s)"`` appears whenever ``every`` seconds passed
    without output."""

    def __init__(self, prefix: str, every: float = 8.0,
                 log: Callable[[str], None] | None = None) -> None:
        self.prefix = prefix
        self.every = float(every)
        self._print = log or (lambda m: print(m, file=sys.stdout, flush=True))
        self._lock = threading.Lock()
        self._last = time.monotonic()
        self._t0 = self._last
        self._stage = "starting"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def log(self, msg: str) -> None:
        with self._lock:
            self._print(msg)
            self._last = time.monotonic()

    def stage(self, name: str) -> None:
        with self._lock:
            self._stage = name

    def _beat(self) -> None:
        while not self._stop.wait(0.5):
            with self._lock:
                now = time.monotonic()
                if now - self._last >= self.every:
                    self._print(f"{self.prefix} ... {self._stage} "
                                f"({now - self._t0:.0f} s elapsed)")
                    self._last = now

    def __enter__(self) -> "Heartbeat":
        self._thread = threading.Thread(target=self._beat, name="heartbeat", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
