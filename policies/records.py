"""The controller's packed records, declared once: its inputs, its state, its gains and the
workspace of the compiled kernel.

Each is a :class:`quad_env.records.Record`; the module constants below are the offsets that the
kernels read as compile-time constants, taken from the declarations by name.

``CONTROLLER_INPUT``  what the controller reads: the observation's entries from
                      ``position_error`` to ``attitude_mode`` (``quad_env.records.OBSERVATION``),
                      taken by name, so the two cannot drift apart (``IN_*``)
``CONTROLLER_STATE``  adaptive estimates, filter memories and diagnostics (``ST_*``)
``GAINS``             the packed gains of one controller, law code included (``GAIN_*``;
                      ``policies.gains.GeometricGains.pack`` fills it by name)
``VECTORS`` / ``MATRICES``  the kernel's workspace: one named 3-vector row / 3x3 matrix per
                      quantity that passes between the controller's units (``V_*`` / ``M_*``),
                      plus a private block per unit for its own temporaries
"""

from __future__ import annotations

from quad_env.records import OBSERVATION, Field, Record

__all__ = ["CONTROLLER_INPUT", "CONTROLLER_STATE", "GAINS", "VECTORS", "MATRICES", "IN_FIELDS",
           "IN_DIM", "ST_DIM", "GAIN_DIM"]

# ==============================================================================================
# Inputs: the observation's entries up to attitude_mode, by name
# ==============================================================================================
#: the last observation entry the controller reads (the ones before it are read too)
LAST_INPUT = "attitude_mode"
INPUT_NAMES = OBSERVATION.names[:OBSERVATION.names.index(LAST_INPUT) + 1]
CONTROLLER_INPUT = Record("controller_input", [OBSERVATION.field(n) for n in INPUT_NAMES])
(IN_PERR, IN_VERR, IN_R, IN_W, IN_ACC, IN_JERK, IN_SNAP, IN_YAW, IN_RATT, IN_WATT, IN_WDATT,
 IN_MODE) = CONTROLLER_INPUT.offsets(
    "position_error", "velocity_error", "rotation", "body_rates", "ref_acceleration", "ref_jerk",
    "ref_snap", "ref_yaw", "att_ref_rotation", "att_ref_rates", "att_ref_acc", "attitude_mode")
IN_DIM = CONTROLLER_INPUT.size
#: name -> (offset, size) of the inputs, in the observation's names
IN_FIELDS = {f.name: (CONTROLLER_INPUT.offset(f.name), int(f.size))
             for f in CONTROLLER_INPUT.fields}

# ==============================================================================================
# Controller state (one row per vehicle)
# ==============================================================================================
CONTROLLER_STATE = Record("controller_state", [
    Field("m_hat", 1, "mass estimate (kg)"),
    Field("J_hat", 9, "inertia estimate, row-major (kg m^2)"),
    Field("R_d", 9, "desired attitude of the last call, row-major (the R_d_prev of the rates)"),
    Field("w_d_filtered", 3, "low-passed numerical w_d (rad/s)"),
    Field("w_d_dot_filtered", 3, "low-passed numerical w_d_dot (rad/s^2)"),
    Field("initialized", 1, "0 right after a reset (no R_d_prev yet), then 1"),
    Field("r_err", 3, "attitude error log(R^T R_d) (rad)"),
    Field("wrench", 4, "commanded [f (N), tau (N m)]"),
    Field("clamp_count_mass", 1, "discrete-time clamps of m_hat"),
    Field("clamp_count_inertia", 1, "discrete-time clamps of J_hat columns (theta for [17])"),
    Field("projection_active_mass", 1, "steps with h(m_hat) > 0"),
    Field("projection_active_inertia", 1, "column-steps with h(J_hat column) > 0"),
    Field("h_max_mass", 1, "largest h(m_hat) seen"),
    Field("h_max_inertia", 1, "largest h over the J_hat columns seen"),
    Field("steps", 1, "calls since reset"),
    Field("w_err", 3, "w_db - w (rad/s)"),
    Field("attitude_mode", 1, "attitude-only flag of the last call"),
    Field("xi", 6, "saturation-aware stage: augmented-error filter [xi_p (m), xi_v (m/s)]"),
    Field("bound_active_count", 1, "steps with the thrust-vector bound active"),
    Field("v_err_prev", 3, "velocity error v - p_ref_dot of the last call (m/s): reference-jump "
          "absorption"),
    Field("jump_count", 1, "calls at which a reference jump was absorbed into xi_v"),
])
(ST_MHAT, ST_JHAT, ST_RDPREV, ST_WDF, ST_WDDF, ST_INIT, ST_RERR, ST_WRENCH, ST_CLAMP_M,
 ST_CLAMP_J, ST_ACTIVE_M, ST_ACTIVE_J, ST_HMAX_M, ST_HMAX_J, ST_STEPS, ST_WERR, ST_MODE, ST_XI,
 ST_SAT, ST_VPREV, ST_JUMPS) = CONTROLLER_STATE.offsets(
    "m_hat", "J_hat", "R_d", "w_d_filtered", "w_d_dot_filtered", "initialized", "r_err", "wrench",
    "clamp_count_mass", "clamp_count_inertia", "projection_active_mass",
    "projection_active_inertia", "h_max_mass", "h_max_inertia", "steps", "w_err",
    "attitude_mode", "xi", "bound_active_count", "v_err_prev", "jump_count")
