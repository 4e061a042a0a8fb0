"""``import quad_env`` works on a read-only install with no writable HOME (issue 16, item 6):
numba's JIT cache falls back to a private temporary directory, with one warning line."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import quad_env
from quad_env import _jit_cache

ROOT = Path(quad_env.__file__).resolve().parent.parent
PROBE = ("import quad_env; from quad_env import rng; "
         "print('draw', rng.uniform_array(1, 0, 0, 0, 3).tolist())")


def _read_only_install(tmp_path: Path) -> Path:
    """A copy of the packages where no ``__pycache__`` can be made (a plain file blocks each
    one: effective even for root, whom permission bits do not stop), read-only for others."""
    site = tmp_path / "site"
    for pkg in ("quad_env", "policies"):
        shutil.copytree(ROOT / pkg, site / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc", "*.pyc"))
    for d in [p for p in site.rglob("*") if p.is_dir()] + [site]:
        if any(d.glob("*.py")):
            (d / "__pycache__").write_text("not a directory\n")
    for p in site.rglob("*"):
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    return site


def _run(site: Path, home: Path, tmpdir: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH")}
    env.update(PYTHONPATH=str(site), HOME=str(home), TMPDIR=str(tmpdir),
               PYTHONDONTWRITEBYTECODE="1", NUMBA_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                          text=True, timeout=300, cwd=str(tmpdir))


def test_import_on_read_only_install_and_home_falls_back_to_a_temp_cache(tmp_path):
    site = _read_only_install(tmp_path)
    home = tmp_path / "home-is-a-file"  # ~/.cache/numba cannot be created
    home.write_text("")
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    first = _run(site, home, tmpdir)
    assert first.returncode == 0, first.stderr
    assert "no locator available" not in first.stderr
    warning = [line for line in first.stderr.splitlines() if "quad_env: warning" in line]
    assert len(warning) == 1 and "NUMBA_CACHE_DIR" in warning[0], first.stderr
    cache = tmpdir / f"quad_env-numba-cache-{os.getuid()}"
    assert str(cache) in warning[0]
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    assert any(cache.rglob("*.nbi")), "kernels were not cached in the fallback directory"
    # a second process finds the same cache (and prints the same single line)
    second = _run(site, home, tmpdir)
    assert second.returncode == 0 and second.stdout == first.stdout, second.stderr
    assert sum("quad_env: warning" in x for x in second.stderr.splitlines()) == 1


def test_writable_install_needs_no_fallback(monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert _jit_cache.ensure_writable_cache() is None
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/somewhere/chosen")
    assert _jit_cache.ensure_writable_cache() is None  # the user's choice is left alone


def test_shared_temp_dir_owned_by_nobody_else_is_not_trusted(tmp_path, monkeypatch):
    """Cached kernels are loaded as code: a pre-made, world-writable directory of the fixed
    name is not used; a fresh private one is."""
    monkeypatch.setattr(_jit_cache.tempfile, "tempdir", str(tmp_path))
    planted = tmp_path / f"quad_env-numba-cache-{os.getuid()}"
    planted.mkdir()
    planted.chmod(0o777)
    got = Path(_jit_cache._private_temp_dir())
    assert got != planted and got.parent == tmp_path
    assert stat.S_IMODE(got.stat().st_mode) == 0o700


_KERNEL_PROBE = """
import sys
import time
from quad_env import _jit_cache
_jit_cache.stamp_kernels_with_package_sources(sys.argv[1])
sys.path.insert(0, sys.argv[2])
from pkg.kernel import scaled
print("value", scaled(2.0))
"""


def _run_probe(site: Path, cache: Path) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", _KERNEL_PROBE, str(site / "pkg"), str(site)],
                         env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.split("value")[-1].strip()


def test_a_cached_kernel_is_recompiled_when_a_module_it_takes_a_constant_from_changes(tmp_path):
    # numba checks a cached kernel against its own file only: with the package digest in the
    # source stamp an edit of gain.py (not kernel.py) must still reach the kernel
    site = tmp_path / "site"
    pkg = site / "pkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "gain.py").write_text("K = 3.0\n")
    (pkg / "kernel.py").write_text(
        "import numba\nfrom pkg.gain import K\n\n"
        "@numba.njit(cache=True)\ndef scaled(x):\n    return K * x\n")
    cache = tmp_path / "cache"
    assert _run_probe(site, cache) == "6.0"
    assert any(cache.rglob("*.nbi"))  # it was cached
    assert _run_probe(site, cache) == "6.0"
    # (a new size: Python's own .pyc check reads mtime and size, and this edit comes within
    # the same second)
    (pkg / "gain.py").write_text("K = 5.25\n")
    assert _run_probe(site, cache) == "10.5"


def test_the_project_kernels_are_stamped_with_the_digest_of_the_sources():
    from numba.core import caching

    assert _jit_cache.package_digest() is not None
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    assert issubclass(impl._locator_classes[0], _jit_cache._PackageStamped)
    dirs = {d.name for d in _jit_cache._kernel_dirs()}
    assert dirs >= {"quad_env", "envs", "sensors", "trajectories", "policies", "laws"}
    # a plant kernel's cache entry carries the digest
    from quad_env.plant import _step_serial

    stamp = _step_serial._cache._impl.locator.get_source_stamp()
    assert stamp[1] == _jit_cache.package_digest()


_SIGNATURE_PROBE = """
import sys
from numba.core.caching import IndexDataCacheFile
from quad_env import _jit_cache
_jit_cache.stamp_kernels_with_package_sources(sys.argv[1])
_jit_cache.serialize_cache_writes()
locked_save, locked_load = IndexDataCacheFile.save, IndexDataCacheFile.load

