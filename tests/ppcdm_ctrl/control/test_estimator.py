"""Swing estimator: accuracy against a finite-difference baseline, gating, missing data,
dt clamping, non-finite input, and agreement of the scalar filter with filterpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise

from ppcdm_ctrl.control.estimator import (
    EstimatorConfig,
    FiniteDifferenceRate,
    SwingEstimator,
    pendulum_transition,
    process_noise,
)

DT_S = 0.005  # 200 Hz
SIGMA_RAD = math.radians(0.1)
Q_RAD2_S3 = 1e-3
BACKENDS = ("scalar", "filterpy")


def pendulum(
    duration_s: float = 30.0,
    amp_rad: float = math.radians(3.0),
    length_m: float = 2.0,
    zeta: float = 0.02,
    phase_rad: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """Damped small-angle pendulum sampled at DT_S: (θ, θ̇) in rad, rad/s."""
    w0 = math.sqrt(9.81 / length_m)
    wd = w0 * math.sqrt(1.0 - zeta * zeta)
    s = zeta * w0
    t = np.arange(round(duration_s / DT_S)) * DT_S
    env = amp_rad * np.exp(-s * t)
    theta = env * np.sin(wd * t + phase_rad)
    rate = env * (wd * np.cos(wd * t + phase_rad) - s * np.sin(wd * t + phase_rad))
    return theta, rate


def run(est, zx, zy, dts=None) -> np.ndarray:
    """Step est over the samples; rows of (θx, θ̇x, θy, θ̇y)."""
    out = np.empty((len(zx), 4))
    for k in range(len(zx)):
        dt = DT_S if dts is None else dts[k]
        out[k] = est.step(dt, zx[k], zy[k])[:4]
    return out


def noisy(theta: np.ndarray, sigma: float, seed: int) -> list[float]:
    rng = np.random.default_rng(seed)
    return [float(v) for v in theta + rng.normal(0.0, sigma, theta.size)]


def make(backend: str = "scalar", **kw) -> SwingEstimator:
    return SwingEstimator(EstimatorConfig(SIGMA_RAD, Q_RAD2_S3, **kw), backend=backend)


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a)))


SETTLE = 200  # samples (1 s) left out of error statistics


def test_kalman_rate_beats_best_finite_difference() -> None:
    theta, rate = pendulum()
    zx, zy = noisy(theta, SIGMA_RAD, 1), noisy(-0.5 * theta, SIGMA_RAD, 2)
    kf = run(make(), zx, zy)
    kf_rms = rms(kf[SETTLE:, 1] - rate[SETTLE:])
    fd_rms = min(
        rms(run(FiniteDifferenceRate(fc), zx, zy)[SETTLE:, 1] - rate[SETTLE:])
        for fc in (0.5, 1.0, 2.0, 3.0, 5.0)
    )
    assert kf_rms < 0.8 * fd_rms
    # y axis too, whose swing is half as large
    assert rms(kf[SETTLE:, 3] + 0.5 * rate[SETTLE:]) < 0.8 * fd_rms


def test_first_sample_initialises_and_reset_sets_state() -> None:
    est = make()
    assert est.initialised == (False, False)
    v = est.step(DT_S, 0.02, None)
    assert est.initialised == (True, False)
    assert (v.theta_x_rad, v.rate_x_rad_s) == (0.02, 0.0)
    est.reset(0.01, -0.03, rate_x=0.1)
    assert est.initialised == (True, True)
    assert est.estimate[:4] == (0.01, 0.1, -0.03, 0.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_missing_samples_predict_only_and_count(backend: str) -> None:
    theta, rate = pendulum(duration_s=5.0)
    zx, zy = noisy(theta, SIGMA_RAD, 3), noisy(theta, SIGMA_RAD, 4)
    gap = range(400, 420)  # 0.1 s without θx samples
    zx_gap = [None if k in gap else z for k, z in enumerate(zx)]
    est = make(backend)
    est.reset(zx[0], zy[0])
    out = run(est, zx_gap, zy)
    assert est.missing == len(gap)
    assert est.rejected == 0
    # predict-only: the angle keeps moving at the estimated rate
    for k in gap:
        assert out[k, 0] == pytest.approx(out[k - 1, 0] + DT_S * out[k - 1, 1], abs=1e-15)
        assert out[k, 1] == out[k - 1, 1]
    # rate variance grows through the gap, and the estimate stays close to the truth
    assert abs(out[gap[-1], 0] - theta[gap[-1]]) < 5.0 * SIGMA_RAD
    assert abs(out[450, 1] - rate[450]) < 0.05
    assert est.step(DT_S, None, None) is est.estimate
    assert est.missing == len(gap) + 2


def test_missing_sample_grows_rate_variance() -> None:
    est = make()
    est.reset(0.0, 0.0)
    for _ in range(400):
        est.step(DT_S, 0.0, 0.0)
    before = est.estimate.rate_var_x_rad2_s2
    after = est.step(DT_S, None, 0.0).rate_var_x_rad2_s2
    assert after > before
    assert est.estimate.rate_var_y_rad2_s2 < before + 1e-18  # y still updated


@pytest.mark.parametrize("backend", BACKENDS)
def test_spike_is_rejected_and_barely_disturbs(backend: str) -> None:
    theta, rate = pendulum(duration_s=5.0)
    zx, zy = noisy(theta, SIGMA_RAD, 5), noisy(theta, SIGMA_RAD, 6)
    k_spike = 500
    spiked = list(zx)
    spiked[k_spike] += 20.0 * SIGMA_RAD
    dropped = list(zx)
    dropped[k_spike] = None

    est = make(backend)
    out = run(est, spiked, zy)
    assert est.rejected == 1
    assert est.missing == 0
    # a rejected sample is exactly a missing one
    ref = make(backend)
    np.testing.assert_array_equal(out, run(ref, dropped, zy))
    # so it costs one sample's worth: far below the filter's own rate error
    clean = run(make(backend), zx, zy)
    after = slice(k_spike, k_spike + 200)
    kf_err = rms(clean[SETTLE:, 1] - rate[SETTLE:])
    assert np.max(np.abs(out[after, 1] - clean[after, 1])) < 0.25 * kf_err
    assert np.max(np.abs(out[after, 0] - clean[after, 0])) < 0.1 * SIGMA_RAD
    # the finite-difference baseline takes the spike in full
    fd, fd_clean = FiniteDifferenceRate(2.0), FiniteDifferenceRate(2.0)
    fd_out, fd_ref = run(fd, spiked, zy), run(fd_clean, zx, zy)
    assert np.max(np.abs(fd_out[after, 1] - fd_ref[after, 1])) > 0.1


def test_real_jump_relocks_after_consecutive_rejects() -> None:
    est = make(relock_after_rejects=20)
    est.reset(0.0, 0.0)
    for _ in range(200):
        est.step(DT_S, 0.0, 0.0)
    for _ in range(19):
        est.step(DT_S, 0.1, 0.0)  # a real step change of 0.1 rad, far outside the gate
    assert est.rejected == 19 and est.relocks == 0
    v = est.step(DT_S, 0.1, 0.0)
    assert est.relocks == 1
    assert v.theta_x_rad == 0.1
    for _ in range(200):
        v = est.step(DT_S, 0.1, 0.0)
    assert est.rejected == 20
    assert v.theta_x_rad == pytest.approx(0.1, abs=SIGMA_RAD)


def test_relock_disabled_keeps_rejecting() -> None:
    est = make(relock_after_rejects=0)
    est.reset(0.0, 0.0)
    for _ in range(100):
        est.step(DT_S, 0.0, 0.0)
    for _ in range(100):
        est.step(DT_S, 0.1, 0.0)
    assert est.relocks == 0
    assert est.rejected == 100


@pytest.mark.parametrize("backend", BACKENDS)
def test_dt_clamped(backend: str) -> None:
    def fresh() -> SwingEstimator:
        est = make(backend, max_dt_s=0.05)
        est.reset(0.0, 0.0, rate_x=0.2, rate_y=-0.1)
        return est

    long_gap, at_max = fresh(), fresh()
    assert long_gap.step(1.0, None, None) == at_max.step(0.05, None, None)
    assert long_gap.estimate.theta_x_rad == pytest.approx(0.2 * 0.05)
    assert (long_gap.dt_clamped, at_max.dt_clamped) == (1, 0)

    zero, negative = fresh(), fresh()
    v0 = zero.step(0.0, 0.001, 0.001)
    vn = negative.step(-0.3, 0.001, 0.001)
    assert v0 == vn
    assert all(math.isfinite(x) for x in v0)
    assert zero.dt_clamped == negative.dt_clamped == 1


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_sample_is_missing(backend: str, bad: float) -> None:
    a, b = make(backend), make(backend)
    a.reset(0.01, 0.02, rate_x=0.1)
    b.reset(0.01, 0.02, rate_x=0.1)
    assert a.step(DT_S, bad, 0.02) == b.step(DT_S, None, 0.02)
    assert a.missing == 1
    assert all(math.isfinite(x) for x in a.estimate)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_dt_holds_state(backend: str, bad: float) -> None:
    est = make(backend)
    est.reset(0.01, 0.02, rate_x=0.1)
    before = est.estimate
    assert est.step(bad, 0.5, 0.5) == before
    assert (est.missing, est.dt_clamped, est.rejected) == (2, 1, 0)


def test_process_noise_matches_filterpy() -> None:
    for dt in (1e-4, DT_S, 0.05):
        q00, q01, q11 = process_noise(dt, 3e-3)
        expected = Q_continuous_white_noise(2, dt=dt, spectral_density=3e-3)
        np.testing.assert_allclose([[q00, q01], [q01, q11]], expected, rtol=1e-15)


def test_scalar_agrees_with_filterpy() -> None:
    """Jittered dt, missing and non-finite samples, spikes, clamps, a retune and a relock."""
    rng = np.random.default_rng(7)
    fast, ref = make("scalar"), make("filterpy")
    max_state = max_cov = 0.0
    for k in range(6000):
        dt = DT_S + float(rng.normal(0.0, 0.0005))
        if k % 997 == 0:
            dt = 0.2  # clamped
        if k == 1500:
            dt = math.nan
        zx: float | None = 0.05 * math.sin(0.01 * k) + float(rng.normal(0.0, SIGMA_RAD))
        zy: float | None = 0.03 * math.cos(0.013 * k) + float(rng.normal(0.0, SIGMA_RAD))
        if k % 37 == 0:
            zy = None
        if k % 101 == 0:
            zx = math.nan
        if k % 503 == 0:
            zx = 0.2  # spike
        if 4000 <= k < 4030:
            zy = 0.3  # a real jump: relock
        if k == 3000:
            for est in (fast, ref):
                est.set_noise(2.0 * SIGMA_RAD, 5e-3)
        va, vb = fast.step(dt, zx, zy), ref.step(dt, zx, zy)
        max_state = max(max_state, max(abs(a - b) for a, b in zip(va, vb, strict=True)))
        ca, cb = fast.covariance(), ref.covariance()
        for a, b in zip(ca[0] + ca[1], cb[0] + cb[1], strict=True):
            max_cov = max(max_cov, abs(a - b) / max(abs(b), 1e-300))
    assert max_state < 1e-12
    assert max_cov < 1e-9
    for name in ("rejected", "missing", "dt_clamped", "relocks"):
        assert getattr(fast, name) == getattr(ref, name), name
    assert fast.relocks >= 1 and fast.rejected > fast.relocks and fast.missing > 0


def test_set_noise_is_all_or_nothing() -> None:
    est = make()
    with pytest.raises(ValueError, match="sigma_meas_rad"):
        est.set_noise(-1.0, 1e-3)
    with pytest.raises(ValueError, match="q_accel"):
        est.set_noise(0.001, math.nan)
    assert est.config == EstimatorConfig(SIGMA_RAD, Q_RAD2_S3)
    est.set_noise(0.002, 2e-3)
    assert (est.config.sigma_meas_rad, est.config.q_accel_rad2_s3) == (0.002, 2e-3)
    with pytest.raises(ValueError, match="gate_sigma"):
        est.set_noise(0.003, 3e-3, gate_sigma=0.0)
    assert est.config.sigma_meas_rad == 0.002


def test_a_retuned_gate_rejects_what_the_old_one_let_through() -> None:
    """The gate is part of the tuning a reload applies (it was once silently kept)."""
    wide, narrow = make(), make()
    narrow.set_noise(SIGMA_RAD, Q_RAD2_S3, gate_sigma=0.5)
    assert narrow.config.gate_sigma == 0.5
    for est in (wide, narrow):
        for _ in range(50):
            est.step(0.005, 0.0, 0.0)
        est.step(0.005, 3 * SIGMA_RAD, 0.0)  # a 3-sigma sample: inside 5, outside 0.5
    assert wide.rejected == 0 and narrow.rejected >= 1


@pytest.mark.parametrize(
    "kwargs",
    [
        {"sigma_meas_rad": 0.0, "q_accel_rad2_s3": 1e-3},
        {"sigma_meas_rad": math.nan, "q_accel_rad2_s3": 1e-3},
        {"sigma_meas_rad": 1e-3, "q_accel_rad2_s3": -1.0},
        {"sigma_meas_rad": 1e-3, "q_accel_rad2_s3": 1e-3, "gate_sigma": 0.0},
        {"sigma_meas_rad": 1e-3, "q_accel_rad2_s3": 1e-3, "max_dt_s": math.inf},
        {"sigma_meas_rad": 1e-3, "q_accel_rad2_s3": 1e-3, "relock_after_rejects": -1},
    ],
)
def test_config_validation(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        EstimatorConfig(**kwargs)


def test_unknown_backend() -> None:
    with pytest.raises(ValueError, match="backend"):
        SwingEstimator(EstimatorConfig(SIGMA_RAD, Q_RAD2_S3), backend="numba")  # type: ignore[arg-type]


def test_finite_difference_constant_rate_and_gap() -> None:
    fd = FiniteDifferenceRate(5.0)
    fd.reset(0.0, 0.0)
    for k in range(1, 400):
        v = fd.step(DT_S, 0.1 * k * DT_S, -0.2 * k * DT_S)
    assert v.rate_x_rad_s == pytest.approx(0.1, rel=1e-9)
    assert v.rate_y_rad_s == pytest.approx(-0.2, rel=1e-9)
    assert math.isnan(v.rate_var_x_rad2_s2)
    # a 3-sample gap: hold, then one difference over the whole gap keeps the rate
    for _ in range(3):
        fd.step(DT_S, None, math.nan)
    v = fd.step(DT_S, 0.1 * 403 * DT_S, -0.2 * 403 * DT_S)
    assert v.rate_x_rad_s == pytest.approx(0.1, rel=1e-9)
    assert fd.missing == 6
    assert fd.step(math.nan, 0.0, 0.0) == v


# --- the deck-driven pendulum model (estimator.model: deck_pendulum) ----------------------------


def test_pendulum_transition_is_exact_for_a_free_swing() -> None:
    """θ'' = -w2 θ + b with constant b: the transition reproduces the closed-form solution."""
    w2, b, dt = 4.9, 0.3, 0.05
    f00, f01, f10, g0, g1 = pendulum_transition(dt, w2)
    w = math.sqrt(w2)
    th0, rate0 = 0.05, -0.1
    # θ(t) = b/w2 + (θ0 - b/w2) cos wt + rate0/w sin wt
    c, s = math.cos(w * dt), math.sin(w * dt)
    th = b / w2 + (th0 - b / w2) * c + rate0 / w * s
    rate = -(th0 - b / w2) * w * s + rate0 * c
    assert f00 * th0 + f01 * rate0 + g0 * b == pytest.approx(th, abs=1e-14)
    assert f10 * th0 + f00 * rate0 + g1 * b == pytest.approx(rate, abs=1e-14)
    # w2 -> 0: constant velocity plus the constant acceleration b
    assert pendulum_transition(dt, 0.0) == (1.0, dt, 0.0, 0.5 * dt * dt, dt)


def test_zero_drive_is_the_constant_velocity_model() -> None:
    theta, _ = pendulum(duration_s=5.0)
    zx, zy = noisy(theta, SIGMA_RAD, 3), noisy(-theta, SIGMA_RAD, 4)
    a, b = make(), make()
    for x, y in zip(zx, zy, strict=True):
        b.set_drive((0.0, 0.0, 0.0, 0.0))
        va, vb = a.step(DT_S, x, y), b.step(DT_S, x, y)
        assert va[:4] == pytest.approx(vb[:4], abs=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_driven_pendulum_beats_constant_velocity_on_a_known_swing(backend: str) -> None:
    """With the pendulum's own w2 as the drive, the rate error is far below the constant-velocity
    model's at the same q (the model, not the noise tuning, carries the prediction)."""
    length = 2.0
    theta, rate = pendulum(length_m=length, zeta=0.0)
    zx, zy = noisy(theta, SIGMA_RAD, 5), noisy(0.5 * theta, SIGMA_RAD, 6)
    w2 = 9.81 / length
    cv, dp = make(backend), make(backend)
    dp.set_drive((w2, 0.0, w2, 0.0))
    e_cv, e_dp = [], []
    for k, (x, y) in enumerate(zip(zx, zy, strict=True)):
        e_cv.append(cv.step(DT_S, x, y).rate_x_rad_s - rate[k])
        e_dp.append(dp.step(DT_S, x, y).rate_x_rad_s - rate[k])
    cv_rms, dp_rms = rms(np.array(e_cv[SETTLE:])), rms(np.array(e_dp[SETTLE:]))
    assert dp_rms < 0.6 * cv_rms