ST_DIM = CONTROLLER_STATE.size

# ==============================================================================================
# Packed gains (GeometricGains.pack); the law's own flags come from its registry entry
# ==============================================================================================
GAINS = Record("gains", [
    Field("law", 1, "law code (policies.laws registry)"),
    Field("K_p", 9, "1/s, row-major"),
    Field("K_v", 9, "1/s, row-major"),
    Field("position_gain", 9, "K_v K_p + I (1/s^2)"),
    Field("velocity_gain", 9, "K_v + K_p (1/s)"),
    Field("K_r", 9, "attitude gain (k_R of the Lee laws: the law's attitude_gain_scale K_r)"),
    Field("K_w", 9, "rate gain"),
    Field("c", 1, "composite-error weight (1/s)"),
    Field("gamma_m", 1, "mass adaptation gain (0 for the non-adaptive laws)"),
    Field("gamma_J", 1, "inertia adaptation gain (0 for the non-adaptive laws)"),
    Field("nominal_mass", 1, "kg"),
    Field("nominal_inertia", 9, "kg m^2, row-major"),
    Field("mass_ball_centre", 1, "kg"),
    Field("mass_ball_radius", 1, "kg"),
    Field("mass_ball_eps", 1, "kg"),
    Field("inertia_ball_centres", 9, "row-major: column i is the centre of J_hat's column i"),
    Field("inertia_ball_radii", 3, "kg m^2"),
    Field("inertia_ball_eps", 3, "kg m^2"),
    Field("theta_centres", 6, "[17]'s theta: per-component interval centres"),
    Field("theta_half_widths", 6, "[17]'s theta: half-widths"),
    Field("theta_eps", 6, "[17]'s theta: shell widths"),
    Field("gravity", 1, "m/s^2"),
    Field("rate_filter_tau", 1, "s"),
    Field("acc_filter_tau", 1, "s"),
    Field("max_w_d_dot", 1, "rad/s^2"),
    Field("analytic_rates", 1, "1: analytic w_d, w_d_dot"),
    Field("attitude_thrust_scale", 1, "thrust in attitude-only mode / (m g)"),
    Field("singular_threshold", 1, "|y_c x z_B_des| below which x_B_des keeps its side"),
    Field("adapt_inertia_in_attitude_mode", 1, "1: the inertia laws run in attitude-only mode"),
    Field("saturation_aware", 1, "1: thrust-vector bound + augmented error (policies/README.md)"),
    Field("thrust_min", 1, "collective thrust range of the bound (N)"),
    Field("thrust_max", 1, "N"),
    Field("tan_max_tilt", 1, "tan(max_tilt) (inf: no tilt limit)"),
    Field("xi_transition", 36, "6x6 row-major Phi of the augmented-error filter over xi_dt"),
    Field("xi_input", 18, "6x3 row-major Gamma (zero-order hold of delta a)"),
    Field("xi_dt", 1, "the step Phi, Gamma were computed for (another dt: forward Euler)"),
    Field("model_allocation_inverse", 16, "model airframe's A^-1, row-major"),
    Field("rotor_thrust_min", 1, "model rotor thrust range (N)"),
    Field("rotor_thrust_max", 1, "N; inf: no rotor model"),
    Field("max_tilt_error", 1, "tilt governor: largest desired-to-current thrust axis angle (rad)"),
    Field("horizontal_thrust_margin", 1, "horizontal thrust kept before the vertical part (N)"),
    Field("projected_thrust", 1, "1: [16]'s thrust -m_nom a . R e3 on the nominal model"),
    Field("mass_law", 1, "1: the mass adaptation runs (with gamma_m != 0)"),
    Field("jump_acceleration", 1, "reference-jump absorption: the largest |dv/dt| the vehicle "
          "can have, thrust_max / mass_min + g (m/s^2; inf: off)"),
])
(GAIN_LAW, GAIN_KP, GAIN_KV, GAIN_PX, GAIN_PV, GAIN_KR, GAIN_KW, GAIN_C, GAIN_GM, GAIN_GJ,
 GAIN_MNOM, GAIN_JNOM, GAIN_MC, GAIN_MR, GAIN_MEPS, GAIN_JC, GAIN_JR, GAIN_JEPS, GAIN_TC, GAIN_TR,
 GAIN_TEPS, GAIN_GRAV, GAIN_TAU_W, GAIN_TAU_WD, GAIN_WDD_CAP, GAIN_ANALYTIC, GAIN_ATT_THRUST,
 GAIN_SING, GAIN_ADAPT_ATT, GAIN_SAT, GAIN_FMIN, GAIN_FMAX, GAIN_TANTILT, GAIN_XPHI, GAIN_XGAM,
 GAIN_XDT, GAIN_AINV, GAIN_RFMIN, GAIN_RFMAX, GAIN_RMAX, GAIN_XYMARG, GAIN_PROJ_THRUST,
 GAIN_MASS_LAW, GAIN_JUMP_ACC) = GAINS.offsets(
    "law", "K_p", "K_v", "position_gain", "velocity_gain", "K_r", "K_w", "c", "gamma_m",
    "gamma_J", "nominal_mass", "nominal_inertia", "mass_ball_centre", "mass_ball_radius",
    "mass_ball_eps", "inertia_ball_centres", "inertia_ball_radii", "inertia_ball_eps",
    "theta_centres", "theta_half_widths", "theta_eps", "gravity", "rate_filter_tau",
    "acc_filter_tau", "max_w_d_dot", "analytic_rates", "attitude_thrust_scale",
    "singular_threshold", "adapt_inertia_in_attitude_mode", "saturation_aware", "thrust_min",
    "thrust_max", "tan_max_tilt", "xi_transition", "xi_input", "xi_dt",
    "model_allocation_inverse", "rotor_thrust_min", "rotor_thrust_max", "max_tilt_error",
    "horizontal_thrust_margin", "projected_thrust", "mass_law", "jump_acceleration")
