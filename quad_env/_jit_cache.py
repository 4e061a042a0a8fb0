"""Where numba keeps the compiled kernels (``cache=True``): a fallback for read-only installs.

Numba caches each kernel next to its source (``__pycache__``), else in the user-wide cache
(``~/.cache/numba``, ``$XDG_CACHE_HOME/numba``), else in ``NUMBA_CACHE_DIR`` when set (checked
first). When none of these is writable (a read-only install and a read-only or missing HOME:
containers, shared clusters), numba's decorators raise "no locator available" and nothing
imports. ``ensure_writable_cache()`` runs before any kernel is defined: in that case it points
``NUMBA_CACHE_DIR`` at a private per-user directory under the system's temporary directory
(created with mode 0700 and used only when this user owns it and nobody else can write to it;
otherwise a fresh ``tempfile.mkdtemp``) and prints one warning line. Set ``NUMBA_CACHE_DIR``
yourself to choose the place (and to keep the cache across reboots).

``stamp_kernels_with_package_sources()`` runs next. Numba keys a cached kernel on a hash of its
own source file only, not of the modules it inlines or calls or takes constants from: after an
edit of ``quad_env/aero.py`` the plant kernels of ``quad_env/plant.py`` kept loading the old
physics from the cache, silently. Cache locators installed in front of numba's own add the
digest of every module of quad_env and policies (taken once per process, at import) to the
source stamp of those packages' kernels, so numba itself treats a kernel cached from other
sources as stale and compiles it again (a few minutes for all of them after any edit: `python
-m quad_env.warmup`). Nothing is deleted, and a process started before an edit stores its
kernels under its own (old) digest, which later processes do not accept.

``serialize_cache_writes()`` runs last. Numba stores a kernel's compiled signatures in one index
per kernel (signature -> data file) and updates it by reading it, picking the first free data
file name and writing both back, with no lock: two processes that compile different signatures
of the same kernel at once (parallel test workers, Ray or subprocess workers on a cold cache)
can both pick the same data file, and the index then sends one signature to the other's machine
code; and a load between numba's write of the index and that of the data file can run an old
data file. The update of this project's kernels (those stamped above) is made under an
exclusive ``flock`` on ``<index>.lock`` beside the index, their loads under a shared one; where
no lock can be taken (no ``fcntl``, no lock file, a file system without locks) numba's own save
and load run as before.
"""

from __future__ import annotations

import functools
import hashlib
import os
import stat
import sys
import tempfile
from pathlib import Path

__all__ = ["ensure_writable_cache", "cache_dir_is_writable",
           "stamp_kernels_with_package_sources", "package_digest", "serialize_cache_writes"]

# numba maps a kernel to its cache by os.path.abspath of its file (no symlinks resolved)
_ROOTS: list[str] = [os.path.dirname(os.path.abspath(__file__)),
                     os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                  "policies")]
_DIGEST: str | None = None


def _kernel_dirs() -> list[Path]:
    """The package directories whose modules define kernels with ``cache=True``: quad_env's
    and policies' (with their subpackages)."""
    dirs = []
    for root in map(Path, _ROOTS):
        if root.is_dir():
            dirs += sorted(p.parent for p in root.rglob("__init__.py"))
    return dirs


_KERNEL_DIRS = _kernel_dirs()


def cache_dir_is_writable(path: Path) -> bool:
    """What numba's locators check: the directory can be created and written to."""
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _user_wide_cache() -> Path | None:
    try:
        from numba.misc.appdirs import AppDirs
    except ImportError:  # an older or newer numba: let numba decide
        return None
    return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)


def _private_temp_dir() -> str:
    """A per-user directory in the temporary directory that only this user can write to."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    path = Path(tempfile.gettempdir()) / f"quad_env-numba-cache-{uid}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.lstat()
        if (stat.S_ISDIR(st.st_mode) and st.st_uid == uid
                and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
                and cache_dir_is_writable(path)):
            return str(path)
    except OSError:
        pass
    # someone else's (or a link): compiled kernels are loaded from the cache, so never share it
    return tempfile.mkdtemp(prefix="quad_env-numba-cache-")


def ensure_writable_cache() -> str | None:
    """Point numba at a temporary cache directory when it has no writable one; returns that
    directory (None when nothing had to change)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None  # the user's choice (numba reports itself if it is unusable)
    dirs = [d for d in _KERNEL_DIRS if d.is_dir()]
    if all(cache_dir_is_writable(d / "__pycache__") for d in dirs):
        return None
    user = _user_wide_cache()
    if user is None or cache_dir_is_writable(user):
        return None
    try:
        path = _private_temp_dir()
    except OSError:
        return None  # nowhere to write: numba's own error says so
    os.environ["NUMBA_CACHE_DIR"] = path
    try:  # numba may be imported already: its config read the environment then
        import numba.core.config as numba_config

        numba_config.CACHE_DIR = path
    except ImportError:
        pass
    print(f"quad_env: warning: no writable numba cache (neither {dirs[0] / '__pycache__'} "
          f"nor {user}); compiled kernels are cached in {path} (set NUMBA_CACHE_DIR to "
          f"choose the place)", file=sys.stderr, flush=True)
    return path


