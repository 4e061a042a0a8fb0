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


def _group_source(fields: dict[str, tuple[int, int]]) -> str:
    """Source of a dict display reading a template's fields from ``y`` / ``v`` (literal
    offsets, computed from the records here)."""
    items = []
    for k, (o, w) in fields.items():
        if w == 0:
            items.append(f"{k!r}: v[{o}]")
        elif w == 9:
            items.append(f"{k!r}: y[{o}:{o + 9}].reshape(3, 3)")
        else:
            items.append(f"{k!r}: y[{o}:{o + w}]")
    return "{" + ", ".join(items) + "}"


# ``single_info`` runs once per step of a single env: a function with the offsets as literals
# (generated from the records at import) costs ~2 us less per step than looking them up
_SINGLE_INFO_SRC = f"""
def single_info(Y):
    y = Y[0]
    v = y.tolist()
    return {{
        "reward_terms": dict(zip(REWARD_TERMS, v[{rec.Y_TERMS}:{rec.Y_TERMS + rec.N_TERMS}])),
        "termination": TERMINATION_REASONS[int(v[{rec.Y_CODE}])],
        "time": v[{rec.Y_TIME}],
        "true_mass": v[{rec.Y_MASS}],
        "true_inertia": y[{_J}:{_J + 9}].reshape(3, 3),
        "applied_wrench": y[{_W}:{_W + 4}],
        "saturated": v[{rec.Y_SAT}] != 0.0,
        "position_error": y[{_PE}:{_PE + 3}],
        "state": {_group_source(_STATE_FIELDS)},
        "reference": {_group_source(_REF_FIELDS)},
        "wind": y[{rec.Y_WIND}:{rec.Y_WIND + 3}],
        "aero_force": y[{rec.Y_AERO}:{rec.Y_AERO + 3}],
        "aero_torque": y[{rec.Y_AERO + 3}:{rec.Y_AERO + 6}],
    }}
"""
_ns: dict[str, Any] = {"REWARD_TERMS": rec.REWARD_TERMS,
                       "TERMINATION_REASONS": rec.TERMINATION_REASONS}
exec(compile(_SINGLE_INFO_SRC, __file__ + ":single_info", "exec"), _ns)  # noqa: S102
single_info = _ns["single_info"]
single_info.__doc__ = """The ``info`` dict of a one-vehicle output ``Y`` (1, YD), not reused
afterwards: the arrays in the dict are views of it (``records.INFO`` by name)."""
single_info.__module__ = __name__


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
