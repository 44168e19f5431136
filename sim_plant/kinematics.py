"""Everything the payload sees that does not depend on the payload, computed ahead in chunks.

The ship's motion and the crane's joints are prescribed by the scenario (the payload does not
act back on a 6500 t ship), so the boom tip E, the arm tips N1..N3 and the hoist length H are
evaluated vectorised over a whole chunk of the half-step time grid that RK4 needs, and the hot
loop then reads plain floats. Inertial motion of a ship-fixed point p(t) (docs/model.md, frames):
x = Q p + d, x' = Q' p + Q p' + d', x'' = Q'' p + 2 Q' p' + Q p'' + d'', where d is the sway
centre's translation (surge, sway, heave; zero unless the ship is ``six_dof``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ppcdm_ctrl.model.geometry import ArmGeometry, crane_points
from ppcdm_ctrl.model.rotation import deck_rotation
from sim_plant.crane import JointTrajectory
from sim_plant.scenario import Push
from sim_plant.ship_translation import WaveTranslation

OUT_COLUMNS = [
    "Q00",
    "Q01",
    "Q02",
    "Q10",
    "Q11",
    "Q12",
    "Q20",
    "Q21",
    "Q22",
    "Qd00",
    "Qd01",
    "Qd02",
    "Qd10",
    "Qd11",
    "Qd12",
    "Qd20",
    "Qd21",
    "Qd22",
    "roll",
    "roll_rate",
    "pitch",
    "pitch_rate",
    "H",
    "slew",
    "luff",
    "Esx",
    "Esy",
    "Esz",
    "N1sx",
    "N1sy",
    "N1sz",
    "N2sx",
    "N2sy",
    "N2sz",
    "N3sx",
    "N3sy",
    "N3sz",
    "Esdx",
    "Esdy",
    "Esdz",
    "dx",
    "dy",
    "dz",
    "ddx",
    "ddy",
    "ddz",
]
FD_STEP_S = 1e-4  # central-difference step for the ship-frame velocity of moving crane points

# Column layout of one kinematic sample (one row of KinematicChunk.rows).
COLUMNS = [
    "Ex",
    "Ey",
    "Ez",
    "Edx",
    "Edy",
    "Edz",
    "Eddx",
    "Eddy",
    "Eddz",
    "H",
    "Hd",
    "Hdd",
    "N1x",
    "N1y",
    "N1z",
    "N2x",
    "N2y",
    "N2z",
    "N3x",
    "N3y",
    "N3z",
    "N1dx",
    "N1dy",
    "N1dz",
    "N2dx",
    "N2dy",
    "N2dz",
    "N3dx",
    "N3dy",
    "N3dz",
    "Fx",
    "Fy",
    "Fz",
]


@dataclass(frozen=True)
class KinematicChunk:
    """Samples on the grid t0 + k*h/2, k = 0..2n: rows of plain floats, plus arrays for output."""

    t0: float
    half_step: float
    rows: np.ndarray  # (2n+1, len(COLUMNS)) the world on the half-step grid
    Q: np.ndarray  # (m, 3, 3) ship -> inertial rotation
    Qd: np.ndarray  # (m, 3, 3) its time derivative
    slew: np.ndarray  # (m,) rad
    luff: np.ndarray  # (m,) rad
    points_ship: np.ndarray  # (m, 4, 3) E, N1, N2, N3 in the ship frame
    out_rows: np.ndarray  # (n+1, len(OUT_COLUMNS)) per full step


class Kinematics:
    """Evaluates the prescribed world (ship, crane joints, push) on demand."""

    def __init__(
        self,
        ship,
        geometry: ArmGeometry,
        base_z_m: float,
        hoist: JointTrajectory,
        slew: JointTrajectory,
        luff: JointTrajectory,
        push: Push | None,
        translation: WaveTranslation | None = None,
    ) -> None:
        self.ship = ship
        self.translation = translation
        self.geometry = geometry
        self.base_z_m = base_z_m
        self.hoist = hoist
        self.slew = slew
        self.luff = luff
        self.push = push

    def points_ship(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ship-frame E, N1..N3 (m, 4, 3) and their first and second time derivatives."""
        p = self._points(t)
        if not (self.slew.moving or self.luff.moving):
            zero = np.zeros_like(p)
            return p, zero, zero
        h = FD_STEP_S
        p_plus, p_minus = self._points(t + h), self._points(t - h)
        return p, (p_plus - p_minus) / (2 * h), (p_plus - 2 * p + p_minus) / h**2

    def _points(self, t: np.ndarray) -> np.ndarray:
        slew = self.slew.evaluate(t)[0]
        luff = self.luff.evaluate(t)[0]
        e, n1, n2, n3 = crane_points(self.geometry, slew, luff, self.base_z_m)
        return np.stack((e, n1, n2, n3), axis=1)

    def push_force(self, t: np.ndarray) -> np.ndarray:
        """External force on the payload in ship axes, (m, 3)."""
        f = np.zeros((t.shape[0], 3))
        if self.push is not None:
            d = self.push.duration_s
            tau = (t - self.push.start_s) / d
            shape = np.where((tau > 0) & (tau < 1), np.sin(np.pi * np.clip(tau, 0, 1)), 0.0)
            f[:, 0] = self.push.force_x_n * shape
            f[:, 1] = self.push.force_y_n * shape
        return f

    def chunk(self, t0: float, n_steps: int, dt: float) -> KinematicChunk:
        """The world on t0 + k dt/2 for k = 0..2 n_steps."""
        t = t0 + 0.5 * dt * np.arange(2 * n_steps + 1)
        angles = self.ship.angles(t)
        Q, Qd, Qdd = deck_rotation(angles)
        p, pd, pdd = self.points_ship(t)
        # inertial position / velocity / acceleration of the 4 points: (m, 4, 3)
        x = np.einsum("mij,mpj->mpi", Q, p)
        xd = np.einsum("mij,mpj->mpi", Qd, p) + np.einsum("mij,mpj->mpi", Q, pd)
        e_dd = (
            np.einsum("mij,mj->mi", Qdd, p[:, 0])
            + 2.0 * np.einsum("mij,mj->mi", Qd, pd[:, 0])
            + np.einsum("mij,mj->mi", Q, pdd[:, 0])
        )
        if self.translation is not None:
            d, dd, ddd = self.translation.motion(t)
            x = x + d[:, None, :]
            xd = xd + dd[:, None, :]
            e_dd = e_dd + ddd
        else:
            d = dd = np.zeros((t.shape[0], 3))
        H, Hd, Hdd = self.hoist.evaluate(t)
        f_ship = self.push_force(t)
        f_inertial = np.einsum("mij,mj->mi", Q, f_ship)
        table = np.concatenate(
            (
                x[:, 0],
                xd[:, 0],
                e_dd,
                H[:, None],
                Hd[:, None],
                Hdd[:, None],
                x[:, 1:].reshape(-1, 9),
                xd[:, 1:].reshape(-1, 9),
                f_inertial,
            ),
            axis=1,
        )
        slew = self.slew.evaluate(t)[0]
        luff = self.luff.evaluate(t)[0]
        out = np.concatenate(
            (
                Q.reshape(-1, 9),
                Qd.reshape(-1, 9),
                np.stack(
                    (angles.roll, angles.roll_rate, angles.pitch, angles.pitch_rate, H, slew, luff),
                    axis=1,
                ),
                p.reshape(-1, 12),
                pd[:, 0],
                d,
                dd,
            ),
            axis=1,
        )[::2]
        return KinematicChunk(
            t0,
            0.5 * dt,
            np.ascontiguousarray(table),
            Q,
            Qd,
            slew,
            luff,
            p,
            np.ascontiguousarray(out),
        )