GAIN_DIM = GAINS.size

# ==============================================================================================
# Kernel workspace (per thread): field sizes count ROWS (3-vectors, or 3x3 matrices)
# ==============================================================================================
#: capacity of the private region: every unit of the controller (position loop, desired rates,
#: each attitude law, the adaptation laws, the saturation stage) takes its own rows there for
#: its temporaries (``allocate_vectors`` / ``allocate_matrices``), so no row holds two quantities
PRIVATE_VECTOR_ROWS = 96
PRIVATE_MATRIX_ROWS = 8
VECTORS = Record("controller_vectors", [
    Field("body_rates", 1, "w (rad/s)"),
    Field("w_d_filtered", 1, "the rate filter's w_d (state in, state out)"),
    Field("w_d_dot_filtered", 1, "the rate filter's w_d_dot"),
    Field("w_d", 1, "desired rates used this call (rad/s)"),
    Field("w_d_dot", 1, "desired angular acceleration used this call (rad/s^2)"),
    Field("accel_cmd", 1, "a: commanded acceleration minus gravity, after the bound (m/s^2)"),
    Field("accel_unbounded", 1, "a_c before the thrust-vector bound (saturation-aware stage)"),
    Field("thrust_axis", 1, "z_B_des"),
    Field("r_err", 1, "log(R^T R_d) (rad)"),
    Field("w_db", 1, "R_e w_d"),
    Field("w_d_dot_b", 1, "R_e w_d_dot"),
    Field("w_err", 1, "w_db - w"),
    Field("w_cross_w_db", 1, "w x w_db"),
    Field("feed_forward", 1, "J_hat (w_d_dot_b - w x w_db)"),
    Field("J_w", 1, "J_hat w"),
    Field("gyroscopic", 1, "w x J_hat w"),
    Field("torque", 1, "tau (N m)"),
    Field("xi", 2, "augmented-error filter state (6 floats)"),
    Field("stats_mass", 1, "[clamps, active steps, h max] of the mass projection"),
    Field("stats_inertia", 1, "the same for the inertia projection"),
    Field("zero", 1, "zeros (the paper's mass law: no augmented error)"),
    Field("private", PRIVATE_VECTOR_ROWS, "the units' own temporaries"),
])
(V_W, V_WDF, V_WDDF, V_WD, V_WDD, V_ACMD, V_AC, V_Z, V_RERR, V_WDB, V_WDDB, V_WERR, V_WXWDB,
 V_FF, V_JW, V_WXJW, V_TAU, V_XI, V_STATS_M, V_STATS_J, V_ZERO, V_PRIVATE) = VECTORS.offsets(
    "body_rates", "w_d_filtered", "w_d_dot_filtered", "w_d", "w_d_dot", "accel_cmd",
    "accel_unbounded", "thrust_axis", "r_err", "w_db", "w_d_dot_b", "w_err", "w_cross_w_db",
    "feed_forward", "J_w", "gyroscopic", "torque", "xi", "stats_mass", "stats_inertia", "zero",
    "private")
