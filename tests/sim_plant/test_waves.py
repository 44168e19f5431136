"""ITTC spectrum, Table 1 frequency grids, slope amplitudes, pitch factor and phases."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from sim_plant import waves

G = 9.81


@pytest.mark.parametrize("h", [0.5, 2.0, 3.75, 6.0, 9.0])
def test_ittc_m0_integral_matches_closed_form(h: float) -> None:
    # Split at the peak so quad sees the sharp low-frequency cut-off.
    w_peak = (4.0 * waves.ITTC_B / (5.0 * h**2)) ** 0.25
    lo, _ = quad(lambda w: float(waves.ittc_spectrum(w, h)), 0.0, w_peak, epsabs=0, epsrel=1e-12)
    hi, _ = quad(lambda w: float(waves.ittc_spectrum(w, h)), w_peak, np.inf, epsabs=0, epsrel=1e-12)
    assert lo + hi == pytest.approx(waves.ittc_m0(h), rel=1e-8)


@pytest.mark.parametrize("h", [0.5, 2.0, 3.75, 6.0, 9.0])
def test_ittc_significant_height(h: float) -> None:
    """4√m₀ equals h up to the rounding of the ITTC constant 3.11 (exact value 3.118)."""
    hs = 4.0 * math.sqrt(waves.ittc_m0(h))
    exact_ratio = math.sqrt(4.0 * waves.ITTC_A * G**2 / waves.ITTC_B)  # 1.00129
    assert hs / h == pytest.approx(exact_ratio, rel=1e-12)
    assert hs == pytest.approx(h, rel=1.5e-3)


def test_ittc_spectrum_shape() -> None:
    w = np.array([0.0, 0.05, 0.5, 1.0, 5.0])
    s = waves.ittc_spectrum(w, 3.75)
    assert s[0] == 0.0 and s[1] < 1e-30
    assert np.all(s[2:] > 0.0)
    # Peak at ω_p = (4B/(5h²))^(1/4)
    w_peak = (4.0 * waves.ITTC_B / (5.0 * 3.75**2)) ** 0.25
    assert waves.ittc_spectrum(w_peak, 3.75) > waves.ittc_spectrum(w_peak * 1.01, 3.75)
    assert waves.ittc_spectrum(w_peak, 3.75) > waves.ittc_spectrum(w_peak * 0.99, 3.75)


@pytest.mark.parametrize(
    ("state", "count"),
    [(1, 28), (2, 27), (3, 27)],
)
def test_frequency_grid_table1(state: int, count: int) -> None:
    w_min, w_max, dw, _ = waves.SEA_STATES[state]
    grid = waves.frequency_grid(w_min, w_max, dw)
    assert grid.size == count
    assert grid[0] == w_min
    assert grid[-1] == pytest.approx(w_max, abs=1e-12)
    assert np.allclose(np.diff(grid), dw, atol=1e-12)


def test_frequency_grid_non_integer_span() -> None:
    grid = waves.frequency_grid(0.0, 1.05, 0.1)
    assert grid.size == 11 and grid[-1] == pytest.approx(1.0)
    with pytest.raises(ValueError):
        waves.frequency_grid(1.0, 0.5, 0.1)


def test_sea_state_heights() -> None:
    assert [waves.SEA_STATES[k][3] for k in (1, 2, 3)] == [2.0, 3.75, 6.0]


def test_amplitudes() -> None:
    w = waves.frequency_grid(0.25, 2.33, 0.08)
    xi = waves.wave_amplitudes(w, 3.75, 0.08)
    psi = waves.slope_amplitudes(w, 3.75, 0.08)
    assert np.allclose(xi, np.sqrt(2.0 * waves.ittc_spectrum(w, 3.75) * 0.08), rtol=1e-15)
    assert np.allclose(psi, w**2 / G * xi, rtol=1e-15)
    # Discrete variance Σ ξ²/2 approximates m₀ over the band
    assert np.sum(xi**2) / 2.0 == pytest.approx(waves.ittc_m0(3.75), rel=0.05)


def test_pitch_factor_long_and_short_waves() -> None:
    length = 109.0
    # Long waves: κ → 1, including ω = 0 exactly (no division by zero)
    k0 = waves.pitch_factor(np.array([0.0, 1e-4, 0.05]), length)
    assert np.all(np.isfinite(k0))
    assert k0[0] == 1.0
    assert np.allclose(k0, 1.0, atol=1e-3)
    # Series branch and exact branch agree across the switch X = 1e-2
    x = np.array([0.99e-2, 1.01e-2])
    w = np.sqrt(2.0 * G * x / length)
    kx = waves.pitch_factor(w, length)
    assert np.allclose(kx, 1.0 - x**2 / 10.0, atol=1e-10)
    # Wavelength λ = 2πg/ω² equal to the ship length: X = π, κ = 3/π²
    w_ship = math.sqrt(2.0 * math.pi * G / length)
    assert float(waves.pitch_factor(w_ship, length)) == pytest.approx(3.0 / math.pi**2, rel=1e-9)
    # Waves of at most half the ship length: |κ| ≤ 0.08
    lam = np.linspace(1.0, length / 2.0, 2000)
    w_short = np.sqrt(2.0 * math.pi * G / lam)
    assert np.max(np.abs(waves.pitch_factor(w_short, length))) <= 0.08
    # κ decreases monotonically from 1 over the long-wave range up to its first zero
    w_long = np.linspace(0.0, 0.85, 200)
    assert np.all(np.diff(waves.pitch_factor(w_long, length)) < 0.0)


def test_random_phases_seeded() -> None:
    roll, pitch = waves.random_phases(27, 1)
    draws = np.random.default_rng(1).uniform(0.0, 2.0 * np.pi, 54)
    assert np.array_equal(roll, draws[:27])
    assert np.array_equal(pitch, draws[27:])
    assert np.all((roll >= 0.0) & (roll < 2.0 * np.pi))
    again = waves.random_phases(27, 1)
    other = waves.random_phases(27, 2)
    assert np.array_equal(again[0], roll) and np.array_equal(again[1], pitch)
    assert not np.allclose(other[0], roll)
