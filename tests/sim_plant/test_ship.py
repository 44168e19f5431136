"""Ship motion generators: exactness against ODE integration, derivatives, free decay."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ppcdm_ctrl.model.config_loader import ConfigError, load_model
from sim_plant import waves
from sim_plant.scenario import Scenario, WaveShipSpec
from sim_plant.ship import (
    RegularCompoundMotion,
    ShipAngles,
    StillShip,
    WaveDrivenShip,
    damped_free_response,
    roll_parameters,
)
from sim_plant.ship_factory import build_ship

MU = 0.1202
T_ROLL = 12.5


def _fd_check(fn, t: np.ndarray, h: float = 1e-4) -> tuple[float, float]:
    """Max errors of (rate, acc) of each ShipAngles channel against central differences."""
    a, ap, am = fn(t), fn(t + h), fn(t - h)
    err_rate = err_acc = 0.0
    for x, xd, xdd in (("roll", "roll_rate", "roll_acc"), ("pitch", "pitch_rate", "pitch_acc")):
        fd1 = (getattr(ap, x) - getattr(am, x)) / (2 * h)
        fd2 = (getattr(ap, xd) - getattr(am, xd)) / (2 * h)
        fdd = (getattr(ap, x) - 2 * getattr(a, x) + getattr(am, x)) / h**2
        err_rate = max(err_rate, float(np.max(np.abs(fd1 - getattr(a, xd)))))
        err_acc = max(err_acc, float(np.max(np.abs(fd2 - getattr(a, xdd)))))
        err_acc = max(err_acc, float(np.max(np.abs(fdd - getattr(a, xdd)))) / 100.0)
    return err_rate, err_acc


def test_roll_parameters() -> None:
    p = roll_parameters()
    assert p.dh_nm_per_rad == pytest.approx(9.5648e7, rel=1e-4)
    assert p.inertia_kgm2 == pytest.approx(3.7856e8, rel=1e-4)
    assert p.n_mu_nms == pytest.approx(2.2872e7, rel=1e-4)
    dh, inertia, n_mu = p
    omega_n = 2 * math.pi / T_ROLL
    assert math.sqrt(dh / inertia) == pytest.approx(omega_n, rel=1e-12)
    assert 2 * n_mu / inertia == pytest.approx(2 * MU * omega_n, rel=1e-12)


def test_still_ship() -> None:
    a = StillShip().angles(np.linspace(0, 10, 7))
    for v in vars(a).values():
        assert v.shape == (7,) and not np.any(v)


# ---- regular compound motion (§2a) ----


def test_regular_compound_values() -> None:
    amp = math.radians(5)
    m = RegularCompoundMotion(amp, 5.0)
    t = np.linspace(0.0, 20.0, 401)
    a = m.angles(t)
    assert np.allclose(a.roll, amp * np.sin(2 * np.pi * t / 5.0), atol=1e-15)
    assert np.array_equal(a.roll, a.pitch)  # in phase by default
    assert a.roll_rate[0] == pytest.approx(amp * 2 * math.pi / 5.0)  # literal start: velocity jump
    roll_only = RegularCompoundMotion(amp, 5.0, pitch_scale=0.0).angles(t)
    assert not np.any(roll_only.pitch) and np.array_equal(roll_only.roll, a.roll)
    shifted = RegularCompoundMotion(amp, 5.0, pitch_phase_rad=math.pi / 2).angles(t)
    assert np.allclose(shifted.pitch, amp * np.cos(2 * np.pi * t / 5.0), atol=1e-15)


@pytest.mark.parametrize("ramp", [0.0, 7.0])
def test_regular_compound_derivatives(ramp: float) -> None:
    m = RegularCompoundMotion(math.radians(10), 5.0, pitch_phase_rad=0.7, ramp_s=ramp)
    t = np.linspace(0.013, 30.0, 900)
    t = t[np.abs(t - ramp) > 1e-3]  # w'' jumps at Tr
    err_rate, err_acc = _fd_check(m.angles, t)
    assert err_rate < 1e-7 and err_acc < 1e-6


def test_ramp_is_c1_and_starts_at_rest() -> None:
    tr = 7.0
    m = RegularCompoundMotion(math.radians(10), 5.0, pitch_phase_rad=0.7, ramp_s=tr)
    a0 = m.angles(np.array([0.0]))
    assert a0.roll[0] == 0.0 and a0.roll_rate[0] == 0.0 and a0.pitch_rate[0] == 0.0
    eps = 1e-9
    left, right = m.angles(np.array([tr - eps])), m.angles(np.array([tr + eps]))
    for key in ("roll", "roll_rate", "pitch", "pitch_rate"):
        assert getattr(left, key)[0] == pytest.approx(getattr(right, key)[0], abs=1e-8)
    full = RegularCompoundMotion(math.radians(10), 5.0, pitch_phase_rad=0.7)
    late = np.linspace(tr, 40.0, 50)
    assert np.allclose(m.angles(late).roll, full.angles(late).roll, atol=1e-15)
    with pytest.raises(ValueError):
        RegularCompoundMotion(0.1, 0.0)


# ---- roll free decay ----


def test_free_decay_period_and_log_decrement() -> None:
    omega_n = 2 * math.pi / T_ROLL
    t = np.linspace(0.0, 100.0, 200_001)
    x, xd, xdd = damped_free_response(t, omega_n, MU, 0.1, 0.0)
    assert x[0] == pytest.approx(0.1) and xd[0] == pytest.approx(0.0, abs=1e-15)
    # satisfies the homogeneous equation
    assert np.max(np.abs(xdd + 2 * MU * omega_n * xd + omega_n**2 * x)) < 1e-14
    # damped period from downward zero crossings (linear interpolation)
    i = np.nonzero((x[:-1] > 0) & (x[1:] <= 0))[0]
    tz = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    period = float(np.mean(np.diff(tz)))
    assert period == pytest.approx(T_ROLL / math.sqrt(1 - MU**2), rel=5e-3)
    # logarithmic decrement of successive maxima (the maxima are where ẋ changes sign)
    j = np.nonzero((xd[:-1] > 0) & (xd[1:] <= 0))[0]
    peaks = x[j]
    log_dec = np.log(peaks[:-1] / peaks[1:])
    assert np.allclose(log_dec, 2 * math.pi * MU / math.sqrt(1 - MU**2), rtol=1e-3)


def test_regular_wave_transient_has_damped_roll_period() -> None:
    """φ − steady state of a single-wave ship is the free decay with period T/√(1−μ²)."""
    omega, psi = 1.1, 0.01
    ship = WaveDrivenShip.regular_wave(psi, omega, roll_phase_rad=0.4)
    t = np.linspace(0.0, 60.0, 60_001)
    wn = 2 * math.pi / T_ROLL
    h = wn**2 / (wn**2 - omega**2 + 2j * MU * wn * omega)
    steady = (h * psi * np.exp(1j * (omega * t + 0.4))).real
    x = ship.angles(t).roll - steady
    i = np.nonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)[0]
    tz = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    half = float(np.mean(np.diff(tz)))
    assert 2 * half == pytest.approx(T_ROLL / math.sqrt(1 - MU**2), rel=5e-3)


def test_free_decay_rejects_overdamping() -> None:
    with pytest.raises(ValueError):
        damped_free_response(np.zeros(2), 1.0, 1.0, 0.0, 0.0)


# ---- wave-driven ship (§2b) ----


@pytest.fixture(scope="module")
def ss2() -> WaveDrivenShip:
    return WaveDrivenShip.from_table(2, seed=1)


def _integrate(omega_n, zeta, omega, amp, phases, t_eval):
    def rhs(t, y):
        psi = float(np.sum(amp * np.cos(omega * t + phases)))
        return [y[1], omega_n**2 * (psi - y[0]) - 2 * zeta * omega_n * y[1]]

    sol = solve_ivp(
        rhs,
        (0.0, t_eval[-1]),
        [0.0, 0.0],
        method="DOP853",
        t_eval=t_eval,
        rtol=1e-10,
        atol=1e-13,
    )
    assert sol.success
    return sol.y


def test_from_table_matches_from_sea_state(ss2: WaveDrivenShip) -> None:
    w_min, w_max, dw, h = waves.SEA_STATES[2]
    other = WaveDrivenShip.from_sea_state(h, w_min, w_max, dw, seed=1)
    assert ss2.omega.size == 27
    assert np.array_equal(ss2.slope_amplitudes, other.slope_amplitudes)
    assert np.array_equal(ss2.roll_phases, waves.random_phases(27, 1)[0])
    assert np.array_equal(ss2.pitch_phases, waves.random_phases(27, 1)[1])


def test_wave_driven_roll_and_pitch_match_solve_ivp(ss2: WaveDrivenShip) -> None:
    t = np.linspace(0.0, 120.0, 1201)
    a = ss2.angles(t)
    wr = 2 * math.pi / T_ROLL
    y = _integrate(wr, MU, ss2.omega, ss2.slope_amplitudes, ss2.roll_phases, t)
    assert np.max(np.abs(a.roll - y[0])) < 1e-6
    assert np.max(np.abs(a.roll_rate - y[1])) < 1e-6
    kappa = waves.pitch_factor(ss2.omega, 109.0)
    wp = 2 * math.pi / 6.0
    y = _integrate(wp, 0.25, ss2.omega, kappa * ss2.slope_amplitudes, ss2.pitch_phases, t)
    assert np.max(np.abs(a.pitch - y[0])) < 1e-6
    assert np.max(np.abs(a.pitch_rate - y[1])) < 1e-6
    # the motion is not trivially small: a few degrees of roll
    assert 0.5 < math.degrees(np.max(np.abs(a.roll))) < 20.0


def test_wave_driven_satisfies_odes(ss2: WaveDrivenShip) -> None:
    t = np.linspace(0.0, 120.0, 2001)
    a = ss2.angles(t)
    psi_r, psi_p = ss2.wave_slopes(t)
    wr, wp = 2 * math.pi / T_ROLL, 2 * math.pi / 6.0
    res_r = a.roll_acc + 2 * MU * wr * a.roll_rate + wr**2 * (a.roll - psi_r)
    res_p = a.pitch_acc + 2 * 0.25 * wp * a.pitch_rate + wp**2 * (a.pitch - psi_p)
    assert np.max(np.abs(res_r)) < 1e-12 and np.max(np.abs(res_p)) < 1e-12


def test_wave_driven_derivatives_and_rest_start(ss2: WaveDrivenShip) -> None:
    err_rate, err_acc = _fd_check(ss2.angles, np.linspace(0.5, 120.0, 500))
    assert err_rate < 1e-8 and err_acc < 1e-7
    a0 = ss2.angles(np.array([0.0]))
    for key in ("roll", "roll_rate", "pitch", "pitch_rate"):
        assert abs(getattr(a0, key)[0]) < 1e-15
    # excitation already present: nonzero acceleration at t = 0
    assert a0.roll_acc[0] != 0.0


def test_scalar_and_shaped_time(ss2: WaveDrivenShip) -> None:
    t = np.array([[1.0, 2.0], [3.0, 4.0]])
    a = ss2.angles(t)
    assert isinstance(a, ShipAngles) and a.roll.shape == (2, 2)
    s = ss2.angles(3.0)
    assert s.roll.shape == ()
    assert float(s.roll) == pytest.approx(a.roll[1, 0], rel=1e-13)
    assert float(s.pitch_acc) == pytest.approx(a.pitch_acc[1, 0], rel=1e-13)


def test_seeds() -> None:
    t = np.linspace(0.0, 60.0, 301)
    a1 = WaveDrivenShip.from_table(1, seed=7).angles(t)
    a2 = WaveDrivenShip.from_table(1, seed=7).angles(t)
    b = WaveDrivenShip.from_table(1, seed=8).angles(t)
    assert np.array_equal(a1.roll, a2.roll) and np.array_equal(a1.pitch, a2.pitch)
    assert not np.allclose(a1.roll, b.roll) and not np.allclose(a1.pitch, b.pitch)


def test_pitch_model_roll_uses_roll_equation() -> None:
    w_min, w_max, dw, h = waves.SEA_STATES[3]
    omega = waves.frequency_grid(w_min, w_max, dw)
    psi = waves.slope_amplitudes(omega, h, dw)
    roll_ph, _ = waves.random_phases(omega.size, 1)
    ship = WaveDrivenShip(omega, psi, roll_ph, roll_ph, pitch_model="roll")
    a = ship.angles(np.linspace(0.0, 50.0, 101))
    assert np.allclose(a.pitch, a.roll, atol=1e-15, rtol=0)
    assert np.allclose(a.pitch_acc, a.roll_acc, atol=1e-15, rtol=0)
    with pytest.raises(ValueError):
        WaveDrivenShip(omega, psi, roll_ph, roll_ph, pitch_model="heave")  # type: ignore[arg-type]


def test_regular_wave_steady_state_amplitude() -> None:
    """After the transient dies out, roll amplitude is |H(ω)| ψ (resonance check at ω_φ)."""
    wn = 2 * math.pi / T_ROLL
    ship = WaveDrivenShip.regular_wave(0.01, wn)
    t = np.linspace(200.0, 200.0 + T_ROLL, 2001)
    amp = np.max(np.abs(ship.angles(t).roll))
    assert amp == pytest.approx(0.01 / (2 * MU), rel=1e-3)
    pitch_amp = np.max(np.abs(ship.angles(t).pitch))
    wp = 2 * math.pi / 6.0
    h = wp**2 / abs(wp**2 - wn**2 + 2j * 0.25 * wp * wn)
    kappa = float(waves.pitch_factor(wn, 109.0))
    assert pitch_amp == pytest.approx(h * kappa * 0.01, rel=1e-3)


@pytest.mark.parametrize(
    "motion",
    [
        StillShip(),
        RegularCompoundMotion(math.radians(5), 5.0),
        RegularCompoundMotion(math.radians(10), 5.0, pitch_phase_rad=0.3, ramp_s=4.0),
        WaveDrivenShip.from_table(1, seed=3),
        WaveDrivenShip.from_table(2, seed=1, pitch_model="roll"),
        WaveDrivenShip.from_table(2, seed=4, start="steady"),
    ],
)
def test_angles_at_equals_angles(motion) -> None:
    t = np.array([-1.0, 0.0, 0.7, 3.999, 4.0, 4.001, 17.3, 119.9])
    a = motion.angles(t)
    cols = np.stack([a.roll, a.roll_rate, a.roll_acc, a.pitch, a.pitch_rate, a.pitch_acc], axis=-1)
    for k, tk in enumerate(t):
        fast = motion.angles_at(float(tk))
        assert all(isinstance(v, float) for v in fast)
        assert np.allclose(fast, cols[k], rtol=1e-12, atol=1e-15)


def test_default_wave_spec_is_the_one_parameter_sea_bit_for_bit() -> None:
    """Without peak_period_s nothing changes: Table 1 grid, ITTC one-parameter amplitudes."""
    spec = WaveShipSpec(sea_state=2)
    assert spec.peak_period_s is None
    ship = build_ship(spec, seed=1)
    w_min, w_max, dw, h = waves.SEA_STATES[2]
    omega = waves.frequency_grid(w_min, w_max, dw)
    psi = omega**2 / waves.G_STD * np.sqrt(2.0 * waves.ittc_spectrum(omega, h) * dw)
    assert np.array_equal(ship.omega, omega)
    assert np.array_equal(ship.slope_amplitudes, psi)
    ref = WaveDrivenShip(omega, psi, *waves.random_phases(omega.size, 1))
    t = np.linspace(0.0, 120.0, 241)
    a, b = ship.angles(t), ref.angles(t)
    assert np.array_equal(a.roll, b.roll) and np.array_equal(a.pitch_acc, b.pitch_acc)


def test_peak_period_spec_builds_two_parameter_ship() -> None:
    spec = WaveShipSpec(sea_state=2, significant_height_m=3.0, peak_period_s=9.0)
    ship = build_ship(spec, seed=4)
    lo, hi, dw = waves.sea_state_grid(2, 9.0)
    omega = waves.frequency_grid(lo, hi, dw)
    assert np.array_equal(ship.omega, omega)
    xi = np.sqrt(2.0 * waves.two_parameter_spectrum(omega, 3.0, 9.0) * dw)
    assert np.allclose(ship.slope_amplitudes, omega**2 / waves.G_STD * xi, rtol=1e-15)
    assert np.array_equal(ship.roll_phases, waves.random_phases(omega.size, 4)[0])
    direct = WaveDrivenShip.from_table(2, seed=4, h_sig=3.0, peak_period_s=9.0)
    assert np.array_equal(direct.slope_amplitudes, ship.slope_amplitudes)
    # Hs defaults to the sea state's h; the variance of the components is then h²/16.
    dflt = WaveDrivenShip.from_table(2, seed=1, peak_period_s=9.0)
    m0 = float(np.sum((dflt.slope_amplitudes * waves.G_STD / dflt.omega**2) ** 2) / 2.0)
    assert m0 == pytest.approx(3.75**2 / 16.0, rel=0.01)


def test_peak_period_ship_is_exact_and_scales_with_hs() -> None:
    ship = WaveDrivenShip.from_table(1, seed=2, h_sig=2.0, peak_period_s=12.0)
    err_rate, err_acc = _fd_check(ship.angles, np.linspace(0.5, 60.0, 50))
    assert err_rate < 1e-6 and err_acc < 1e-5
    t = np.linspace(0.0, 60.0, 121)
    twice = WaveDrivenShip.from_table(1, seed=2, h_sig=4.0, peak_period_s=12.0).angles(t)
    assert np.allclose(twice.roll, 2.0 * ship.angles(t).roll, rtol=1e-12, atol=1e-15)
    # A sea peaked near the roll period (12.5 s) rolls the ship more than a short one.
    short = WaveDrivenShip.from_table(1, seed=2, h_sig=2.0, peak_period_s=5.0)
    t = np.linspace(0.0, 600.0, 6001)
    assert np.std(ship.angles(t).roll) > 2.0 * np.std(short.angles(t).roll)


def test_peak_period_from_yaml_dict_and_validation() -> None:
    data = {
        "name": "ws",
        "duration_s": 120.0,
        "ship": {"model": "waves", "sea_state": 2, "significant_height_m": 2.0, "peak_period_s": 9},
    }
    sc = load_model(Scenario, "ws.yaml", data)
    assert isinstance(sc.ship, WaveShipSpec) and sc.ship.peak_period_s == 9.0
    dumped = sc.model_dump()
    dumped["ship"]["peak_period_s"] = 11.0
    assert load_model(Scenario, "ws.yaml", dumped).ship.peak_period_s == 11.0
    for bad in (1.5, 31.0, "9"):
        data["ship"]["peak_period_s"] = bad
        with pytest.raises(ConfigError, match="peak_period_s"):
            load_model(Scenario, "ws.yaml", data)
    with pytest.raises(ConfigError, match="peak_period_s"):
        load_model(
            Scenario, "ws.yaml", {"name": "r", "ship": {"model": "regular", "peak_period_s": 9.0}}
        )


# --- start: rest (docs/model.md, ship motion) or on the steady-state motion ------------------
def test_steady_start_is_the_rest_start_without_its_free_response() -> None:
    """The two starts differ by the damped free response only: by e^{-μω_φ t} in roll, so
    they agree once it has died out, and not at the start."""
    rest = WaveDrivenShip.from_table(2, seed=1)
    steady = WaveDrivenShip.from_table(2, seed=1, start="steady")
    assert rest.start == "rest" and steady.start == "steady"
    early, late = np.linspace(0.0, 5.0, 51), np.linspace(300.0, 320.0, 201)
    assert np.max(np.abs(steady.angles(early).roll - rest.angles(early).roll)) > 1e-3
    decay = math.exp(-MU * 2 * math.pi / T_ROLL * 300.0)
    assert np.max(np.abs(steady.angles(late).roll - rest.angles(late).roll)) < 10 * decay
    # at t = 0 the steady ship is already moving: neither upright nor still
    a0 = steady.angles(np.array([0.0]))
    assert abs(a0.roll[0]) > 1e-4 and abs(a0.roll_rate[0]) > 1e-4


def test_steady_start_satisfies_the_odes_and_has_no_transient() -> None:
    """Same equations of motion; a regular wave at resonance has its steady amplitude
    |H| ψ = ψ/(2μ) from the first period on (from rest it builds up over ~17 s)."""
    wn = 2 * math.pi / T_ROLL
    steady = WaveDrivenShip.regular_wave(0.01, wn, start="steady")
    t = np.linspace(0.0, T_ROLL, 2001)
    a = steady.angles(t)
    psi_r, _ = steady.wave_slopes(t)
    res = a.roll_acc + 2 * MU * wn * a.roll_rate + wn**2 * (a.roll - psi_r)
    assert np.max(np.abs(res)) < 1e-12
    assert np.max(np.abs(a.roll)) == pytest.approx(0.01 / (2 * MU), rel=1e-3)
    rest = WaveDrivenShip.regular_wave(0.01, wn)
    assert np.max(np.abs(rest.angles(t).roll)) < 0.6 * np.max(np.abs(a.roll))


@pytest.mark.parametrize("model", ["waves", "regular-waves"])
def test_ship_start_from_a_scenario_and_its_validation(model: str) -> None:
    data = {"name": "s", "ship": {"model": model, "start": "steady"}}
    ship = build_ship(load_model(Scenario, "s.yaml", data).ship, seed=1)
    assert ship.start == "steady"
    del data["ship"]["start"]
    assert build_ship(load_model(Scenario, "s.yaml", data).ship, seed=1).start == "rest"
    data["ship"]["start"] = "running"
    with pytest.raises(ConfigError, match="start"):
        load_model(Scenario, "s.yaml", data)
    with pytest.raises(ValueError, match="start must be"):
        WaveDrivenShip.regular_wave(0.01, 0.5, start="running")


@pytest.mark.parametrize("model", ["regular", "still"])
def test_ship_start_is_refused_for_a_ship_without_waves(model: str) -> None:
    """A valid value, so the refusal is the key's: these ships have no start to choose."""
    with pytest.raises(ConfigError, match="start"):
        load_model(Scenario, "r.yaml", {"name": "r", "ship": {"model": model, "start": "steady"}})
