"""A learned policy's actor network run in numpy from code-free files.

A trained stable-baselines3 actor (``MlpPolicy`` of PPO or SAC) is stored as

* ``NAME.safetensors``: its weight matrices and bias vectors (the safetensors format: a JSON
  header and raw little-endian arrays, nothing executable), and
* a ``"policy_network"`` record in ``NAME.json``: the architecture (hidden widths, activation,
  output head, action bounds) and the SHA-256 of the weights file.

Reading either file never runs code from it (no pickle, no ``eval``), unlike SB3's ``.zip``
whose ``data`` entry and VecNormalize ``.pkl`` are cloudpickle. Inference needs only numpy (and
the small ``safetensors`` package): no torch.

Forward pass (float32, the dtype SB3 computes in), for an observation ``x`` already normalized:

    h_0 = x,  h_{k+1} = act(W_k h_k + b_k)          (the ``hidden`` layers)
    mu  = W_mean h + b_mean
    gaussian (PPO):          a = clip(mu, low, high)                 (deterministic)
                             a = clip(mu + exp(log_std) * eps, low, high)
    squashed-gaussian (SAC): a = low + (tanh(mu) + 1) / 2 * (high - low)   (deterministic)
                             u = mu + exp(clamp(W_s h + b_s, -20, 2)) * eps, tanh(u) likewise

which is what ``model.predict`` computes for these policies (stochastic samples come from a
numpy generator, not torch's, so they are not bit-identical to SB3's).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from quad_env import validate

__all__ = ["FORMAT", "ACTIVATIONS", "MLPPolicy", "sha256_file"]

#: ``policy_network["format"]`` of the files this module reads.
FORMAT = "quad_env.mlp-policy/1"

ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, np.float32(0.0)),
    "elu": lambda x: np.where(x > 0, x, np.expm1(x)).astype(np.float32),
    "identity": lambda x: x,
}

KINDS = ("gaussian", "squashed-gaussian")


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class MLPPolicy:
    """The actor network with SB3's ``predict(obs, deterministic=...) -> (action, None)``.

    Args:
        hidden: ``[(W, b), ...]`` hidden layers, ``W`` of shape (out, in).
        mean: ``(W, b)`` of the output layer.
        activation: name in ``ACTIVATIONS``.
        kind: ``"gaussian"`` (PPO) or ``"squashed-gaussian"`` (SAC).
        action_low, action_high: the action space bounds.
        log_std: the state-independent log standard deviation (gaussian), or ``(W, b)`` of the
            log-std layer (squashed-gaussian).
        seed: seed of the generator used for stochastic actions.
        drop: ``(start, stop)``: observation entries removed before the first layer (the
            critic-only privileged block of ``train.policies.AsymmetricActorCriticPolicy``),
            or None.
    """

    def __init__(self, hidden, mean, activation: str, kind: str, action_low, action_high,
                 log_std=None, seed: int | None = None, drop=None) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation {activation!r} not supported; known: {', '.join(ACTIVATIONS)}")
        if kind not in KINDS:
            raise ValueError(f"policy kind {kind!r} not supported; known: {', '.join(KINDS)}")
        f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
        self.hidden = [(f32(W), f32(b)) for W, b in hidden]
        self.mean = (f32(mean[0]), f32(mean[1]))
        self.activation = activation
        self._act = ACTIVATIONS[activation]
        self.kind = kind
        self.low = f32(action_low)
        self.high = f32(action_high)
        if kind == "gaussian":
            self.log_std = None if log_std is None else f32(log_std)
        else:
            self.log_std = None if log_std is None else (f32(log_std[0]), f32(log_std[1]))
        in_dim = int(self.hidden[0][0].shape[1] if self.hidden else self.mean[0].shape[1])
        if drop is not None:
            start, stop = int(drop[0]), int(drop[1])
            if not 0 <= start < stop:
                raise ValueError(f"drop must be (start, stop) with 0 <= start < stop, got {drop!r}")
            self.drop = (start, stop)
            self.obs_dim = in_dim + stop - start
            if stop > self.obs_dim:
                raise ValueError(f"drop {drop!r} outside the observation (dim {self.obs_dim})")
        else:
            self.drop = None
            self.obs_dim = in_dim
        self.act_dim = int(self.mean[0].shape[0])
        self.rng = np.random.default_rng(seed)

    # ---- files ---------------------------------------------------------------------------
    @classmethod
    def from_files(cls, weights_path: str | Path, spec: dict, seed: int | None = None) -> "MLPPolicy":
        """Load ``weights_path`` (safetensors) described by ``spec`` (the ``policy_network``
        record). The file's SHA-256 must match ``spec["sha256"]`` and every tensor's shape the
        architecture; otherwise ``ValueError`` names what differs."""
        weights_path = Path(weights_path)
        if spec.get("format") != FORMAT:
            raise ValueError(f"{weights_path.name}: policy_network format {spec.get('format')!r}, "
                             f"this version reads {FORMAT!r}")
        if not weights_path.exists():
            raise FileNotFoundError(f"policy weights {weights_path} missing")
        want = spec.get("sha256")
        if want and sha256_file(weights_path) != want:
            raise ValueError(f"{weights_path}: SHA-256 differs from the one recorded in its JSON "
                             "(damaged or replaced weights file)")
        try:
            from safetensors.numpy import load_file
        except ImportError as e:  # pragma: no cover - a base dependency
            raise ImportError("reading policy weights needs the 'safetensors' package "
                              "(pip install safetensors)") from e
        t = load_file(str(weights_path))
        n_hidden = len(spec["hidden"])
        hidden = [(t[f"hidden.{i}.weight"], t[f"hidden.{i}.bias"]) for i in range(n_hidden)]
        mean = (t["mean.weight"], t["mean.bias"])
        if spec["kind"] == "gaussian":
            log_std = t.get("log_std")
        else:
            log_std = (t["log_std.weight"], t["log_std.bias"]) if "log_std.weight" in t else None
        pol = cls(hidden, mean, spec["activation"], spec["kind"], spec["action_low"],
                  spec["action_high"], log_std=log_std, seed=seed, drop=spec.get("drop"))
        pol._check(spec, weights_path.name)
        return pol

    def _check(self, spec: dict, where: str) -> None:
        widths = [W.shape[0] for W, _ in self.hidden]
        if widths != list(spec["hidden"]) or self.obs_dim != spec["obs_dim"] or \
                self.act_dim != spec["act_dim"]:
            raise ValueError(f"{where}: weights ({self.obs_dim} -> {widths} -> {self.act_dim}) do not "
                             f"match the architecture ({spec['obs_dim']} -> {spec['hidden']} -> "
                             f"{spec['act_dim']})")
        prev = self.obs_dim - (0 if self.drop is None else self.drop[1] - self.drop[0])
        for k, (W, b) in enumerate([*self.hidden, self.mean]):
            if W.shape != (W.shape[0], prev) or b.shape != (W.shape[0],):
                raise ValueError(f"{where}: layer {k} has weight {W.shape} and bias {b.shape}")
            prev = W.shape[0]
        if self.low.shape != (self.act_dim,) or self.high.shape != (self.act_dim,):
            raise ValueError(f"{where}: action bounds of shape {self.low.shape}, expected ({self.act_dim},)")

    def spec(self) -> dict:
        """The ``policy_network`` record (without ``sha256``, which ``save`` adds)."""
        return {"format": FORMAT, "kind": self.kind, "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "hidden": [int(W.shape[0]) for W, _ in self.hidden], "activation": self.activation,
                "action_low": self.low.tolist(), "action_high": self.high.tolist(),
                **({"drop": list(self.drop)} if self.drop is not None else {})}

    def tensors(self) -> dict[str, np.ndarray]:
        t = {}
        for i, (W, b) in enumerate(self.hidden):
            t[f"hidden.{i}.weight"], t[f"hidden.{i}.bias"] = W, b
        t["mean.weight"], t["mean.bias"] = self.mean
        if self.kind == "gaussian" and self.log_std is not None:
            t["log_std"] = self.log_std
        elif self.log_std is not None:
            t["log_std.weight"], t["log_std.bias"] = self.log_std
        return t

    def save(self, weights_path: str | Path) -> dict:
        """Write the weights (atomically: temporary file, then rename) and return the
        ``policy_network`` record with their SHA-256."""
        from safetensors.numpy import save_file

        from quad_env.atomic import atomic_write

        digest = []

        def write(tmp: str) -> None:
            save_file({k: np.ascontiguousarray(v) for k, v in self.tensors().items()}, tmp,
                      metadata={"format": FORMAT})
            digest.append(sha256_file(tmp))

        atomic_write(weights_path, write)
        return {**self.spec(), "sha256": digest[0]}

    # ---- inference -----------------------------------------------------------------------
    def _latent(self, x: np.ndarray) -> np.ndarray:
        if self.drop is not None:
            x = np.concatenate([x[:, :self.drop[0]], x[:, self.drop[1]:]], axis=1)
        h = x
        for W, b in self.hidden:
            h = self._act(h @ W.T + b)
        return h

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        x, single = validate.batch("observation", observation, self.obs_dim, np.float32)
        h = self._latent(x)
        mu = h @ self.mean[0].T + self.mean[1]
        if self.kind == "gaussian":
            if not deterministic:
                if self.log_std is None:
                    raise ValueError("stochastic actions need log_std, absent from these weights")
                mu = mu + np.exp(self.log_std) * self.rng.standard_normal(mu.shape).astype(np.float32)
            a = np.clip(mu, self.low, self.high)
        else:
            if not deterministic:
                if self.log_std is None:
                    raise ValueError("stochastic actions need the log-std layer, absent from these weights")
                ls = np.clip(h @ self.log_std[0].T + self.log_std[1], -20.0, 2.0)
                mu = mu + np.exp(ls) * self.rng.standard_normal(mu.shape).astype(np.float32)
            a = self.low + (0.5 * (np.tanh(mu) + 1.0)) * (self.high - self.low)
        a = a.astype(np.float32)
        return (a[0] if single else a), state

    def __call__(self, observation) -> np.ndarray:
        return self.predict(observation)[0]
