"""The batched plant: ``Plant`` advances N vehicles by one control period per call
(``quad_env.dynamics`` has the model and the one-vehicle kernel ``advance_vehicle``)."""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Sequence

import numba as nb
import numpy as np

from quad_env import threads as _threads
from quad_env import wind as _wind
from quad_env.airframe import allocation_into
from quad_env.dynamics import (MODE_IDEAL_WRENCH, MODE_ROTOR_SPEEDS, MODE_WRENCH, _JIT,
                               advance_vehicle, pack_params)
from quad_env.params import QuadrotorParams, validate_inertia
from quad_env.records import (P_AERO, P_G, P_J, P_JINV, P_KF, P_KTAU, P_MASS, P_TAU, PARAM_DIM,
                              S_POS, S_RATE, S_ROT, S_ROTOR, S_VEL, STATE_DIM)
from quad_env.threads import PARALLEL_MIN_VEHICLES

__all__ = ["Plant", "StepOutput"]


@nb.njit(**_JIT)
def _wind_in_force(wind, counters, dt):
    """Advance the vehicle's wind row by one period (if it has wind) and its step counter;
    the wind of the period. ``counters`` = (key, control steps since the last reset); the wind's
    clock is the time since that reset."""
    if wind[_wind.W_ON] > 0.0:
        step = counters[1]
        _wind.wind_step(wind, counters[0], np.uint64(0), step, float(step) * dt)
    counters[1] += np.uint64(1)
    return wind[_wind.W_OUT:_wind.W_OUT + 3]


@nb.njit(inline="always", **_JIT)
def _finite4(cmd, i):
    return (math.isfinite(cmd[i, 0]) and math.isfinite(cmd[i, 1]) and math.isfinite(cmd[i, 2])
            and math.isfinite(cmd[i, 3]))


@nb.njit(inline="always", **_JIT)
def _step_row(i, state, prm, cmd, mode, fe, te, w, dt, substeps, wrench_out, sat_out, sf_out,
              ncmd_out, bad_out, aero_out, scratch):
    """Vehicle ``i`` of a batch over one control period (a non-finite command: not flown,
    flagged in ``bad_out``); ``w`` is its wind (3,)."""
    ok = _finite4(cmd, i)
    bad_out[i] = not ok
    if not ok:
        sat_out[i] = False
        return
    sat_out[i] = advance_vehicle(state[i], prm[i], cmd[i], mode, fe[i], te[i], w, dt, substeps,
                                 scratch, wrench_out[i], sf_out[i], ncmd_out[i], aero_out)


# The serial and parallel kernels below differ only in their loop over vehicles. Work space
# comes in as an argument (one (6, STATE_DIM) block per thread block): numba marks a parallel
# kernel's arguments no-alias, which local arrays would not be, and the RK4 loops then
# vectorize (about 1.5x faster). The "plain" pair serves plants without aerodynamics and wind
# (fewer arrays to touch).
@nb.njit(parallel=True, **_JIT)
def _step_batch(state, prm, cmd, mode, fe, te, dt, substeps, wrench_out, sat_out, sf_out, ncmd_out,
                bad_out, wind, wind_counters, aero_out, scratch_blocks):
    n = state.shape[0]
    nblocks = scratch_blocks.shape[0]
    size = (n + nblocks - 1) // nblocks
    for b in nb.prange(nblocks):
        for i in range(b * size, min(n, (b + 1) * size)):
            if _finite4(cmd, i):
                w = _wind_in_force(wind[i], wind_counters[i], dt)
            else:
                w = wind[i, _wind.W_OUT:_wind.W_OUT + 3]
            _step_row(i, state, prm, cmd, mode, fe, te, w, dt, substeps, wrench_out, sat_out,
                      sf_out, ncmd_out, bad_out, aero_out[i], scratch_blocks[b])


@nb.njit(**_JIT)
def _step_serial(state, prm, cmd, mode, fe, te, dt, substeps, wrench_out, sat_out, sf_out, ncmd_out,
                 bad_out, wind, wind_counters, aero_out, scratch):
    for i in range(state.shape[0]):
        if _finite4(cmd, i):
            w = _wind_in_force(wind[i], wind_counters[i], dt)
        else:
            w = wind[i, _wind.W_OUT:_wind.W_OUT + 3]
        _step_row(i, state, prm, cmd, mode, fe, te, w, dt, substeps, wrench_out, sat_out, sf_out,
                  ncmd_out, bad_out, aero_out[i], scratch)


