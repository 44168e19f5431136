"""Ship roll/pitch motion generators, evaluated analytically (docs/model.md, ship motion).

Every generator maps a time array t (s) to a `ShipAngles` of the same shape; there is no time
stepping, so any t can be sampled independently (also t as a 0-d array or float).
Angles in rad, rates in rad/s, accelerations in rad/s².
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim_plant import waves

FloatArray = NDArray[np.float64]
PitchModel = Literal["ship", "roll"]
ShipStart = Literal["rest", "steady"]


@dataclass(frozen=True, eq=False)
class ShipAngles:
    """Roll φ and pitch θ with their first two time derivatives (rad, rad/s, rad/s²)."""

    roll: FloatArray
    roll_rate: FloatArray
    roll_acc: FloatArray
    pitch: FloatArray
    pitch_rate: FloatArray
    pitch_acc: FloatArray


# (roll, roll_rate, roll_acc, pitch, pitch_rate, pitch_acc) as plain floats, in the argument
# order of rotation.deck_rotation_scalar.
AngleTuple = tuple[float, float, float, float, float, float]


class ShipMotion(Protocol):
    """Anything that gives the deck angles at given times."""

    def angles(self, t: ArrayLike) -> ShipAngles: ...

    def angles_at(self, t: float) -> AngleTuple: ...


def _times(t: ArrayLike) -> FloatArray:
    return np.asarray(t, dtype=float)


class StillShip:
    """A ship that does not move (fixed-pivot tests, external-push case)."""

    def angles(self, t: ArrayLike) -> ShipAngles:
        """All zeros, shaped like t."""
        z = np.zeros_like(_times(t))
        return ShipAngles(z, z.copy(), z.copy(), z.copy(), z.copy(), z.copy())

    def angles_at(self, t: float) -> AngleTuple:
        """All zeros as plain floats."""
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _ramp(t: FloatArray, ramp_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Start-up window w = ½(1 − cos(πt/Tr)) on [0, Tr), 1 after, 0 before; w, w', w''."""
    if ramp_s == 0.0:
        one = np.ones_like(t)
        return one, np.zeros_like(t), np.zeros_like(t)
    a = np.pi / ramp_s  # rad/s
    inside = (t >= 0.0) & (t < ramp_s)
    w = np.where(inside, 0.5 * (1.0 - np.cos(a * t)), np.where(t >= ramp_s, 1.0, 0.0))
    wd = np.where(inside, 0.5 * a * np.sin(a * t), 0.0)
    wdd = np.where(inside, 0.5 * a**2 * np.cos(a * t), 0.0)
    return w, wd, wdd


