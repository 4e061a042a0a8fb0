"""Reference trajectories (``equations.md`` section 10), encoded for compiled evaluation.

The package: ``base`` (the sample layout, the codes, the ``Trajectory`` base class),
``harmonics`` (the sine terms the families are made of), one module per family (``hover``,
``helix``, ``figure8``, ``flip``, ``random_smooth``), ``evaluator`` (the compiled
``eval_traj_into`` / ``eval_traj_batch``), ``sampler`` (random training tracks) and ``registry``
(``decode``, ``make_trajectory``). Everything is importable from ``quad_env.trajectories``.

Frames and units: inertial North-East-Down (``z`` down, altitude ``h = -z``), metres, seconds,
radians. Every trajectory is a frozen dataclass that encodes itself as ``(code, coeffs)``: an
integer kind and ``TRAJ_PARAMS`` float64 coefficients. One compiled kernel,
``eval_traj_into(code, coeffs, t, out)``, evaluates any kind at one time and writes one
reference sample of ``TRAJ_OUT = 34`` floats (layout below, the ``REF_*`` constants);
``eval_traj_batch`` does the same for many vehicles at once (each its own kind and time), which
is the vector environment's hot path. The Python method ``evaluate(t)`` goes through the same
kernel, so single and vector environments see bit-identical references.

Sample layout (``DESIGN.md``)::

    pos 0:3, vel 3:6, acc 6:9, jerk 9:12, snap 12:15         inertial, m, m/s, ..., m/s^4
    yaw 15, yaw_rate 16, yaw_acc 17                          rad, rad/s, rad/s^2
    attitude_mode 18                                         1.0 in attitude-only segments
    R_d 19:28 (row-major), w_d 28:31, w_d_dot 31:34          desired frame, rad/s, rad/s^2

``R_d`` is the identity and ``w_d``, ``w_d_dot`` are zero outside attitude-only segments. All
derivatives are analytic (position up to the 4th, yaw up to the 2nd). Segment switches (the
start of the helix and the figure-8, the flip) are steps: the value at the switch time is the
one of the segment that starts there.

Kinds and codes (code 0 is deliberately invalid, so a zero-initialized code array evaluates to
NaN instead of silently hovering at the origin):

====  ===================  ==============================================================
code  class                coefficients (``coeffs[...]``)
====  ===================  ==============================================================
1     ``Hover``            0:3 position, 3 yaw
2     ``EllipticalHelix``  0:3 centre, 3 start_time, 4 forward_speed, 5 amplitude_y,
                           6 amplitude_z, 7 angular_frequency, 8 yaw_amplitude,
                           9 yaw_frequency
3     ``Figure8``          0:3 centre, 3 start_time, 4 amplitude_x, 5 amplitude_y,
                           6 frequency_x, 7 frequency_y, 8 yaw
4     ``Flip``             0:3 hover_position, 3 flip_start, 4 flip_duration, 5:8 axis
                           (unit), 8:11 final_position, 11 yaw
5     ``RandomSmooth``     0:3 position, 3 yaw, 4 start_time, 5:14 amplitudes (axis-major
                           3x3), 14:23 frequencies (3x3), 23:25 yaw_amplitudes,
                           25:27 yaw_frequencies
====  ===================  ==============================================================

Unused coefficients are zero. Random training tracks are drawn with counter-based random numbers
(``quad_env.rng``): ``RandomSmooth.sample(seed, episode, ...)`` for one vehicle and the compiled
``sample_random_smooth_into`` for many; both run the same compiled row kernel and agree bit for
bit.
"""

from __future__ import annotations

# the public names, and the underscore names other modules import, from their new modules
# ruff: noqa: F401
from quad_env.trajectories.base import (
    CODE_FIGURE8, CODE_FLIP, CODE_HELIX, CODE_HOVER, CODE_RANDOM_SMOOTH, REF_ACC, REF_ATT_MODE,
    REF_JERK, REF_POS, REF_RD, REF_SNAP, REF_VEL, REF_WD, REF_WD_DOT, REF_YAW, REF_YAW_ACC,
    REF_YAW_RATE, TRAJ_OUT, TRAJ_PARAMS, Trajectory, TrajectorySample,
)
from quad_env.trajectories.evaluator import (_eval_many, eval_traj_batch, eval_traj_into,
                                              start_time_of)
from quad_env.trajectories.figure8 import Figure8
from quad_env.trajectories.flip import Flip
from quad_env.trajectories.helix import EllipticalHelix
from quad_env.trajectories.hover import Hover
from quad_env.trajectories.random_smooth import (
    _RS_AMP, _RS_END, _RS_FREQ, _RS_K, _RS_KY, _RS_POS, _RS_START, _RS_YAMP, _RS_YAW0, _RS_YFREQ,
    DEFAULT_EXTENT, DEFAULT_INTENSITY_MIN, DEFAULT_OMEGA_MAX, DEFAULT_OMEGA_MIN, DEFAULT_YAW_MAX,
    DEFAULT_YAW_RATE_MAX, RandomSmooth,
)
from quad_env.trajectories.registry import (FAMILIES, decode, make_trajectory, trajectory_names,
                                            warmup)
from quad_env.trajectories.sampler import (_check_random_config, _random_smooth_row,
                                           sample_random_smooth_into)

__all__ = [
    "TRAJ_OUT",
    "TRAJ_PARAMS",
    "REF_POS",
    "REF_VEL",
    "REF_ACC",
    "REF_JERK",
    "REF_SNAP",
    "REF_YAW",
    "REF_YAW_RATE",
    "REF_YAW_ACC",
    "REF_ATT_MODE",
    "REF_RD",
    "REF_WD",
    "REF_WD_DOT",
    "CODE_HOVER",
    "CODE_HELIX",
    "CODE_FIGURE8",
    "CODE_FLIP",
    "CODE_RANDOM_SMOOTH",
    "TrajectorySample",
    "Trajectory",
    "Hover",
    "EllipticalHelix",
    "Figure8",
    "Flip",
    "RandomSmooth",
    "eval_traj_into",
    "eval_traj_batch",
    "sample_random_smooth_into",
    "decode",
    "make_trajectory",
    "trajectory_names",
    "warmup",
]
