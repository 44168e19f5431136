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


@pytest.mark.parametrize(
    ("hs", "tp"), [(0.5, 3.0), (1.0, 5.0), (2.0, 9.0), (4.0, 13.0), (8.0, 20.0)]
)
def test_two_parameter_m0_integral_is_hs_squared_over_16(hs: float, tp: float) -> None:
    wp = 2.0 * math.pi / tp
    lo, _ = quad(
        lambda w: float(waves.two_parameter_spectrum(w, hs, tp)), 0.0, wp, epsabs=0, epsrel=1e-12
    )
    hi, _ = quad(
        lambda w: float(waves.two_parameter_spectrum(w, hs, tp)),
        wp,
        np.inf,
        epsabs=0,
        epsrel=1e-12,
    )
    assert lo + hi == pytest.approx(hs**2 / 16.0, rel=1e-8)
    assert waves.two_parameter_m0(hs) == hs**2 / 16.0
    assert 4.0 * math.sqrt(waves.two_parameter_m0(hs)) == pytest.approx(hs, rel=1e-15)


def test_two_parameter_spectrum_shape() -> None:
    hs, tp = 3.0, 9.0
    wp = 2.0 * math.pi / tp
    s = waves.two_parameter_spectrum(np.array([0.0, 0.05, wp, 5.0]), hs, tp)
    assert s[0] == 0.0 and s[1] < 1e-30 and np.all(s[2:] > 0.0)
    # Peak at ω_p = 2π/Tp, value (5/16) Hs²/ω_p e^{-5/4}
    assert s[2] == pytest.approx(5.0 / 16.0 * hs**2 / wp * math.exp(-1.25), rel=1e-14)
    assert s[2] > float(waves.two_parameter_spectrum(wp * 1.01, hs, tp))
    assert s[2] > float(waves.two_parameter_spectrum(wp * 0.99, hs, tp))
    # ω⁻⁵ tail
    far = waves.two_parameter_spectrum(np.array([20.0 * wp, 40.0 * wp]), hs, tp)
    assert far[0] / far[1] == pytest.approx(32.0, rel=1e-5)


def test_sea_spectrum_dispatch_and_default_amplitudes_unchanged() -> None:
    w = waves.frequency_grid(0.25, 2.33, 0.08)
    assert np.array_equal(waves.sea_spectrum(w, 3.75), waves.ittc_spectrum(w, 3.75))
    assert np.array_equal(
        waves.sea_spectrum(w, 3.75, 9.0), waves.two_parameter_spectrum(w, 3.75, 9.0)
    )
    # Without a peak period the amplitudes are the one-parameter ones, bit for bit.
    assert np.array_equal(
        waves.wave_amplitudes(w, 3.75, 0.08), np.sqrt(2.0 * waves.ittc_spectrum(w, 3.75) * 0.08)
    )
    psi = waves.slope_amplitudes(w, 3.0, 0.08, peak_period_s=9.0)
    xi = np.sqrt(2.0 * waves.two_parameter_spectrum(w, 3.0, 9.0) * 0.08)
    assert np.allclose(psi, w**2 / G * xi, rtol=1e-15)


@pytest.mark.parametrize("state", [1, 2, 3])
def test_sea_state_grid_without_peak_period_is_table1(state: int) -> None:
    assert waves.sea_state_grid(state) == waves.SEA_STATES[state][:3]


@pytest.mark.parametrize("state", [1, 2, 3])
@pytest.mark.parametrize("tp", [2.0, 5.0, 7.0, 9.0, 11.0, 13.0, 20.0, 30.0])
def test_peak_period_grid_band_and_resolution(state: int, tp: float) -> None:
    w_min, w_max, dw_table, _ = waves.SEA_STATES[state]
    n_table = waves.frequency_grid(w_min, w_max, dw_table).size
    lo, hi, dw = waves.sea_state_grid(state, tp)
    grid = waves.frequency_grid(lo, hi, dw)
    wp = 2.0 * math.pi / tp
    assert grid[0] == pytest.approx(0.6 * wp, rel=1e-12)
    assert grid[-1] <= 4.0 * wp * (1 + 1e-12) and grid[-1] > 4.0 * wp - dw
    assert dw <= dw_table * (1 + 1e-12)  # never coarser than the Table 1 row
    assert grid.size >= n_table  # never fewer components than the Table 1 row
    # The grid covers [0.7 ω_p, 3 ω_p] with margin on both sides.
    assert grid[0] < 0.7 * wp and grid[-1] > 3.0 * wp


@pytest.mark.parametrize("state", [1, 2, 3])
@pytest.mark.parametrize("hs", [1.0, 4.0])
@pytest.mark.parametrize("tp", [5.0, 7.0, 9.0, 11.0, 13.0])
def test_discretised_two_parameter_m0(state: int, hs: float, tp: float) -> None:
    """Σ ξ_i²/2 on the peak-period grid is Hs²/16 less the 0.5 % tail beyond 4 ω_p."""
    lo, hi, dw = waves.sea_state_grid(state, tp)
    grid = waves.frequency_grid(lo, hi, dw)
    xi = waves.wave_amplitudes(grid, hs, dw, peak_period_s=tp)
    m0 = float(np.sum(xi**2) / 2.0)
    assert m0 == pytest.approx(hs**2 / 16.0, rel=0.01)
    assert m0 == pytest.approx(hs**2 / 16.0 * math.exp(-1.25 / 4**4), rel=2e-3)


def test_peak_grid_bounds_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        waves.peak_grid_bounds(0.0, 0.08, 27)
    with pytest.raises(ValueError):
        waves.peak_grid_bounds(9.0, 0.0, 27)
    with pytest.raises(ValueError):
        waves.peak_grid_bounds(9.0, 0.08, 1)