@nb.njit(parallel=True, **_JIT)
def _step_batch_plain(state, prm, cmd, mode, fe, te, dt, substeps, wrench_out, sat_out, sf_out,
                      ncmd_out, bad_out, scratch_blocks):
    n = state.shape[0]
    nblocks = scratch_blocks.shape[0]
    size = (n + nblocks - 1) // nblocks
    for b in nb.prange(nblocks):
        calm = np.zeros(9)  # zero wind (3) and an unused aerodynamic output (6)
        for i in range(b * size, min(n, (b + 1) * size)):
            _step_row(i, state, prm, cmd, mode, fe, te, calm[0:3], dt, substeps, wrench_out,
                      sat_out, sf_out, ncmd_out, bad_out, calm[3:9], scratch_blocks[b])


@nb.njit(**_JIT)
def _step_serial_plain(state, prm, cmd, mode, fe, te, dt, substeps, wrench_out, sat_out, sf_out,
                       ncmd_out, bad_out, scratch):
    calm = np.zeros(9)
    for i in range(state.shape[0]):
        _step_row(i, state, prm, cmd, mode, fe, te, calm[0:3], dt, substeps, wrench_out, sat_out,
                  sf_out, ncmd_out, bad_out, calm[3:9], scratch)


@nb.njit(**_JIT)
def _wind_reset_rows(rows, counters, idx):
    for j in range(idx.shape[0]):
        i = idx[j]
        _wind.wind_reset(rows[i], counters[i, 0], np.uint64(0))


# Below this many vehicles the thread pool costs more than it saves.



class StepOutput(NamedTuple):
    """What one control period produced (arrays owned by the plant, overwritten next step)."""

    applied_wrench: np.ndarray  #: (N, 4) [f (N), tau (N m)] from the rotor speeds at the end
    saturated: np.ndarray  #: (N,) bool: the command was changed to fit the rotor limits
    specific_force: np.ndarray  #: (N, 3) body-frame specific force at the end (m/s^2)
    rotor_speed_cmd: np.ndarray  #: (N, 4) rotor speed commands after mixing and clipping