def test_driven_scalar_agrees_with_filterpy() -> None:
    theta, _ = pendulum(duration_s=5.0)
    zx, zy = noisy(theta, SIGMA_RAD, 7), noisy(-theta, SIGMA_RAD, 8)
    a, b = make("scalar"), make("filterpy")
    for k, (x, y) in enumerate(zip(zx, zy, strict=True)):
        drive = (4.0 + 0.001 * k, 0.2 * math.sin(0.01 * k), 5.0, -0.1)
        z = None if k % 7 == 3 else x  # some missing samples: predict only
        a.set_drive(drive)
        b.set_drive(drive)
        va, vb = a.step(DT_S, z, y), b.step(DT_S, z, y)
        assert va == pytest.approx(vb, abs=1e-12)
    for pa, pb in zip(a.covariance(), b.covariance(), strict=True):
        assert pa == pytest.approx(pb, abs=1e-12)


# --- the disturbance state (estimator.pendulum_disturbance_q_deg2_s5) ---------------------------
Q_D = 50.0  # rad²/s⁵


def _reference_step(x, p, dt, q, q_d, w2, b, z, r):
    """numpy F P F' + Q and the Joseph update of the 3-state model, written out as matrices."""
    f00, f01, f10, g0, g1 = pendulum_transition(dt, w2)
    f = np.array([[f00, f01, g0], [f10, f00, g1], [0.0, 0.0, 1.0]])
    q00, q01, q11 = process_noise(dt, q)
    qm = np.array([[q00, q01, 0.0], [q01, q11, 0.0], [0.0, 0.0, q_d * dt]])
    x = f @ x + np.array([g0, g1, 0.0]) * b
    p = f @ p @ f.T + qm
    if z is not None:
        h = np.array([[1.0, 0.0, 0.0]])
        k = p @ h.T / (p[0, 0] + r)
        x = x + k[:, 0] * (z - x[0])
        ikh = np.eye(3) - k @ h
        p = ikh @ p @ ikh.T + r * (k @ k.T)
    return x, p


