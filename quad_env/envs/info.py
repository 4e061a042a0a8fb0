"""The ``info`` dictionaries of the environments, read from the kernel's output rows
(``records.INFO``) by name."""

from __future__ import annotations

from typing import Any

import numpy as np

from quad_env import records as rec

__all__ = ["single_info", "vector_info"]


def _info_templates():
    """info key -> (offset in Y, width; 0: a scalar) of the plant state and the reference."""
    def fields(record, start, names):
        return {key: (start + record.offset(name),
                      0 if record.field(name).size == 1 else record.field(name).size)
                for key, name in names}
    ref = fields(rec.REFERENCE, rec.Y_REF, [
        ("position", "position"), ("velocity", "velocity"), ("acceleration", "acceleration"),
        ("jerk", "jerk"), ("snap", "snap"), ("yaw", "yaw"), ("yaw_rate", "yaw_rate"),
        ("yaw_acc", "yaw_acc"), ("attitude_mode", "attitude_mode"), ("R_d", "att_rotation"),
        ("w_d", "att_rates"), ("w_d_dot", "att_acc")])
    state = fields(rec.PLANT_STATE, rec.Y_STATE, [(n, n) for n in rec.PLANT_STATE.names])
    return state, ref


_STATE_FIELDS, _REF_FIELDS = _info_templates()
_REASONS = np.array(rec.TERMINATION_REASONS, dtype=object)


_J, _W, _PE = rec.Y_J, rec.Y_WRENCH, rec.Y_PERR
_TERMS = slice(rec.Y_TERMS, rec.Y_TERMS + rec.N_TERMS)


def _single_views(fields: dict[str, tuple[int, int]]):
    """[(key, start, stop, kind)] of a template; kind 0: a scalar, 1: a vector, 2: a 3x3."""
    return [(k, o, o + max(w, 1), 0 if w == 0 else (2 if w == 9 else 1))
            for k, (o, w) in fields.items()]


_STATE_VIEWS = _single_views(_STATE_FIELDS)
_REF_VIEWS = _single_views(_REF_FIELDS)


def _single_group(y: np.ndarray, v: list, views) -> dict[str, Any]:
    return {k: (v[a] if kind == 0 else y[a:b] if kind == 1 else y[a:b].reshape(3, 3))
            for k, a, b, kind in views}


def single_info(Y: np.ndarray) -> dict[str, Any]:
    """The ``info`` dict of a one-vehicle output ``Y`` (1, YD), not reused afterwards: the
    arrays in the dict are views of it."""
    y = Y[0]
    v = y.tolist()
    return {
        "reward_terms": dict(zip(rec.REWARD_TERMS, v[_TERMS])),
        "termination": rec.TERMINATION_REASONS[int(v[rec.Y_CODE])],
        "time": v[rec.Y_TIME],
        "true_mass": v[rec.Y_MASS],
        "true_inertia": y[_J:_J + 9].reshape(3, 3),
        "applied_wrench": y[_W:_W + 4],
        "saturated": v[rec.Y_SAT] != 0.0,
        "position_error": y[_PE:_PE + 3],
        "state": _single_group(y, v, _STATE_VIEWS),
        "reference": _single_group(y, v, _REF_VIEWS),
        "wind": y[rec.Y_WIND:rec.Y_WIND + 3],
        "aero_force": y[rec.Y_AERO:rec.Y_AERO + 3],
        "aero_torque": y[rec.Y_AERO + 3:rec.Y_AERO + 6],
    }


def _vfield(Y: np.ndarray, off: int, width: int):
    n = Y.shape[0]
    if width == 0:
        return Y[:, off]
    if width == 9:
        return Y[:, off:off + 9].reshape(n, 3, 3)
    return Y[:, off:off + width]


def _with_masks(d: dict, mask: np.ndarray) -> dict:
    out = {}
    for k, v in d.items():
        out[k] = _with_masks(v, mask) if isinstance(v, dict) else v
        out["_" + k] = mask
    return out


def vector_info(Y: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
    """Gymnasium vector ``info`` (the layout ``SyncVectorEnv`` builds from the single envs'
    infos): every key has an (N, ...) array and a boolean ``_key`` mask; ``mask`` (read-only,
    shared by all keys) says which sub-envs reported. Rows outside ``mask`` must be zero."""
    c = Y[:, rec.Y_CODE]
    names = _REASONS[c.astype(np.intp)] if c.any() else np.full(Y.shape[0], None, dtype=object)
    d = {
        "reward_terms": {name: Y[:, rec.Y_TERMS + k] for k, name in enumerate(rec.REWARD_TERMS)},
        "termination": names,
        "time": Y[:, rec.Y_TIME],
        "true_mass": Y[:, rec.Y_MASS],
        "true_inertia": _vfield(Y, rec.Y_J, 9),
        "applied_wrench": Y[:, rec.Y_WRENCH:rec.Y_WRENCH + 4],
        "saturated": Y[:, rec.Y_SAT] != 0.0,
        "position_error": Y[:, rec.Y_PERR:rec.Y_PERR + 3],
        "state": {k: _vfield(Y, o, w) for k, (o, w) in _STATE_FIELDS.items()},
        "reference": {k: _vfield(Y, o, w) for k, (o, w) in _REF_FIELDS.items()},
        "wind": Y[:, rec.Y_WIND:rec.Y_WIND + 3],
        "aero_force": Y[:, rec.Y_AERO:rec.Y_AERO + 3],
        "aero_torque": Y[:, rec.Y_AERO + 3:rec.Y_AERO + 6],
    }
    return _with_masks(d, mask)
