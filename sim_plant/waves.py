"""Irregular long-crested waves: ITTC spectra, discretisation and wave-slope amplitudes.

docs/model.md, irregular waves. Frequencies in rad/s, heights in m, periods in s, slopes in rad.
Two spectra: the paper's ITTC one-parameter spectrum (h only; the period follows from h) and,
for sea states given by height *and* period, the ITTC two-parameter (Bretschneider /
Pierson–Moskowitz form) spectrum in Hs and the peak period Tp.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

G_STD = 9.81  # m/s², gravity used throughout the rig

ITTC_A = 8.1e-3  # dimensionless Phillips constant of the ITTC spectrum (A = ITTC_A g²)
ITTC_B = 3.11  # m² s⁻⁴, the ITTC constant B·h² (B = ITTC_B / h²)

# Sea states of the paper's Table 1: (ω_min rad/s, ω_max rad/s, Δω rad/s, chosen h m).
SEA_STATES: dict[int, tuple[float, float, float, float]] = {
    1: (0.3, 3.0, 0.10, 2.0),
    2: (0.25, 2.33, 0.08, 3.75),
    3: (0.1, 1.66, 0.06, 6.0),
}

# Band of the frequency grid of the two-parameter spectrum, in units of ω_p: it holds 99.5 % of
# m₀ (the fraction above b·ω_p is 1 − exp(−5/(4b⁴)) = 0.49 % for b = 4; below 0.6 ω_p, 7e-5).
PEAK_GRID_BAND = (0.6, 4.0)


def ittc_spectrum(omega: ArrayLike, h_sig: float, g: float = G_STD) -> NDArray[np.float64]:
    """ITTC one-parameter spectrum S(ω) = 8.1e-3 g²/ω⁵ exp(−3.11/(h²ω⁴)) in m² s.

    S(0) is taken as its limit 0 (the exponential wins), so ω = 0 is allowed.
    """
    w = np.asarray(omega, dtype=float)
    out = np.zeros_like(w)
    pos = w > 0.0
    wp = w[pos]
    out[pos] = ITTC_A * g**2 / wp**5 * np.exp(-ITTC_B / (h_sig**2 * wp**4))
    return out


def ittc_m0(h_sig: float, g: float = G_STD) -> float:
    """Closed-form zeroth moment ∫₀^∞ S dω = A/(4B) in m² (substitute u = ω⁻⁴).

    With the rounded constant 3.11, 4√m₀ = 1.0013 h rather than exactly h
    (exactness needs B h² = 4·8.1e-3·g² = 3.118 for g = 9.81).
    """
    return ITTC_A * g**2 * h_sig**2 / (4.0 * ITTC_B)


def two_parameter_spectrum(omega: ArrayLike, hs: float, tp: float) -> NDArray[np.float64]:
    """ITTC two-parameter spectrum S(ω) = (5/16) Hs² ω_p⁴/ω⁵ exp(−5/4 (ω_p/ω)⁴) in m² s.

    ω_p = 2π/Tp is the peak frequency; S(0) is taken as its limit 0, so ω = 0 is allowed.
    """
    w = np.asarray(omega, dtype=float)
    wp4 = (2.0 * np.pi / tp) ** 4
    out = np.zeros_like(w)
    pos = w > 0.0
    wq = w[pos]
    out[pos] = 5.0 / 16.0 * hs**2 * wp4 / wq**5 * np.exp(-1.25 * wp4 / wq**4)
    return out


def two_parameter_m0(hs: float) -> float:
    """Closed-form zeroth moment of `two_parameter_spectrum`: Hs²/16 in m² (4√m₀ = Hs exactly)."""
    return hs**2 / 16.0


def sea_spectrum(
    omega: ArrayLike, h_sig: float, peak_period_s: float | None = None, g: float = G_STD
) -> NDArray[np.float64]:
    """`ittc_spectrum` (h_sig only) or, when peak_period_s is given, `two_parameter_spectrum`."""
    if peak_period_s is None:
        return ittc_spectrum(omega, h_sig, g)
    return two_parameter_spectrum(omega, h_sig, peak_period_s)


def peak_grid_bounds(
    peak_period_s: float, d_omega_max: float, n_min: int
) -> tuple[float, float, float]:
    """(ω_min, ω_max, Δω) of the grid for a two-parameter sea of peak period Tp.

    The band is `PEAK_GRID_BAND` × ω_p. Δω is the smaller of d_omega_max and the step that puts
    n_min components across the band, so the grid is never coarser than d_omega_max and never
    has fewer than n_min components (`frequency_grid` of the result gives the grid).
    """
    if peak_period_s <= 0.0 or d_omega_max <= 0.0 or n_min < 2:
        raise ValueError("need peak_period_s > 0, d_omega_max > 0 and n_min >= 2")
    wp = 2.0 * np.pi / peak_period_s
    lo, hi = PEAK_GRID_BAND[0] * wp, PEAK_GRID_BAND[1] * wp
    return lo, hi, min(d_omega_max, (hi - lo) / (n_min - 1))


def sea_state_grid(
    sea_state: int, peak_period_s: float | None = None
) -> tuple[float, float, float]:
    """(ω_min, ω_max, Δω) for a Table 1 sea state, optionally with a two-parameter peak period.

    Without peak_period_s: the row's own grid (docs/model.md). With it: `peak_grid_bounds` with
    the row's Δω as the coarsest step and the row's component count as the minimum, i.e. the
    band follows ω_p while the row keeps setting the resolution.
    """
    w_min, w_max, dw, _ = SEA_STATES[sea_state]
    if peak_period_s is None:
        return w_min, w_max, dw
    n_table = frequency_grid(w_min, w_max, dw).size
    return peak_grid_bounds(peak_period_s, dw, n_table)


def frequency_grid(omega_min: float, omega_max: float, d_omega: float) -> NDArray[np.float64]:
    """ω_min, ω_min+Δω, … up to ω_max inclusive (endpoint kept despite float rounding)."""
    if d_omega <= 0.0 or omega_max < omega_min:
        raise ValueError("need d_omega > 0 and omega_max >= omega_min")
    steps = (omega_max - omega_min) / d_omega
    n_steps = int(np.floor(steps + 1e-9))
    grid = omega_min + d_omega * np.arange(n_steps + 1, dtype=float)
    if abs(steps - round(steps)) < 1e-9:
        grid[-1] = omega_max  # snap the endpoint that rounding put at ω_max ± 1 ulp
    return grid


def wave_amplitudes(
    omega: ArrayLike,
    h_sig: float,
    d_omega: float,
    g: float = G_STD,
    peak_period_s: float | None = None,
) -> NDArray[np.float64]:
    """Component wave amplitudes ξ_i = √(2 S(ω_i) Δω) in m (S: `sea_spectrum`)."""
    return np.sqrt(2.0 * sea_spectrum(omega, h_sig, peak_period_s, g) * d_omega)


def slope_amplitudes(
    omega: ArrayLike,
    h_sig: float,
    d_omega: float,
    g: float = G_STD,
    peak_period_s: float | None = None,
) -> NDArray[np.float64]:
    """Component wave-slope amplitudes ψ_i = (ω_i²/g) ξ_i in rad (deep water, k = ω²/g)."""
    w = np.asarray(omega, dtype=float)
    return w**2 / g * wave_amplitudes(w, h_sig, d_omega, g, peak_period_s)


def pitch_factor(omega: ArrayLike, ship_length_m: float, g: float = G_STD) -> NDArray[np.float64]:
    """Pitch-excitation factor κ(ω) = 3(sin X − X cos X)/X³, X = (ω²/g) L/2.

    Froude–Krylov pitch moment of a wall-sided ship in head waves over its hydrostatic
    pitch stiffness, per unit wave slope. κ → 1 for long waves; the series
    1 − X²/10 + X⁴/280 is used for small X to avoid cancellation and division by zero.
    """
    w = np.asarray(omega, dtype=float)
    x = w**2 / g * ship_length_m / 2.0
    small = np.abs(x) < 1e-2
    xs = np.where(small, 1.0, x)  # dummy value where the series is used
    exact = 3.0 * (np.sin(xs) - xs * np.cos(xs)) / xs**3
    series = 1.0 - x**2 / 10.0 + x**4 / 280.0
    return np.where(small, series, exact)


def random_phases(n: int, seed: int | None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Roll and pitch phases in [0, 2π) rad: the first n draws of default_rng(seed), then n more."""
    rng = np.random.default_rng(seed)
    roll = rng.uniform(0.0, 2.0 * np.pi, n)
    pitch = rng.uniform(0.0, 2.0 * np.pi, n)
    return roll, pitch