def test_disturbance_filter_agrees_with_the_matrix_equations() -> None:
    theta, _ = pendulum(duration_s=3.0)
    zx = noisy(theta, SIGMA_RAD, 11)
    est = make(disturbance_q_rad2_s5=Q_D, gate_sigma=math.inf)
    r = SIGMA_RAD * SIGMA_RAD
    est.step(DT_S, zx[0], zx[0])  # initialises both axes at the sample
    x = np.array([zx[0], 0.0, 0.0])
    p = np.diag([r, 0.25, Q_D * 0.05])
    for k in range(1, len(zx)):
        w2, b = 4.0 + 0.001 * k, 0.2 * math.sin(0.01 * k)
        z = None if k % 5 == 2 else zx[k]
        est.set_drive((w2, b, w2, b))
        v = est.step(DT_S, z, z)
        x, p = _reference_step(x, p, DT_S, Q_RAD2_S3, Q_D, w2, b, z, r)
        assert (v.theta_x_rad, v.rate_x_rad_s) == pytest.approx((x[0], x[1]), abs=1e-12)
        assert est.disturbance[0] == pytest.approx(x[2], rel=1e-9, abs=1e-12)
    p00, p01, p11 = est.covariance()[0]
    assert (p00, p01, p11) == pytest.approx((p[0, 0], p[0, 1], p[1, 1]), rel=1e-9)


