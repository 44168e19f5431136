"""The ship's surge, sway and heave from response amplitude operators (the ``six_dof`` option).

The roll/pitch ship (`sim_plant.ship.WaveDrivenShip`) turns about a sway centre R that stays
put. A real ship also translates with the waves. Here R moves by d(t) = (surge, sway, heave)
in inertial axes, a linear superposition over the same wave components and phases that drive
roll (the beam sea, `roll_phases`) and pitch (the head sea, `pitch_phases`):

* wave amplitude ξ_i = ψ_i g / ω_i² (deep water, from the slope amplitude ψ_i), wave number
  k_i = ω_i² / g; the elevation is in quadrature with the slope, the horizontal orbital
  displacement in phase with it.
* heave: a second-order RAO ω_h² / (ω_h² − ω² + 2 i ζ_h ω_h ω) on the elevation averaged over
  the ship (sinc(k B/2) for the beam sea, sinc(k L/2) for the head sea), the two seas weighted
  1/√2 each so the heave variance is that of one sea; natural period and damping are options.
* sway (beam sea) and surge (head sea): a free-floating hull follows the orbital motion in long
  waves and averages it over its beam / length: RAO sinc(k B/2) resp. sinc(k L/2), no
  restoring force.

Steady-state response only (no start-up transient): with ``start: rest`` the angles start from
rest while the translation runs from t = 0; the payload starts at rest relative to the deck
either way. Yaw is not modelled. Lengths in m, times in s.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim_plant import waves

FloatArray = NDArray[np.float64]


def _sinc(x: FloatArray) -> FloatArray:
    """sin(x)/x, 1 at x = 0."""
    return np.sinc(x / np.pi)


class WaveTranslation:
    """Surge, sway and heave of the sway centre R for one set of wave components."""

    def __init__(
        self,
        omega: ArrayLike,
        slope_amplitudes: ArrayLike,
        roll_phases: ArrayLike,
        pitch_phases: ArrayLike,
        heave_period_s: float = 6.0,
        heave_damping: float = 0.2,
        ship_length_m: float = 109.0,
        ship_beam_m: float = 16.0,
        g: float = waves.G_STD,
    ) -> None:
        w = np.asarray(omega, dtype=float)
        psi = np.asarray(slope_amplitudes, dtype=float)
        if heave_period_s <= 0.0 or heave_damping < 0.0:
            raise ValueError("need heave_period_s > 0 and heave_damping >= 0")
        if ship_length_m <= 0.0 or ship_beam_m <= 0.0:
            raise ValueError("need ship_length_m > 0 and ship_beam_m > 0")
        k = w**2 / g
        xi = np.where(w > 0.0, psi / np.where(k > 0.0, k, 1.0), 0.0)  # wave amplitudes, m
        wh = 2.0 * math.pi / heave_period_s
        heave_rao = wh**2 / (wh**2 - w**2 + 2j * heave_damping * wh * w)
        beam = _sinc(k * ship_beam_m / 2.0)
        length = _sinc(k * ship_length_m / 2.0)
        # complex amplitudes of each component: slope ~ cos(ωt + φ) = Re e^{i(ωt+φ)}; the
        # elevation ξ sin(ωt + φ) = Re(-i ξ e^{i(ωt+φ)})
        er = np.exp(1j * np.asarray(roll_phases, dtype=float))
        ep = np.exp(1j * np.asarray(pitch_phases, dtype=float))
        surge = length * xi * ep
        sway = beam * xi * er
        heave = -1j * heave_rao * xi * (beam * er + length * ep) / math.sqrt(2.0)
        self.omega = w
        self._amp = np.stack((surge, sway, heave), axis=1)  # (n, 3) complex, m

    def motion(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """d, d' and d'' of R at times t: three arrays of shape t.shape + (3,), m, m/s, m/s²."""
        tt = np.asarray(t, dtype=float)
        e = np.exp(1j * np.multiply.outer(tt, self.omega))  # (..., n)
        iw = 1j * self.omega
        d = (e @ self._amp).real
        dd = (e @ (iw[:, None] * self._amp)).real
        ddd = (e @ ((iw * iw)[:, None] * self._amp)).real
        return d, dd, ddd

    def heave_rms_m(self) -> float:
        """Standard deviation of the heave (m): √(Σ |A_i|² / 2)."""
        return float(np.sqrt(0.5 * np.sum(np.abs(self._amp[:, 2]) ** 2)))
