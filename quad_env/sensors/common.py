"""What the sensor models share: compile options, the standard gravity, the validated-array
field helpers and the equality of the array-holding config dataclasses, and the per-vehicle
config lists of the batched front ends."""

from __future__ import annotations

import dataclasses

import numpy as np

from quad_env import validate
from quad_env.params import fields_equal

__all__ = ["STANDARD_GRAVITY"]

_JIT = dict(cache=True, nogil=True, error_model="numpy")

STANDARD_GRAVITY = 9.80665  # m/s^2, the "g" of sensor data sheets (ranges quoted in g)


def _vec3(name: str, value, *, nonnegative: bool = False, positive: bool = False,
          allow_inf: bool = False) -> np.ndarray:
    """``value`` (scalar or 3 values) as a read-only float64 (3,) array, or ``ValueError``."""
    a = validate.vector(name, value, 3, broadcast=True, nonnegative=nonnegative,
                        positive=positive, allow_inf=allow_inf)
    a.setflags(write=False)
    return a


_scalar = validate.number


class _ArrayDataclassEq:
    """``__eq__`` for frozen dataclasses holding numpy arrays."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]



def _configs(name: str, config, n: int, cls, default):
    if config is None:
        config = default
    if isinstance(config, cls):
        return [config] * n
    try:
        configs = list(config)
    except TypeError:
        raise ValueError(f"{name} must be a {cls.__name__} or a sequence of {n}") from None
    if len(configs) != n or not all(isinstance(c, cls) for c in configs):
        raise ValueError(f"{name} must be a {cls.__name__} or a sequence of {n} of them")
    return configs