def test_disturbance_state_follows_an_unmodelled_acceleration() -> None:
    """A pendulum the drive knows, pushed by a constant 2 rad/s² it does not: the 2-state
    filter's rate lags the push; the disturbance state estimates it and the rate error drops."""
    w2, a, n = 9.81, 2.0, 400  # 2 s; push from 0.5 s on
    push_from = 100
    th, rate = 0.0, 0.0
    truth = []
    for k in range(n):
        acc = -w2 * th + (a if k >= push_from else 0.0)
        f00, f01, f10, g0, g1 = pendulum_transition(DT_S, w2)
        b = a if k >= push_from else 0.0
        th, rate = f00 * th + f01 * rate + g0 * b, f10 * th + f00 * rate + g1 * b
        truth.append((th, rate, acc))
    z = noisy(np.array([t[0] for t in truth]), SIGMA_RAD, 12)
    plain, dist = make(), make(disturbance_q_rad2_s5=Q_D)
    errs: dict[str, list[float]] = {"plain": [], "dist": []}
    a_late = []  # the disturbance estimate over the last second
    for k in range(n):
        for name, est in (("plain", plain), ("dist", dist)):
            est.set_drive((w2, 0.0, w2, 0.0))
            v = est.step(DT_S, z[k], z[k])
            if k >= push_from:
                errs[name].append(v.rate_x_rad_s - truth[k][1])
        if k >= n - 200:
            a_late.append(dist.disturbance[0])
    assert rms(np.array(errs["dist"])) < 0.5 * rms(np.array(errs["plain"]))
    assert float(np.mean(a_late)) == pytest.approx(a, rel=0.2)
    assert plain.disturbance == (0.0, 0.0)


