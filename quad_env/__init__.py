"""quad_env: fast batched quadrotor simulation and Gymnasium environments."""

from quad_env.params import QuadrotorParams

__all__ = [
    "QuadrotorParams",
    "QuadrotorEnv",
    "QuadrotorVectorEnv",
    "Randomization",
    "TrackOptions",
    "OBS_LAYOUT",
]
__version__ = "0.1.0"

# ---- a writable JIT cache before any kernel is defined (read-only installs, see _jit_cache) ----
from quad_env._jit_cache import ensure_writable_cache as _ensure_writable_cache  # noqa: E402
from quad_env._jit_cache import serialize_cache_writes as _serialize_cache_writes  # noqa: E402
from quad_env._jit_cache import stamp_kernels_with_package_sources as _stamp_kernels  # noqa: E402

_ensure_writable_cache()
_stamp_kernels()  # a cached kernel of other package sources is stale (numba checks its own file)
_serialize_cache_writes()  # parallel processes that compile the same kernel keep its index whole

# ---- passive OpenMP waiting for numba's threads, before its OpenMP layer loads (threads.py) ----
from quad_env import threads as _threads  # noqa: E402

_threads.configure()

# ---- environments: registered here, built lazily (no compiled code, torch or SB3 at import) ----
from quad_env.envs.registration import register_envs as _register_envs  # noqa: E402

_register_envs()

_LAZY = {"QuadrotorEnv", "QuadrotorVectorEnv", "Randomization", "TrackOptions", "OBS_LAYOUT"}


#: submodules loaded on first attribute access (``quad_env.sb3.make_sb3_vec_env`` after a plain
#: ``import quad_env``; SB3 itself is imported only when a VecEnv is made)
_LAZY_MODULES = {"sb3", "envs", "dynamics", "so3", "rng", "sensors", "scenarios", "trajectories",
                 "params", "progress", "threads", "warmup"}


def __getattr__(name: str):
    if name in _LAZY:
        from quad_env import envs

        return getattr(envs, name)
    if name in _LAZY_MODULES:
        import importlib

        return importlib.import_module(f"quad_env.{name}")
    raise AttributeError(f"module 'quad_env' has no attribute {name!r}")