class Plant:
    """N quadrotors advanced together, one compiled call per control period.

    Args:
        params: one ``QuadrotorParams`` for every vehicle, or a sequence of N.
        num_vehicles: N (inferred from a sequence of params).
        ctrl_dt: control period (s); one ``step_*`` call advances this much.
        substeps: RK4 steps per control period (physics step ``ctrl_dt / substeps``).
        actuator: ``"rotors"`` (mixer, rotor limits and motor lag) or ``"ideal"``.

    State arrays (views into ``plant.state``, writable): ``position`` (N,3) m, ``velocity``
    (N,3) m/s, ``rotation`` (N,3,3), ``body_rates`` (N,3) rad/s, ``rotor_speeds`` (N,4) rad/s;
    ``time`` (N,) s. Per-vehicle parameters: ``param_array`` (N, PARAM_DIM), changed through
    ``set_params``.
    """

    def __init__(
        self,
        params: QuadrotorParams | Sequence[QuadrotorParams],
        num_vehicles: int | None = None,
        *,
        ctrl_dt: float = 0.005,
        substeps: int = 5,
        actuator: str = "rotors",
    ) -> None:
        if isinstance(params, QuadrotorParams):
            n = 1 if num_vehicles is None else int(num_vehicles)
            plist = [params] * n
        else:
            plist = list(params)
            n = len(plist) if num_vehicles is None else int(num_vehicles)
            if len(plist) != n:
                raise ValueError(f"params has {len(plist)} entries but num_vehicles is {n}")
            if not all(isinstance(p, QuadrotorParams) for p in plist):
                raise ValueError("params must be QuadrotorParams or a sequence of them")
        if n < 1:
            raise ValueError(f"num_vehicles must be >= 1, got {n}")
        if not (np.isfinite(ctrl_dt) and ctrl_dt > 0):
            raise ValueError(f"ctrl_dt must be > 0, got {ctrl_dt}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps}")
        if actuator not in ("rotors", "ideal"):
            raise ValueError(f"actuator must be 'rotors' or 'ideal', got {actuator!r}")
        self.num_vehicles = n
        self.ctrl_dt = float(ctrl_dt)
        self.substeps = int(substeps)
        self.actuator = actuator
        self.params: list[QuadrotorParams] = plist
        self.param_array = np.empty((n, PARAM_DIM))
        for i, p in enumerate(plist):
            pack_params(p, self.param_array[i])
        self.state = np.zeros((n, STATE_DIM))
        self.time = np.zeros(n)
        self.external_force = np.zeros((n, 3))
        self.external_torque = np.zeros((n, 3))
        self.disturbance: Callable | None = None
        self._wrench = np.zeros((n, 4))
        self._sat = np.zeros(n, dtype=np.bool_)
        self._sf = np.zeros((n, 3))
        self._ncmd = np.zeros((n, 4))
        self._bad = np.zeros(n, dtype=np.bool_)
        self._cmd = np.zeros((n, 4))
        self._scratch = np.empty((6, STATE_DIM))
        self._scratch_blocks = np.empty((min(n, 64), 6, STATE_DIM))
        # wind: one packed row per vehicle (quad_env.wind), keys of its counter-based draws,
        # control steps since the vehicle's last reset
        self.wind_rows = np.zeros((n, _wind.WIND_DIM))
        self.wind_rows[:, _wind.W_DT] = self.ctrl_dt
        self._wind_counters = np.zeros((n, 2), dtype=np.uint64)  # key, steps since reset
        self._wind_counters[:, 0] = np.arange(n, dtype=np.uint64)
        self.aero_wrench = np.zeros((n, 6))
        self._update_plain()
        self.reset()

    # ---- state views ---------------------------------------------------------------------
    @property
    def position(self) -> np.ndarray:
        return self.state[:, S_POS : S_POS + 3]

    @property
    def velocity(self) -> np.ndarray:
        return self.state[:, S_VEL : S_VEL + 3]

    @property
    def rotation(self) -> np.ndarray:
        return self.state[:, S_ROT : S_ROT + 9].reshape(self.num_vehicles, 3, 3)

    @property
    def body_rates(self) -> np.ndarray:
        return self.state[:, S_RATE : S_RATE + 3]

    @property
    def rotor_speeds(self) -> np.ndarray:
        return self.state[:, S_ROTOR : S_ROTOR + 4]

    @property
    def mass(self) -> np.ndarray:
        return self.param_array[:, P_MASS]

    @property
    def inertia(self) -> np.ndarray:
        return self.param_array[:, P_J : P_J + 9].reshape(self.num_vehicles, 3, 3)

    @property
    def hover_rotor_speed(self) -> np.ndarray:
        """(N,) rotor speed at which four equal rotors carry each vehicle's weight (rad/s)."""
        p = self.param_array
        return np.sqrt(p[:, P_MASS] * p[:, P_G] / (4.0 * p[:, P_KF]))

    # ---- reset and parameter changes -------------------------------------------------------
    def _mask(self, mask) -> np.ndarray:
        if mask is None:
            return np.arange(self.num_vehicles)
        m = np.asarray(mask)
        if m.dtype == np.bool_:
            if m.shape != (self.num_vehicles,):
                raise ValueError(f"mask must have shape ({self.num_vehicles},), got {m.shape}")
            return np.flatnonzero(m)
        return np.atleast_1d(m).astype(np.int64)

    def reset(
        self,
        mask=None,
        *,
        position=None,
        velocity=None,
        rotation=None,
        body_rates=None,
        rotor_speeds=None,
        time=0.0,
    ) -> None:
        """Reset the selected vehicles (all by default): at rest at the origin, level, rotors
        at hover speed unless given. Each value broadcasts to (k, ...) for the k selected."""
        idx = self._mask(mask)
        k = len(idx)
        s = self.state

        def put(value, default, shape, name):
            v = np.broadcast_to(np.asarray(default if value is None else value, dtype=np.float64), (k,) + shape)
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be finite")
            return v

        s[idx, S_POS : S_POS + 3] = put(position, np.zeros(3), (3,), "position")
        s[idx, S_VEL : S_VEL + 3] = put(velocity, np.zeros(3), (3,), "velocity")
        R = put(rotation, np.eye(3), (3, 3), "rotation")
        err = np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).max() if k else 0.0
        if err > 1e-6 or (k and np.any(np.linalg.det(R) < 0)):
            raise ValueError("rotation must be a rotation matrix (R^T R = I, det R = 1)")
        s[idx, S_ROT : S_ROT + 9] = R.reshape(k, 9)
        s[idx, S_RATE : S_RATE + 3] = put(body_rates, np.zeros(3), (3,), "body_rates")
        hover = self.hover_rotor_speed[idx][:, None] * np.ones(4)
        s[idx, S_ROTOR : S_ROTOR + 4] = put(rotor_speeds, hover, (4,), "rotor_speeds")
        self.time[idx] = time
        self._wind_counters[idx, 1] = 0
        _wind_reset_rows(self.wind_rows, self._wind_counters, idx.astype(np.int64))
        self.aero_wrench[idx] = 0.0

    def _update_plain(self) -> None:
        """Whether every vehicle flies without aerodynamics and wind (the lean kernels)."""
        self._plain = not (np.any(self.param_array[:, P_AERO] != 0.0)
                           or np.any(self.wind_rows[:, _wind.W_ON] != 0.0))
        self.aero_wrench[self.param_array[:, P_AERO] == 0.0] = 0.0

    # ---- wind -------------------------------------------------------------------------------
    def set_wind(self, wind, mask=None, seeds=None) -> None:
        """Give the selected vehicles (all by default) the wind ``wind`` (anything
        ``quad_env.wind.wind_from_any`` takes: a ``Wind``, a component, a preset name such as
        ``"gusty"``, None for none). ``seeds`` (one int, or one per selected vehicle; default
        the vehicle indices) key the counter-based turbulence: the same seed gives the same
        gusts in a batch of any size. Turbulence restarts from its stationary distribution."""
        idx = self._mask(mask)
        row = _wind.wind_from_any(wind).pack(self.ctrl_dt)
        self.wind_rows[idx] = row
        if seeds is not None:
            from quad_env.rng import seed_to_key

            seeds = np.broadcast_to(np.asarray(seeds, dtype=object), (len(idx),))
            self._wind_counters[idx, 0] = [seed_to_key(int(s)) for s in seeds]
        self._wind_counters[idx, 1] = 0
        _wind_reset_rows(self.wind_rows, self._wind_counters, idx.astype(np.int64))
        self._update_plain()

    @property
    def wind(self) -> np.ndarray:
        """(N, 3) wind velocity (inertial NED, m/s) of the last control period."""
        return self.wind_rows[:, _wind.W_OUT:_wind.W_OUT + 3]

    def set_params(
        self,
        mask=None,
        params: QuadrotorParams | None = None,
        *,
        mass=None,
        inertia=None,
        k_f=None,
        k_tau=None,
        motor_time_constant=None,
    ) -> None:
        """Change the parameters of the selected vehicles mid-flight; the state (body rates
        included) is untouched, as in the paper's simulator. Values broadcast over the
        selection; every new value is validated (``ValueError`` naming the field)."""
        idx = self._mask(mask)
        prm = self.param_array
        if params is not None:
            for i in idx:
                self.params[i] = params
                pack_params(params, prm[i])
            self._update_plain()
        if mass is not None:
            mass = np.broadcast_to(np.asarray(mass, dtype=np.float64), (len(idx),))
            if not np.all(np.isfinite(mass)) or np.any(mass <= 0):
                raise ValueError(f"mass must be finite and > 0, got {mass}")
            prm[idx, P_MASS] = mass
        if inertia is not None:
            J = np.broadcast_to(np.asarray(inertia, dtype=np.float64), (len(idx), 3, 3))
            for row, Ji in zip(idx, J):
                Ji = validate_inertia(Ji, "inertia")
                prm[row, P_J : P_J + 9] = Ji.ravel()
                prm[row, P_JINV : P_JINV + 9] = np.linalg.inv(Ji).ravel()
        if motor_time_constant is not None:
            tc = np.broadcast_to(np.asarray(motor_time_constant, dtype=np.float64), (len(idx),))
            if not np.all(np.isfinite(tc)) or np.any(tc < 0):
                raise ValueError(f"motor_time_constant must be finite and >= 0, got {tc}")
            prm[idx, P_TAU] = tc
        if k_f is not None or k_tau is not None:
            for j, row in enumerate(idx):
                base = self.params[row]
                new_kf = base.k_f if k_f is None else float(np.broadcast_to(k_f, (len(idx),))[j])
                new_kt = base.k_tau if k_tau is None else float(np.broadcast_to(k_tau, (len(idx),))[j])
                p = base.replace(k_f=new_kf, k_tau=new_kt)  # validates
                prm[row, P_KF] = p.k_f
                prm[row, P_KTAU] = p.k_tau
                allocation_into(prm[row], 0, np.asarray(p.rotor_spins, dtype=np.float64), 0,
                                np.empty(32))

    # ---- stepping -------------------------------------------------------------------------
    def _forces(self) -> tuple[np.ndarray, np.ndarray]:
        if self.disturbance is None:
            return self.external_force, self.external_torque
        f, t = self.disturbance(self.time, self)
        f = np.broadcast_to(np.asarray(f, dtype=np.float64), (self.num_vehicles, 3))
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (self.num_vehicles, 3))
        return (
            np.ascontiguousarray(self.external_force + f),
            np.ascontiguousarray(self.external_torque + t),
        )

    def _step(self, cmd: np.ndarray, mode: int) -> StepOutput:
        fe, te = self._forces()
        args = (
            self.state, self.param_array, cmd, mode, fe, te, self.ctrl_dt, self.substeps,
            self._wrench, self._sat, self._sf, self._ncmd, self._bad,
        )
        parallel = self.num_vehicles >= PARALLEL_MIN_VEHICLES
        if self._plain:
            if parallel:
                _threads.run_parallel(self.num_vehicles, _step_batch_plain, *args, self._scratch_blocks)
            else:
                _step_serial_plain(*args, self._scratch)
        else:
            args += (self.wind_rows, self._wind_counters, self.aero_wrench)
            if parallel:
                _threads.run_parallel(self.num_vehicles, _step_batch, *args, self._scratch_blocks)
            else:
                _step_serial(*args, self._scratch)
        if self._bad.any():
            rows = np.flatnonzero(self._bad)
            raise ValueError(f"command has non-finite values in rows {rows.tolist()[:10]}")
        self.time += self.ctrl_dt
        return StepOutput(self._wrench, self._sat, self._sf, self._ncmd)

    def step_wrench(self, thrust, torque) -> StepOutput:
        """Advance one control period with collective thrust (N,) in N and body torque (N,3)
        in N m, mixed to rotor speeds with saturation (or applied exactly if ``ideal``)."""
        n = self.num_vehicles
        thrust = np.asarray(thrust, dtype=np.float64)
        torque = np.asarray(torque, dtype=np.float64)
        if thrust.shape not in ((n,), (n, 1)) and not (n == 1 and thrust.ndim == 0):
            raise ValueError(f"thrust must have shape ({n},), got {thrust.shape}")
        if torque.shape != (n, 3) and not (n == 1 and torque.shape == (3,)):
            raise ValueError(f"torque must have shape ({n}, 3), got {torque.shape}")
        cmd = self._cmd
        cmd[:, 0] = thrust.reshape(n)
        cmd[:, 1:] = torque.reshape(n, 3)
        return self._step(cmd, MODE_IDEAL_WRENCH if self.actuator == "ideal" else MODE_WRENCH)

    def step_rotor_speeds(self, rotor_speed_cmd) -> StepOutput:
        """Advance one control period with rotor speed commands (N, 4) in rad/s (clipped to the
        limits, then through the motor lag)."""
        if self.actuator == "ideal":
            raise ValueError("rotor speed commands need actuator='rotors'")
        n = self.num_vehicles
        c = np.asarray(rotor_speed_cmd, dtype=np.float64)
        if c.shape != (n, 4) and not (n == 1 and c.shape == (4,)):
            raise ValueError(f"rotor_speed_cmd must have shape ({n}, 4), got {c.shape}")
        self._cmd[:] = c.reshape(n, 4)
        return self._step(self._cmd, MODE_ROTOR_SPEEDS)

    # ---- diagnostics ------------------------------------------------------------------------
    def orthogonality_error(self) -> np.ndarray:
        """(N,) max-abs entry of ``R^T R - I``."""
        R = self.rotation
        return np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))

    def energy(self) -> np.ndarray:
        """(N,) kinetic + gravitational potential energy (J), potential zero at ``p_z = 0``."""
        v = self.velocity
        w = self.body_rates
        J = self.inertia
        m = self.mass
        g = self.param_array[:, P_G]
        rot = 0.5 * np.einsum("ni,nij,nj->n", w, J, w)
        return 0.5 * m * np.einsum("ni,ni->n", v, v) + rot - m * g * self.position[:, 2]
