"""Training configuration: a dataclass resolved from the CLI and a YAML file in rl-zoo3's format.

Hyperparameter files (``train/configs/{ppo,sac}.yml``) hold one entry per env id and mode, in
rl-zoo3's ``hyperparams/*.yml`` format (the same file drives ``python -m rl_zoo3.train -conf
...``)::

    quad_env/RandomTrack-v0:            # learned from scratch
      n_envs: 16
      n_timesteps: !!float 2e6
      policy: MlpPolicy
      normalize: true                   # or "dict(norm_obs=True, norm_reward=False)"
      learning_rate: lin_3e-4           # rl-zoo3 linear schedule syntax
      policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
      env_kwargs: {}
    quad_env/RandomTrack-v0:residual:   # residual on a base controller (--residual BASE)
      residual_scale: 0.1
      include_estimates: false
      ...
    train:                              # settings rl-zoo3 does not know, per entry key
      quad_env/RandomTrack-v0:
        eval_tracks: [hover, helix-uncertain]
        checkpoint_freq: !!float 5e5

Lookup order for env ``E`` in mode ``M`` (``scratch`` or ``residual``): ``E:M`` (``E`` alone
for scratch), then ``default:M``, then ``default``. The entry found is merged with
``train[<its key>]`` (a key in both is an error). Keys other than the ``META_KEYS`` below are
passed to the algorithm's constructor. CLI flags override the file.

rl-zoo3 reads only the entry of its env id (or ``default``) and passes every key it does not
consume (``n_envs``, ``n_timesteps``, ``policy``, ``normalize``, ``env_kwargs`` and a few
others) to the algorithm, so those entries hold only such keys and algorithm arguments; the
project's own keys go in ``train:`` (``RL_ZOO3_KEYS`` lists what rl-zoo3 consumes).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["TrainConfig", "load_hyperparams", "resolve_schedule", "parse_kwargs", "CONFIG_DIR", "META_KEYS",
           "RL_ZOO3_KEYS", "PROJECT_SECTION"]

CONFIG_DIR = Path(__file__).resolve().parent / "configs"

#: Keys of a hyperparameter entry that are not algorithm constructor arguments.
META_KEYS = (
    "n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "eval_env_kwargs",
    "residual_scale", "include_estimates", "residual_gate", "residual_level",
    "residual_smoothing", "residual_penalty", "curriculum",
    "eval_freq", "eval_tracks", "checkpoint_freq", "validation_episodes", "normalize_freeze",
    "frame_stack", "callback", "env_wrapper", "vec_env_wrapper", "normalize_kwargs",
)

#: Keys that configure the residual wrapper (an entry with any of them needs a base controller).
RESIDUAL_KEYS = ("residual_scale", "include_estimates", "residual_gate", "residual_level",
                 "residual_smoothing", "residual_penalty")

#: Keys rl-zoo3 (2.x, ``ExperimentManager._preprocess_hyperparams``) consumes itself; every other
#: key of the entry it reads goes to the algorithm's constructor.
RL_ZOO3_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "monitor_kwargs",
                "frame_stack", "env_wrapper", "vec_env_wrapper", "callback")

#: Env keyword arguments that define what a policy reads and writes: evaluation envs get the
#: training env's values (``TrainConfig.policy_env_kwargs``), whatever the track.
POLICY_ENV_KEYS = ("action_type", "obs_options", "action_repeat", "ctrl_freq", "sim_freq",
                   "imu", "estimator", "ctbr_max_rates", "ctbr_gains", "ctbr_inertia")

#: Top-level key of the section with the project's own settings per entry.
PROJECT_SECTION = "train"


@dataclass
class TrainConfig:
    """Everything one training run needs (saved as ``config.yml`` beside the model)."""

    algo: str = "ppo"
    env_id: str = "quad_env/RandomTrack-v0"
    residual: str | None = None  # base controller registry name, or None (learned from scratch)
    timesteps: int = 1_000_000
    n_envs: int = 16
    seed: int = 0
    out: str = ""
    config_file: str | None = None
    policy: str = "MlpPolicy"
    hyperparams: dict = field(default_factory=dict)  # algorithm constructor kwargs (raw YAML values)
    normalize: dict | None = field(default_factory=lambda: {"norm_obs": True, "norm_reward": True})
    normalize_freeze: int = 0  # env steps after which VecNormalize statistics stay fixed (0: never)
    env_kwargs: dict = field(default_factory=dict)
    eval_env_kwargs: dict = field(default_factory=dict)
    residual_scale: float | list = 0.1
    include_estimates: bool = False
    residual_gate: list | None = None  # (m, m/s): fade the residual out near the reference
    residual_level: str = "action"  # "action" (normalized output) or "command" (before allocation)
    residual_smoothing: float = 0.0  # s: low-pass time constant of a command-level residual
    residual_penalty: float = 0.0  # weight w of the reward's residual cost -w |a_res|^2 (training only)
    curriculum: dict | None = None  # train.callbacks.CurriculumCallback schedule (None: off)
    # paper tracks (train.tracks.track) or "validation" (the training distribution on held-out
    # seeds); best/ is chosen on the first
    eval_tracks: list = field(default_factory=lambda: ["figure8-uncertain"])
    eval_freq: int = 200_000  # env steps (all envs together) between evaluations; 0 = never
    eval_episodes: int = 4  # episodes (seeds) on the randomized eval tracks; 1 on the others
    validation_episodes: int = 32  # episodes of the "validation" eval track (train.run._eval_spec)
    checkpoint_freq: int = 100_000  # env steps between checkpoints (K)
    max_wall_time: float | None = None  # seconds; stop (and save) when exceeded
    progress_bar: bool = True
    device: str = "cpu"
    threads: int = 0  # torch intra-op threads; 0: 1 in rollouts, update_threads in PPO's updates
    numba_threads: int = 0  # env kernel threads; 0: every core (train.callbacks.set_threads)
    # torch threads of PPO's updates with threads = 0; 0: the process's cores, fixed at the first
    # session (the count sets torch's summation order, so --resume keeps it)
    update_threads: int = 0
    verbose: int = 1

    @property
    def mode(self) -> str:
        return "residual" if self.residual else "scratch"

    def residual_kwargs(self) -> dict:
        """The residual wrapper's keyword arguments of ``train.envs.make_gym_vec`` (and of
        ``make_single``, ``make_sb3_vec``): the base (None: learned from scratch) and its
        options."""
        return {"residual": self.residual, "residual_scale": self.residual_scale,
                "include_estimates": self.include_estimates, "residual_gate": self.residual_gate,
                "residual_level": self.residual_level,
                "residual_smoothing": self.residual_smoothing,
                "residual_penalty": self.residual_penalty}

    def policy_env_kwargs(self) -> dict:
        """The env keyword arguments that the policy's inputs and outputs depend on, for
        every env it is evaluated on: ``POLICY_ENV_KEYS`` of ``env_kwargs`` (action type,
        observation options, decision rate), then ``eval_env_kwargs`` on top."""
        own = {k: self.env_kwargs[k] for k in POLICY_ENV_KEYS if k in self.env_kwargs}
        return {**own, **self.eval_env_kwargs}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown config keys: {', '.join(sorted(unknown))}")
        return cls(**d)

    def default_out(self) -> str:
        name = self.env_id.split("/")[-1].split("-v")[0].lower()
        mode = f"residual-{self.residual}" if self.residual else "scratch"
        return str(Path("runs") / f"{self.algo}-{name}-{mode}-s{self.seed}")


def _yaml():
    import yaml

    return yaml


def load_hyperparams(algo: str, env_id: str, mode: str, path: str | None = None,
                     entry: str | None = None) -> tuple[dict, str]:
    """The hyperparameter entry for (env, mode) from ``path`` (default
    ``train/configs/<algo>.yml``) and the key it came from; ``entry`` names one key
    explicitly (e.g. ``"quad_env/RandomTrack-v0:residual-command"``). Raises ``KeyError``
    listing the keys present when nothing matches."""
    yaml = _yaml()
    p = Path(path) if path else CONFIG_DIR / f"{algo}.yml"
    with open(p, encoding="utf-8") as fh:
        data = yaml.safe_load(fh) or {}
    if entry is not None:
        keys = [entry]
    else:
        keys = ([f"{env_id}:{mode}"] + ([env_id] if mode == "scratch" else [])
                + [f"default:{mode}", "default"])
    section = data.get(PROJECT_SECTION) or {}
    if not isinstance(section, dict):
        raise ValueError(f"{p}: the {PROJECT_SECTION!r} section must be a mapping of entry keys")
    for k in keys:
        if k in data:
            hyperparams = dict(data[k] or {})
            extra = dict(section.get(k) or {})
            both = sorted(set(hyperparams) & set(extra))
            if both:
                raise ValueError(f"{p}: {', '.join(both)} given both in entry {k!r} and in "
                                 f"{PROJECT_SECTION}[{k!r}]")
            return {**hyperparams, **extra}, k
    present = [str(k) for k in data if k != PROJECT_SECTION]
    raise KeyError(f"no hyperparameters for {env_id!r} ({mode}) in {p}; tried {keys}; "
                   f"present: {', '.join(present)}")


def resolve_schedule(value: Any):
    """rl-zoo3's schedule strings: ``"lin_3e-4"`` is a linear decay from 3e-4 to 0; numbers
    and callables pass through."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])

        def schedule(progress_remaining: float) -> float:
            return progress_remaining * start

        schedule.__qualname__ = f"linear_schedule({start})"
        return schedule
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            raise ValueError(f"cannot parse schedule {value!r} (use a number or lin_<number>)") from None
    return value


