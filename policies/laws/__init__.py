"""The registry of control laws: ``LAWS``, looked up by name or code with ``get``.

Each law is one module of this package (``base`` says what it holds); the registry lists its
``Law`` entry and the kernel's dispatch ``attitude_law`` calls its ``attitude`` by code. The
position loop, the adaptation laws and the output stage are shared units
(``policies.position``, ``policies.adaptation``, ``policies.saturation``); a law chooses among
them through its entry's flags, which ``GeometricGains.pack`` writes into the packed gains.
``docs/design_laws.md``: how to add a law.
"""

from __future__ import annotations

import math

import numba as nb

from policies.laws import adaptive, lee, lee_adaptive, logmap
from policies.laws.base import Law
from policies.linalg import JIT
from policies.records import V_TAU

__all__ = ["Law", "LAWS", "get", "names", "attitude_law", "LAW_NAMES", "LAW_ADAPTIVE", "LAW_LEE",
           "LAW_LEE_ADAPTIVE", "LAW_LOGMAP"]

#: the registered laws, in the order of ``policies.names()``
LAWS: tuple[Law, ...] = (adaptive.LAW, lee.LAW, lee_adaptive.LAW, logmap.LAW)


@nb.njit(inline="always", **JIT)
def attitude_law(code, g, dt, att_mode, V, M):
    """The torque ``V[V_TAU]`` of the law ``code`` (NaN for a code no law has)."""
    if code == adaptive.CODE:
        adaptive.attitude(g, dt, att_mode, V, M)
    elif code == lee.CODE:
        lee.attitude(g, dt, att_mode, V, M)
    elif code == lee_adaptive.CODE:
        lee_adaptive.attitude(g, dt, att_mode, V, M)
    elif code == logmap.CODE:
        logmap.attitude(g, dt, att_mode, V, M)
    else:
        for i in range(3):
            V[V_TAU, i] = math.nan


def _check(laws: tuple[Law, ...]) -> None:
    for what in ("name", "code"):
        seen = [getattr(law, what) for law in laws]
        dup = sorted({x for x in seen if seen.count(x) > 1}, key=str)
        if dup:
            raise ValueError(f"control laws share a {what}: {dup}")


_check(LAWS)
_BY_NAME = {law.name: law for law in LAWS}
_BY_CODE = {law.code: law for law in LAWS}

#: law code -> name
LAW_NAMES = {law.code: law.name for law in LAWS}
LAW_ADAPTIVE = adaptive.CODE
LAW_LEE = lee.CODE
LAW_LEE_ADAPTIVE = lee_adaptive.CODE
LAW_LOGMAP = logmap.CODE


def names() -> list[str]:
    """The registered law names."""
    return [law.name for law in LAWS]


def get(law) -> Law:
    """The registry entry of ``law``: a name (``"adaptive"``), a law code, or a ``Law``.

    Raises:
        ValueError: no registered law has that name or code (the message lists them).
    """
    if isinstance(law, Law):
        return _BY_NAME[law.name] if _BY_NAME.get(law.name) == law else _unknown(law.name)
    if isinstance(law, str):
        return _BY_NAME.get(law) or _unknown(law)
    if isinstance(law, bool):
        return _unknown(law)
    try:
        code = int(law)
    except (TypeError, ValueError):
        return _unknown(law)
    if code != law:
        return _unknown(law)
    return _BY_CODE.get(code) or _unknown(law)


def _unknown(law):
    known = ", ".join(f"{x.name!r} ({x.code})" for x in LAWS)
    raise ValueError(f"unknown control law {law!r}; registered laws (name (code)): {known}")