def test_set_noise_turns_the_disturbance_state_on_and_off_keeping_the_estimate() -> None:
    theta, _ = pendulum(duration_s=1.0)
    est = make()
    run(est, noisy(theta, SIGMA_RAD, 13), noisy(theta, SIGMA_RAD, 14))
    before, cov = est.estimate, est.covariance()
    est.set_noise(SIGMA_RAD, Q_RAD2_S3, disturbance_q=Q_D)
    assert est.config.disturbance_q_rad2_s5 == Q_D
    assert est.estimate == before and est.covariance() == cov
    est.step(DT_S, None, None)
    est.set_noise(SIGMA_RAD, Q_RAD2_S3, disturbance_q=2.0 * Q_D)
    assert est.config.disturbance_q_rad2_s5 == 2.0 * Q_D
    mid = est.estimate
    est.set_noise(SIGMA_RAD, Q_RAD2_S3, disturbance_q=0.0)
    assert est.estimate == mid and est.disturbance == (0.0, 0.0)
    with pytest.raises(ValueError, match="disturbance_q_rad2_s5"):
        est.set_noise(SIGMA_RAD, Q_RAD2_S3, disturbance_q=-1.0)
    assert est.config.disturbance_q_rad2_s5 == 0.0


def test_disturbance_state_needs_the_scalar_backend_and_a_valid_q() -> None:
    with pytest.raises(ValueError, match="scalar"):
        make("filterpy", disturbance_q_rad2_s5=Q_D)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="disturbance_q_rad2_s5"):
            make(disturbance_q_rad2_s5=bad)
