"""``rgb_array`` frames with matplotlib's Agg backend (no display, no pyplot state).

A 3-D view (east, north, altitude) centred on the vehicle: the reference path over the
surrounding seconds (``window`` before and after; dashed grey, clipped to the view box), the
reference point (orange), the vehicle's own path over the last ``window`` seconds (blue), and
the vehicle drawn enlarged (its real size is a few centimetres): the four arms and rotor discs
and the body x (red), y (green), z (blue) axes. ``Renderer.last_reference_path`` keeps the
reference positions (NED, m) and times of the last frame.
"""

from __future__ import annotations

import numpy as np


from quad_env import records
from quad_env.trajectories import TRAJ_OUT, TRAJ_PARAMS, eval_traj_into

__all__ = ["Renderer"]

_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


class Renderer:
    """Reusable figure; ``draw_vehicle(core, i)`` returns an (H, W, 3) uint8 frame."""

    def __init__(self, width: int = 480, height: int = 480, span: float = 3.0,
                 vehicle_scale: float = 0.4, window: float = 5.0) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=(width / 100.0, height / 100.0), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(projection="3d")
        self.span = span
        self.scale = vehicle_scale
        self.window = window
        self.last_reference_path: tuple[np.ndarray, np.ndarray] | None = None
        self._trail: list[tuple[float, np.ndarray]] = []

    def draw_vehicle(self, core, i: int) -> np.ndarray:
        x = core.X[i]
        s = records.X_STATE
        p = x[s + records.S_POS:s + records.S_POS + 3]
        R = x[s + records.S_ROT:s + records.S_ROT + 9].reshape(3, 3)
        t = float(core.C[i, records.C_STEP]) * core.config.ctrl_dt
        code = int(x[records.X_CODE])
        coeffs = np.ascontiguousarray(x[records.X_COEF:records.X_COEF + TRAJ_PARAMS])
        times = np.linspace(max(0.0, t - self.window), t + self.window, 101)
        path = np.empty((times.size, TRAJ_OUT))
        for k, tk in enumerate(times):
            eval_traj_into(code, coeffs, float(tk), path[k])
        ref_now = np.empty(TRAJ_OUT)
        eval_traj_into(code, coeffs, t, ref_now)
        rotors = np.asarray(core.config.nominal_params.rotor_positions)
        pos = records.REFERENCE.slice("position")
        self.last_reference_path = (times, path[:, pos].copy())
        # the vehicle's own recent path (a new episode, or time going back, restarts it)
        if self._trail and t <= self._trail[-1][0]:
            self._trail.clear()
        if np.all(np.isfinite(p)):
            self._trail.append((t, p.copy()))
        while self._trail and self._trail[0][0] < t - self.window:
            self._trail.pop(0)
        trail = np.array([q for _, q in self._trail]) if self._trail else np.empty((0, 3))
        return self.draw(p, R, rotors, path[:, pos], ref_now[pos], t, trail=trail)

    def draw(self, position, rotation, rotor_positions, path, ref_point, time,
             trail=None) -> np.ndarray:
        ax = self.ax
        ax.cla()
        M = _NED_TO_ENU
        finite = np.all(np.isfinite(position)) and np.all(np.isfinite(rotation))
        c = M @ (position if finite else np.zeros(3))
        s = self.span

        def clipped(points_ned):  # 3-D axes do not clip lines: drop what leaves the box
            q = np.asarray(points_ned, dtype=np.float64).reshape(-1, 3) @ M.T
            q[np.any(np.abs(q - c) > s, axis=1)] = np.nan
            return q

        pe = clipped(path)
        ax.plot(pe[:, 0], pe[:, 1], pe[:, 2], color="0.45", lw=1.2, ls="--",
                label=f"reference (t +- {self.window:g} s)")
        if trail is not None and len(trail) > 1:
            te = clipped(trail)
            ax.plot(te[:, 0], te[:, 1], te[:, 2], color="tab:blue", lw=1.0, alpha=0.8,
                    label="vehicle path")
        r = M @ ref_point
        ax.scatter([r[0]], [r[1]], [r[2]], color="orange", s=20, label="reference now")
        if finite:
            arm = np.asarray(rotor_positions, dtype=np.float64)
            d = np.max(np.linalg.norm(arm, axis=1)) or 1.0
            k = self.scale / d
            Re = M @ rotation
            tips = (arm * k) @ Re.T + c
            for tip in tips:
                ax.plot([c[0], tip[0]], [c[1], tip[1]], [c[2], tip[2]], color="k", lw=2)
            ang = np.linspace(0.0, 2.0 * np.pi, 25)
            rr = 0.35 * self.scale
            for tip in tips:
                circle = (np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], 1) * rr) @ Re.T
                ax.plot(tip[0] + circle[:, 0], tip[1] + circle[:, 1], tip[2] + circle[:, 2],
                        color="tab:blue", lw=1)
            for axis, col in zip(range(3), ("r", "g", "b")):
                e = Re[:, axis] * self.scale * 1.5
                ax.plot([c[0], c[0] + e[0]], [c[1], c[1] + e[1]], [c[2], c[2] + e[2]],
                        color=col, lw=2)
        ax.set_xlim(c[0] - s, c[0] + s)
        ax.set_ylim(c[1] - s, c[1] + s)
        ax.set_zlim(c[2] - s, c[2] + s)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_zlabel("altitude (m)")
        ax.set_title(f"t = {time:6.2f} s")
        ax.legend(loc="upper left", fontsize=7)
        self.canvas.draw()
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[:, :, :3])

    def close(self) -> None:
        self.fig.clear()