def _sources_digest(roots: list[str]) -> str:
    """sha256 over the relative path and bytes of every module under ``roots`` (hidden files,
    such as an editor's lock links, and unreadable files are skipped)."""
    h = hashlib.sha256()
    for root in roots:
        base = Path(root)
        if not base.is_dir():
            continue
        for f in sorted(base.rglob("*.py")):
            rel = f.relative_to(base)
            if any(part.startswith(".") for part in rel.parts) or not f.is_file():
                continue
            try:
                data = f.read_bytes()
            except OSError:
                continue
            h.update(f"{base.name}/{rel.as_posix()}\0".encode())
            h.update(data)
    return h.hexdigest()


def package_digest() -> str | None:
    """The digest the kernels of this process are stamped with (None before the locators are
    installed)."""
    return _DIGEST


def _covered(py_file: str) -> bool:
    path = os.path.abspath(py_file)
    return any(path.startswith(root + os.sep) for root in _ROOTS)


class _PackageStamped:
    """Mixin for numba's source-file locators: only this project's kernels, whose source stamp
    also carries the package digest."""

    @classmethod
    def from_function(cls, py_func, py_file):
        if not _covered(py_file):
            return None
        return super().from_function(py_func, py_file)

    def get_source_stamp(self):
        return (super().get_source_stamp(), _DIGEST)


def stamp_kernels_with_package_sources(*extra_roots: str) -> bool:
    """Install the locators (idempotent; ``extra_roots``: more package directories to cover,
    for tests) and take the digest of the sources. Returns False when this numba has no such
    locators (then kernels are cached as numba does by default)."""
    global _DIGEST
    for root in extra_roots:
        root = os.path.abspath(root)
        if root not in _ROOTS:
            _ROOTS.append(root)
    try:
        from numba.core import caching
    except ImportError:
        return False
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
    bases = [getattr(caching, n, None) or getattr(caching, "_" + n, None) for n in names]
    if impl is None or any(b is None for b in bases) or not hasattr(impl, "_locator_classes"):
        return False
    current = list(impl._locator_classes)
    ours = [c for c in current if issubclass(c, _PackageStamped)]
    if not ours:
        ours = [type(f"Stamped{b.__name__.lstrip('_')}", (_PackageStamped, b), {}) for b in bases]
        impl._locator_classes = ours + current
    try:
        _DIGEST = _sources_digest(_ROOTS)
    except (OSError, ValueError):
        _DIGEST = None
    return True


def _is_ours(cache_file) -> bool:
    """True for the cache file of a kernel stamped by ``_PackageStamped``: its source stamp is
    ``(numba's stamp, package digest)``."""
    stamp = getattr(cache_file, "_source_stamp", None)
    return (_DIGEST is not None and isinstance(stamp, tuple) and len(stamp) == 2
            and stamp[1] == _DIGEST)


def _lock_fd(index_path: str) -> int | None:
    """A descriptor of ``<index>.lock`` to flock (None when there is none to be had: a read-only
    directory and no lock file; a lock file made by another user opens read-only, which flock
    accepts)."""
    path = index_path + ".lock"
    try:
        return os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    except OSError:
        pass
    try:
        return os.open(path, os.O_RDONLY)
    except OSError:
        return None


def serialize_cache_writes() -> bool:
    """Make the index update of this project's cached kernels exclusive across processes, and
    their loads shared (idempotent). Returns False when this numba or this platform offers no
    way to do it.

    numba's save writes the index first and the data file after it: a load in another process
    between the two would find the new index entry and an old data file of the same name (data
    file names restart at 1 in a stale index), and run it. A load therefore takes the same lock
    shared. Where no lock can be taken (no lock file, a file system without flock) numba's own
    save and load run unlocked, as without this."""
    try:
        import fcntl
        from numba.core.caching import IndexDataCacheFile
    except ImportError:
        return False
    save = getattr(IndexDataCacheFile, "save", None)
    load = getattr(IndexDataCacheFile, "load", None)
    if save is None or load is None:
        return False
    if getattr(save, "_quad_env_serialized", False):
        return True

    def locked(method, mode):
        @functools.wraps(method)
        def wrapper(self, *args):
            index_path = getattr(self, "_index_path", None)
            fd = _lock_fd(index_path) if index_path is not None and _is_ours(self) else None
            if fd is None:
                return method(self, *args)
            try:
                try:
                    fcntl.flock(fd, mode)
                except OSError:  # (no locks on this file system)
                    return method(self, *args)
                return method(self, *args)
            finally:
                os.close(fd)  # releases the lock

        wrapper._quad_env_serialized = True
        return wrapper

    # (numba's save reads the index again inside: under the lock it sees every earlier write)

    IndexDataCacheFile.save = locked(save, fcntl.LOCK_EX)
    IndexDataCacheFile.load = locked(load, fcntl.LOCK_SH)
    return True