def announced(method, word):  # says when the probe's kernel reaches the cache, then goes on
    def wrapper(self, *args):
        if self._index_name.startswith("kernel.scaled"):
            print(word, flush=True)
        return method(self, *args)
    return wrapper

IndexDataCacheFile.save = announced(locked_save, "saving")
IndexDataCacheFile.load = announced(locked_load, "loading")
sys.path.insert(0, sys.argv[2])
from pkg.kernel import scaled
arg = int(sys.argv[3]) if sys.argv[3].isdigit() else float(sys.argv[3])
print("value", scaled(arg), flush=True)
print("hits", sum(scaled.stats.cache_hits.values()), "misses",
      sum(scaled.stats.cache_misses.values()), flush=True)
"""


def _signature_probe(site: Path, cache: Path, arg: str, log: Path) -> subprocess.Popen:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "NUMBA_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-c", _SIGNATURE_PROBE, str(site / "pkg"), str(site),
                             arg], env=env, stdout=subprocess.PIPE, stderr=log.open("w"),
                            text=True)


def _wait_for(proc: subprocess.Popen, word: str) -> None:
    for line in proc.stdout:
        if line.strip() == word:
            return
    raise AssertionError(f"the probe exited ({proc.wait()}) before {word!r}")


def test_a_kernels_cache_index_is_updated_under_an_exclusive_lock_and_read_under_a_shared_one(
        tmp_path):
    """Two processes that compile different signatures of one kernel must not both take the
    same data file, and a load must not run between numba's write of the index and of the data:
    while another process holds the index's lock, a compile's save waits (no new data file
    appears) and, while it holds the lock exclusively, so does a load; both complete once the
    lock is released, and a later process loads both signatures from the cache."""
    import fcntl

    site = tmp_path / "site"
    pkg = site / "pkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "kernel.py").write_text(
        "import numba\n\n@numba.njit(cache=True)\ndef scaled(x):\n    return 3 * x\n")
    cache = tmp_path / "cache"
    log = tmp_path / "probe.log"
    first = _signature_probe(site, cache, "2.0", log)
    out, _ = first.communicate(timeout=300)
    assert first.returncode == 0 and "value 6.0" in out, log.read_text()
    (index,) = cache.rglob("*.nbi")
    assert len(list(cache.rglob("*.nbc"))) == 1
    fd = os.open(str(index) + ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        # held shared: loads go on, a save waits
        fcntl.flock(fd, fcntl.LOCK_SH)
        compiler = _signature_probe(site, cache, "2", log)  # a new signature (int64)
        _wait_for(compiler, "saving")
        time.sleep(1.0)  # (an unlocked save takes milliseconds)
        assert compiler.poll() is None
        assert len(list(cache.rglob("*.nbc"))) == 1  # the save waits for the lock
        fcntl.flock(fd, fcntl.LOCK_UN)
        out, _ = compiler.communicate(timeout=300)
        assert compiler.returncode == 0 and "value 6\n" in out, log.read_text()
        assert len(list(cache.rglob("*.nbc"))) == 2
        # held exclusively (a save in progress): a load waits
        fcntl.flock(fd, fcntl.LOCK_EX)
        loader = _signature_probe(site, cache, "2.0", log)  # cached
        _wait_for(loader, "loading")
        time.sleep(1.0)
        assert loader.poll() is None
    finally:
        os.close(fd)
    out, _ = loader.communicate(timeout=300)
    assert loader.returncode == 0 and "value 6.0\n" in out and "hits 1 misses 0" in out, out
    for arg, value in (("2.0", "6.0"), ("2", "6")):
        third = _signature_probe(site, cache, arg, log)
        out, _ = third.communicate(timeout=300)
        assert third.returncode == 0 and f"value {value}\n" in out, log.read_text()
        assert "hits 1 misses 0" in out, out  # loaded from the cache, not compiled