@dataclass(frozen=True)
class RegularCompoundMotion:
    """Table 4 motion platform: φ = A w sin(2πt/T), θ = A w sin(2πt/T + ϕ) (docs/model.md).

    roll_scale / pitch_scale multiply the roll and pitch amplitudes (0 gives roll-only or
    pitch-only motion). ramp_s = 0 is the literal sine (velocity jump at t = 0).
    """

    amplitude_rad: float
    period_s: float
    pitch_phase_rad: float = 0.0
    ramp_s: float = 0.0
    roll_scale: float = 1.0
    pitch_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.period_s <= 0.0:
            raise ValueError("period_s must be positive")
        if self.ramp_s < 0.0:
            raise ValueError("ramp_s must be >= 0")

    def _channel(
        self, t: FloatArray, scale: float, phase: float, w: tuple[FloatArray, ...]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        om = 2.0 * np.pi / self.period_s  # rad/s
        amp = self.amplitude_rad * scale
        s = np.sin(om * t + phase)
        c = np.cos(om * t + phase)
        w0, w1, w2 = w
        x = amp * w0 * s
        xd = amp * (w1 * s + w0 * om * c)
        xdd = amp * (w2 * s + 2.0 * w1 * om * c - w0 * om**2 * s)
        return x, xd, xdd

    def angles(self, t: ArrayLike) -> ShipAngles:
        """Exact angles and derivatives (product rule including w', w'')."""
        tt = _times(t)
        w = _ramp(tt, self.ramp_s)
        r = self._channel(tt, self.roll_scale, 0.0, w)
        p = self._channel(tt, self.pitch_scale, self.pitch_phase_rad, w)
        return ShipAngles(*r, *p)

    def angles_at(self, t: float) -> AngleTuple:
        """Scalar fast path of `angles` (plain floats, no numpy)."""
        if self.ramp_s == 0.0:
            w0, w1, w2 = 1.0, 0.0, 0.0
        elif 0.0 <= t < self.ramp_s:
            a = math.pi / self.ramp_s
            w0, w1, w2 = (
                0.5 * (1.0 - math.cos(a * t)),
                0.5 * a * math.sin(a * t),
                0.5 * a * a * math.cos(a * t),
            )
        else:
            w0, w1, w2 = (1.0 if t >= self.ramp_s else 0.0), 0.0, 0.0
        om = 2.0 * math.pi / self.period_s
        out: list[float] = []
        for scale, phase in ((self.roll_scale, 0.0), (self.pitch_scale, self.pitch_phase_rad)):
            amp = self.amplitude_rad * scale
            sn, cs = math.sin(om * t + phase), math.cos(om * t + phase)
            out += [
                amp * w0 * sn,
                amp * (w1 * sn + w0 * om * cs),
                amp * (w2 * sn + 2.0 * w1 * om * cs - w0 * om * om * sn),
            ]
        return (out[0], out[1], out[2], out[3], out[4], out[5])


class RollParameters(NamedTuple):
    """Coefficients of eq. (9): (I+ΔI) φ̈ + 2 N_μ φ̇ + D h φ = D h ψ."""

    dh_nm_per_rad: float  # D·h, N m/rad
    inertia_kgm2: float  # I_x + ΔI_x, kg m²
    n_mu_nms: float  # N_μ, N m s


def roll_parameters(
    displacement_t: float = 6500.0,
    gm_m: float = 1.5,
    period_s: float = 12.5,
    mu: float = 0.1202,
    g: float = waves.G_STD,
) -> RollParameters:
    """Dh = Δ g GM, I+ΔI = Dh (T_φ/2π)², N_μ = μ ω_φ (I+ΔI) (docs/model.md, irregular waves)."""
    dh = displacement_t * 1000.0 * g * gm_m
    omega_n = 2.0 * np.pi / period_s
    inertia = dh / omega_n**2
    return RollParameters(dh, inertia, mu * omega_n * inertia)


def _free_coefficients(
    omega_n: float, zeta: float, x0: float, v0: float
) -> tuple[complex, complex]:
    """(C, λ) with x = Re(C e^{λt}) solving ẍ + 2ζω_n ẋ + ω_n² x = 0, x(0) = x0, ẋ(0) = v0."""
    if not 0.0 <= zeta < 1.0:
        raise ValueError("only underdamped oscillators (0 <= zeta < 1) are supported")
    sigma = zeta * omega_n
    omega_d = omega_n * math.sqrt(1.0 - zeta**2)
    return complex(x0, -(v0 + sigma * x0) / omega_d), complex(-sigma, omega_d)


def damped_free_response(
    t: ArrayLike, omega_n: float, zeta: float, x0: float, v0: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact solution of ẍ + 2ζω_n ẋ + ω_n² x = 0 with x(0) = x0, ẋ(0) = v0 (0 ≤ ζ < 1).

    Written as x = Re(C e^{λt}), λ = −ζω_n + iω_d, ω_d = ω_n√(1−ζ²); returns x, ẋ, ẍ.
    """
    c, lam = _free_coefficients(omega_n, zeta, x0, v0)
    e = c * np.exp(lam * _times(t))
    return e.real, (lam * e).real, (lam**2 * e).real


def _forced_coefficients(
    omega_n: float, zeta: float, omega: FloatArray, amplitudes: FloatArray, phases: FloatArray
) -> tuple[NDArray[np.complex128], complex, complex]:
    """Exact response from rest of ẍ + 2ζω_n ẋ + ω_n² x = ω_n² Σ a_i cos(ω_i t + ε_i).

    Steady state: per component the transfer function H = ω_n²/(ω_n² − ω² + 2iζω_nω), so
    x_ss = Re Σ z_i e^{iω_i t}; plus the damped homogeneous solution Re(C e^{λt}) that makes
    x(0) = ẋ(0) = 0. Returns the (m, 3) complex amplitudes of x, ẋ, ẍ, then C and λ.
    """
    h = omega_n**2 / (omega_n**2 - omega**2 + 2j * zeta * omega_n * omega)
    z = h * amplitudes * np.exp(1j * phases)
    k = np.stack([z, 1j * omega * z, -(omega**2) * z], axis=-1)
    c, lam = _free_coefficients(
        omega_n, zeta, -float(np.sum(k[:, 0].real)), -float(np.sum(k[:, 1].real))
    )
    return k, c, lam


def _frozen(x: ArrayLike) -> FloatArray:
    """Read-only 1-D float copy (the precomputed response must not go stale)."""
    a = np.array(x, dtype=float, ndmin=1)
    a.setflags(write=False)
    return a


class WaveDrivenShip:
    """Roll (eq. 9) and assumed pitch driven by a sum of wave-slope components (docs/model.md).

    φ̈ + 2μω_φ φ̇ + ω_φ² φ = ω_φ² Σ ψ_i cos(ω_i t + ε_i)
    θ̈ + 2ζ_θ ω_θ θ̇ + ω_θ² θ = ω_θ² Σ κ(ω_i) ψ_i cos(ω_i t + ε_p,i)
    pitch_model="roll" drives pitch with the roll equation (ω_φ, μ, κ = 1) and its own phases.
    Solved exactly, with the waves already present at t = 0. start="rest" (the default): the
    ship is upright and still at t = 0, and the damped free response that makes it so rings
    for about 1/(μω_φ) ≈ 17 s in roll. start="steady": the ship is on the waves' steady-state
    motion from t = 0 (the free response is left out), as if the sea had been running for
    long; what sweeps and operability maps of a sea state want.
    """

    def __init__(
        self,
        omega: ArrayLike,
        slope_amplitudes: ArrayLike,
        roll_phases: ArrayLike,
        pitch_phases: ArrayLike,
        roll_period_s: float = 12.5,
        roll_damping: float = 0.1202,
        pitch_period_s: float = 6.0,
        pitch_damping: float = 0.25,
        ship_length_m: float = 109.0,
        pitch_model: PitchModel = "ship",
        g: float = waves.G_STD,
        start: ShipStart = "rest",
    ) -> None:
        if start not in ("rest", "steady"):
            raise ValueError(f"start must be 'rest' or 'steady', not {start!r}")
        self.start: ShipStart = start
        self.omega = _frozen(omega)  # rad/s
        self.slope_amplitudes = _frozen(slope_amplitudes)  # rad
        self.roll_phases = _frozen(roll_phases)  # rad
        self.pitch_phases = _frozen(pitch_phases)  # rad
        n = self.omega.shape
        if not (
            self.slope_amplitudes.shape == self.roll_phases.shape == n == self.pitch_phases.shape
        ):
            raise ValueError("omega, slope_amplitudes and both phase arrays must have equal length")
        if pitch_model not in ("ship", "roll"):
            raise ValueError(f"pitch_model must be 'ship' or 'roll', not {pitch_model!r}")
        self.pitch_model: PitchModel = pitch_model
        self.roll_omega_n = 2.0 * np.pi / roll_period_s  # rad/s
        self.roll_damping = float(roll_damping)
        if pitch_model == "ship":
            self.pitch_omega_n = 2.0 * np.pi / pitch_period_s
            self.pitch_damping = float(pitch_damping)
            self.pitch_kappa = waves.pitch_factor(self.omega, ship_length_m, g)
        else:
            self.pitch_omega_n = self.roll_omega_n
            self.pitch_damping = self.roll_damping
            self.pitch_kappa = np.ones_like(self.omega)
        self.pitch_kappa.setflags(write=False)
        roll = _forced_coefficients(
            self.roll_omega_n,
            self.roll_damping,
            self.omega,
            self.slope_amplitudes,
            self.roll_phases,
        )
        pitch = _forced_coefficients(
            self.pitch_omega_n,
            self.pitch_damping,
            self.omega,
            self.pitch_kappa * self.slope_amplitudes,
            self.pitch_phases,
        )
        # (m, 6) steady-state amplitudes of φ, φ̇, φ̈, θ, θ̇, θ̈; both share the e^{iω_i t}.
        self._k = np.concatenate([roll[0], pitch[0]], axis=1)
        # the free response that starts the ship from rest; none on the steady-state motion
        self._c = (roll[1], pitch[1]) if start == "rest" else (0j, 0j)
        self._lam = (roll[2], pitch[2])

    @classmethod
    def from_sea_state(
        cls,
        h_sig: float,
        omega_min: float,
        omega_max: float,
        d_omega: float,
        seed: int | None = 1,
        g: float = waves.G_STD,
        peak_period_s: float | None = None,
        **kwargs: Any,
    ) -> WaveDrivenShip:
        """ITTC sea of significant height h_sig (m) on the given grid, phases from seed.

        peak_period_s (s) switches from the one-parameter ITTC spectrum to the two-parameter
        one with Hs = h_sig and Tp = peak_period_s (`waves.sea_spectrum`).
        """
        omega = waves.frequency_grid(omega_min, omega_max, d_omega)
        psi = waves.slope_amplitudes(omega, h_sig, d_omega, g, peak_period_s)
        roll_ph, pitch_ph = waves.random_phases(omega.size, seed)
        return cls(omega, psi, roll_ph, pitch_ph, g=g, **kwargs)

    @classmethod
    def from_table(
        cls,
        sea_state: int,
        seed: int | None = 1,
        h_sig: float | None = None,
        peak_period_s: float | None = None,
        **kwargs: Any,
    ) -> WaveDrivenShip:
        """Sea state 1, 2 or 3 of `waves.SEA_STATES`; h_sig overrides the chosen height.

        With peak_period_s the two-parameter spectrum (Hs = h_sig or the row's height) is used
        on the grid of `waves.sea_state_grid`: its band follows ω_p = 2π/Tp, the row sets Δω.
        """
        w_min, w_max, dw = waves.sea_state_grid(sea_state, peak_period_s)
        h = waves.SEA_STATES[sea_state][3] if h_sig is None else h_sig
        return cls.from_sea_state(h, w_min, w_max, dw, seed, peak_period_s=peak_period_s, **kwargs)

    @classmethod
    def regular_wave(
        cls,
        slope_amplitude_rad: float,
        omega: float,
        roll_phase_rad: float = 0.0,
        pitch_phase_rad: float = 0.0,
        **kwargs: Any,
    ) -> WaveDrivenShip:
        """One regular wave component through the same ship ("control group 1")."""
        return cls([omega], [slope_amplitude_rad], [roll_phase_rad], [pitch_phase_rad], **kwargs)

    def wave_slopes(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Excitations ψ_r(t) and κ-weighted ψ_p(t) in rad (the right-hand sides / ω_n²)."""
        ph = np.multiply.outer(_times(t), self.omega)
        psi_r = np.cos(ph + self.roll_phases) @ self.slope_amplitudes
        psi_p = np.cos(ph + self.pitch_phases) @ (self.pitch_kappa * self.slope_amplitudes)
        return psi_r, psi_p

    def angles(self, t: ArrayLike) -> ShipAngles:
        """Exact roll and pitch with rates and accelerations at times t (s)."""
        tt = _times(t)
        ss = (np.exp(1j * np.multiply.outer(tt, self.omega)) @ self._k).real
        out: list[FloatArray] = []
        for ch in (0, 1):
            lam = self._lam[ch]
            e = self._c[ch] * np.exp(lam * tt)
            out += [
                ss[..., 3 * ch] + e.real,
                ss[..., 3 * ch + 1] + (lam * e).real,
                ss[..., 3 * ch + 2] + (lam * lam * e).real,
            ]
        return ShipAngles(*out)

    def angles_at(self, t: float) -> AngleTuple:
        """Scalar fast path of `angles` for a simulator's per-step loop (plain floats)."""
        ss = (np.exp(1j * t * self.omega) @ self._k).real.tolist()
        er = self._c[0] * cmath.exp(self._lam[0] * t)
        ep = self._c[1] * cmath.exp(self._lam[1] * t)
        lr, lp = self._lam
        return (
            ss[0] + er.real,
            ss[1] + (lr * er).real,
            ss[2] + (lr * lr * er).real,
            ss[3] + ep.real,
            ss[4] + (lp * ep).real,
            ss[5] + (lp * lp * ep).real,
        )