def parse_kwargs(value: Any) -> dict:
    """A mapping, or an rl-zoo3-style string such as ``"dict(net_arch=[64, 64],
    activation_fn=nn.Tanh)"`` (evaluated with ``dict``, ``nn`` (torch.nn) and ``math`` only)."""
    if value is None:
        return {}
    if isinstance(value, dict):
        out = dict(value)
    elif isinstance(value, str):
        ns: dict[str, Any] = {"dict": dict, "math": math, "__builtins__": {}}
        if "nn." in value:
            import torch.nn as nn

            ns["nn"] = nn
        out = eval(value, ns)  # noqa: S307 (trusted config files, as rl-zoo3 does)
        if not isinstance(out, dict):
            raise ValueError(f"expected a dict, got {value!r}")
    else:
        raise ValueError(f"expected a mapping or a dict(...) string, got {value!r}")
    if isinstance(out.get("activation_fn"), str):
        import torch.nn as nn

        out["activation_fn"] = getattr(nn, out["activation_fn"])
    return out


def parse_normalize(value: Any) -> dict | None:
    if value in (None, False, "false", "False"):
        return None
    if value in (True, "true", "True"):
        return {"norm_obs": True, "norm_reward": True}
    return parse_kwargs(value)


def build_config(*, algo: str, env_id: str, residual: str | None = None,
                 config_file: str | None = None, overrides: dict | None = None,
                 entry: str | None = None) -> TrainConfig:
    """A ``TrainConfig`` from the YAML entry for (env, mode) (or the key ``entry``), with
    ``overrides`` (CLI values that are not None) on top."""
    mode = "residual" if residual else "scratch"
    hp, _key = load_hyperparams(algo, env_id, mode, config_file, entry)
    residual_keys = sorted(set(hp) & set(RESIDUAL_KEYS))
    if entry is not None and residual is None and residual_keys:
        raise ValueError(f"entry {entry!r} configures a residual ({', '.join(residual_keys)}): "
                         "pass --residual BASE (e.g. --residual adaptive)")
    if entry is not None and residual is not None and not residual_keys:
        raise ValueError(f"entry {entry!r} has no residual settings ({', '.join(RESIDUAL_KEYS)}): "
                         "it is a from-scratch entry, drop --residual")
    cfg = TrainConfig(algo=algo, env_id=env_id, residual=residual, config_file=config_file)
    if "n_envs" in hp:
        cfg.n_envs = int(hp.pop("n_envs"))
    if "n_timesteps" in hp:
        cfg.timesteps = int(float(hp.pop("n_timesteps")))
    if "policy" in hp:
        cfg.policy = str(hp.pop("policy"))
    if "normalize" in hp:
        cfg.normalize = parse_normalize(hp.pop("normalize"))
    for k in ("env_kwargs", "eval_env_kwargs"):
        if k in hp:
            setattr(cfg, k, dict(hp.pop(k) or {}))
    if "residual_scale" in hp:
        cfg.residual_scale = hp.pop("residual_scale")
    if "include_estimates" in hp:
        cfg.include_estimates = bool(hp.pop("include_estimates"))
    if "residual_gate" in hp:
        g = hp.pop("residual_gate")
        cfg.residual_gate = None if g is None else [float(x) for x in g]
    if "residual_level" in hp:
        cfg.residual_level = str(hp.pop("residual_level"))
    if "residual_smoothing" in hp:
        cfg.residual_smoothing = float(hp.pop("residual_smoothing"))
    if "residual_penalty" in hp:
        cfg.residual_penalty = float(hp.pop("residual_penalty"))
    if "curriculum" in hp:
        cfg.curriculum = dict(hp.pop("curriculum") or {}) or None
    if "eval_tracks" in hp:
        cfg.eval_tracks = list(hp.pop("eval_tracks"))
    for k in ("eval_freq", "checkpoint_freq", "validation_episodes", "normalize_freeze"):
        if k in hp:
            setattr(cfg, k, int(float(hp.pop(k))))
    for k in META_KEYS:
        if k in hp:
            raise ValueError(f"hyperparameter {k!r} is not supported by this trainer")
    cfg.hyperparams = hp
    for k, v in (overrides or {}).items():
        if v is None:
            continue
        if k == "hyperparams":
            cfg.hyperparams = {**cfg.hyperparams, **v}
        elif not hasattr(cfg, k):
            raise ValueError(f"unknown config field {k!r}")
        else:
            setattr(cfg, k, v)
    if not cfg.out:
        cfg.out = cfg.default_out()
    return cfg