N_VECTORS = VECTORS.size

MATRICES = Record("controller_matrices", [
    Field("J_hat", 1, "inertia estimate (state in, state out)"),
    Field("R_d_prev", 1, "R_d of the last call"),
    Field("rotation", 1, "R"),
    Field("R_d", 1, "desired attitude"),
    Field("R_e", 1, "R^T R_d"),
    Field("private", PRIVATE_MATRIX_ROWS, "the units' own temporaries"),
])
M_JHAT, M_RDPREV, M_R, M_RD, M_RE, M_PRIVATE = MATRICES.offsets(
    "J_hat", "R_d_prev", "rotation", "R_d", "R_e", "private")
N_MATRICES = MATRICES.size


class _PrivateRows:
    """Hands out rows of a workspace's private region, one block per unit (disjoint)."""

    def __init__(self, what: str, start: int, capacity: int) -> None:
        self.what = what
        self.start = start
        self.capacity = capacity
        self.blocks: dict[str, tuple[tuple[str, ...], int]] = {}
        self.used = 0

    def allocate(self, unit: str, *names: str) -> tuple[int, ...]:
        held = self.blocks.get(unit)
        if held is not None:
            if held[0] != names:
                raise ValueError(f"unit {unit!r} already holds {self.what} rows {held[0]}")
            return tuple(range(held[1], held[1] + len(names)))
        if len(set(names)) != len(names):
            raise ValueError(f"unit {unit!r} names a {self.what} row twice: {names}")
        if self.used + len(names) > self.capacity:
            raise ValueError(f"the {self.what} workspace has {self.capacity} private rows; "
                             f"{unit!r} needs {len(names)}, {self.capacity - self.used} are left "
                             "(raise PRIVATE_*_ROWS in policies.records)")
        first = self.start + self.used
        self.used += len(names)
        self.blocks[unit] = (names, first)
        return tuple(range(first, first + len(names)))


_VECTOR_ROWS = _PrivateRows("vector", V_PRIVATE, PRIVATE_VECTOR_ROWS)
_MATRIX_ROWS = _PrivateRows("matrix", M_PRIVATE, PRIVATE_MATRIX_ROWS)


def allocate_vectors(unit: str, *names: str) -> tuple[int, ...]:
    """Rows of the vector workspace (``V``) for the temporaries ``names`` of ``unit``, its own
    (no other unit uses them); a unit that asks again gets the same rows."""
    return _VECTOR_ROWS.allocate(unit, *names)


def allocate_matrices(unit: str, *names: str) -> tuple[int, ...]:
    """Rows of the matrix workspace (``M``) for the 3x3 temporaries ``names`` of ``unit``."""
    return _MATRIX_ROWS.allocate(unit, *names)


# ==============================================================================================
# Output stage of the policies (policies.geometric): wrench -> normalized action
# ==============================================================================================
OUTPUT_STAGE = Record("output_stage", [
    Field("action_type", 1, "index in geometric.ACTION_TYPES (thrust_torque, motor_speeds, ctbr)"),
    Field("max_thrust", 1, "nominal airframe's collective thrust range (N)"),
    Field("max_torque", 3, "N m"),
    Field("ctbr_max_rates", 3, "rate-command scaling (rad/s)"),
    Field("k_att", 3, "ctbr: diag(K_r)/diag(K_w) (1/s)"),
    Field("yaw_limit", 1, "1: the output stage (the feasible wrench, roll/pitch > thrust > yaw)"),
    Field("rotor_thrust_min", 1, "N"),
    Field("rotor_thrust_max", 1, "N"),
    Field("k_f", 1, "rotor thrust coefficient"),
    Field("rotor_speed_min", 1, "rad/s"),
    Field("rotor_speed_max", 1, "rad/s"),
    Field("allocation_inverse", 16, "nominal A^-1, row-major"),
])
(OUT_MODE, OUT_MAXF, OUT_MAXTAU, OUT_RATE, OUT_KATT, OUT_YAWLIM, OUT_FMIN, OUT_FMAX, OUT_KF,
 OUT_NMIN, OUT_NMAX, OUT_AINV) = OUTPUT_STAGE.offsets(
    "action_type", "max_thrust", "max_torque", "ctbr_max_rates", "k_att", "yaw_limit",
    "rotor_thrust_min", "rotor_thrust_max", "k_f", "rotor_speed_min", "rotor_speed_max",
    "allocation_inverse")
OUT_DIM = OUTPUT_STAGE.size
