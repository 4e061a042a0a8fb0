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
import time
from quad_env import _jit_cache
_jit_cache.stamp_kernels_with_package_sources(sys.argv[1])
_jit_cache.serialize_cache_writes()
sys.path.insert(0, sys.argv[2])
from pkg.kernel import scaled
print("calling", flush=True)
print("value", scaled(int(sys.argv[3])) if sys.argv[3].isdigit() else scaled(float(sys.argv[3])))
print("hits", sum(scaled.stats.cache_hits.values()), "misses", sum(scaled.stats.cache_misses.values()))
"""


def _signature_probe(site: Path, cache: Path, arg: str) -> subprocess.Popen:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "NUMBA_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-c", _SIGNATURE_PROBE, str(site / "pkg"), str(site),
                             arg], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def test_a_kernels_cache_index_is_updated_under_an_exclusive_lock(tmp_path):
    """Two processes that compile different signatures of one kernel must not both take the
    same data file: while another process holds the index's lock, a compile's save waits (no
    new data file appears) and completes once the lock is released, and a later process then
    loads both signatures from the cache."""
    import fcntl

    site = tmp_path / "site"
    pkg = site / "pkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "kernel.py").write_text(
        "import numba\n\n@numba.njit(cache=True)\ndef scaled(x):\n    return 3 * x\n")
    cache = tmp_path / "cache"
    first = _signature_probe(site, cache, "2.0")
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0 and "value 6.0" in out, err
    (index,) = cache.rglob("*.nbi")
    assert len(list(cache.rglob("*.nbc"))) == 1
    fd = os.open(str(index) + ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        second = _signature_probe(site, cache, "2")  # a new signature (int64)
        assert second.stdout.readline().strip() == "calling"
        time.sleep(3.0)  # (compiling this kernel takes a fraction of that)
        assert second.poll() is None, second.stderr.read()
        assert len(list(cache.rglob("*.nbc"))) == 1  # its save waits for the lock
    finally:
        os.close(fd)
    out, err = second.communicate(timeout=300)
    assert second.returncode == 0 and "value 6" in out, err
    assert len(list(cache.rglob("*.nbc"))) == 2
    for arg, value in (("2.0", "6.0"), ("2", "6")):
        third = _signature_probe(site, cache, arg)
        out, err = third.communicate(timeout=300)
        assert third.returncode == 0 and f"value {value}\n" in out, err
        assert "hits 1 misses 0" in out, out  # loaded from the cache, not compiled
