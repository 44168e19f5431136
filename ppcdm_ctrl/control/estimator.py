"""Swing estimator: payload swing angle and rate per axis from noisy angle samples.

Model, per axis (θx and θy are independent): state [angle, rate], constant velocity with
white-noise acceleration of continuous spectral density q (rad²/s³), measurement of the angle
with variance r = sigma_meas² (rad²). For a step dt:

    F = [[1, dt], [0, 1]]      Q = q * [[dt³/3, dt²/2], [dt²/2, dt]]      H = [1, 0]

Q is filterpy's ``Q_continuous_white_noise(2, dt, q)`` (the form whose units match a spectral
density; ``Q_discrete_white_noise`` takes a variance in rad²/s⁴ instead).

Two interchangeable per-axis filters sit behind one shell:

* ``"scalar"`` (default): the same equations on Python floats. Measured side by side
  (``benchmarks/bench_estimator.py``, both axes, median): 4.6 µs against filterpy's 83 µs
  (p99 9 vs 175 µs). filterpy would take a sixth of the tick's 0.5 ms median budget, so the
  tick uses this one.
* ``"filterpy"``: filterpy's ``KalmanFilter``, kept as the reference; the tests check that the
  two agree to 1e-12.

With the deck-driven model (``controller.estimator.model: deck_pendulum``) the caller gives
each step a drive per axis, ``(w2, b)`` (``set_drive``): the linearised pendulum
θ'' = -w2 θ + b, with w2 = T_lift / (m H) and b the known angular acceleration (the measured
cable forces and the deck's motion, ``swing_drive.py``). It is discretised exactly for a
constant drive over dt (c = cos ω dt, s = sin ω dt, ω = √w2):

    F = [[c, s/ω], [-ω s, c]]      x' = F x + [(1 - c)/ω², s/ω] b

with the same white-noise-acceleration Q. A zero drive is the constant-velocity model (to
1e-12); no drive (None) runs the constant-velocity code itself.

**Disturbance state** (``disturbance_q_rad2_s5`` > 0, scalar backend only): a third state per
axis, an angular acceleration a the drive does not know (a push on the payload, a model error),
a random walk of spectral density q_d (rad²/s⁵), added to the drive: θ'' = -w2 θ + b + a. The
deck-driven model alone trusts its drive; when the cables pull against a push it predicts the
payload turning back while it is not, so it follows the push late (docs/control.md). With no
drive the same third state makes the prediction constant-acceleration. 0 (the default) keeps
the 2-state filter.

The shell validates and clamps ``dt``, treats ``None`` or non-finite samples as missing (predict
only), gates each sample on its normalised innovation and counts what it did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal, NamedTuple, Protocol

import numpy as np

__all__ = [
    "EstimateView",
    "EstimatorConfig",
    "FiniteDifferenceRate",
    "SwingEstimator",
    "pendulum_transition",
    "process_noise",
]

Backend = Literal["scalar", "filterpy"]

_MIN_DT_S = 1e-6  # lower clamp of dt: a zero or negative step still advances a little
_RATE0_STD_RAD_S = 0.5  # initial rate standard deviation after an initialisation at a sample
# the disturbance state's initial variance: what its random walk gains over this time
_DIST0_TIME_S = 0.05


@dataclass(frozen=True)
class EstimatorConfig:
    """Estimator tuning; validated on construction.

    :param sigma_meas_rad: standard deviation of one angle sample (rad), > 0.
    :param q_accel_rad2_s3: spectral density of the white-noise angular acceleration
        (rad²/s³), > 0. Larger follows faster swings, smaller smooths more.
    :param gate_sigma: a sample whose |innovation| exceeds gate_sigma·sqrt(S) is rejected.
    :param max_dt_s: upper clamp of dt (s); a longer gap is predicted over max_dt_s only.
    :param relock_after_rejects: after this many consecutive rejected samples on one axis, the
        axis re-initialises its angle at the next sample (so a real jump cannot lock the gate
        shut forever); 0 disables. Counted in ``SwingEstimator.relocks``.
    :param disturbance_q_rad2_s5: spectral density of the disturbance state's random walk
        (rad²/s⁵, module docstring); 0: no disturbance state.
    :raises ValueError: on a non-finite or out-of-range value.
    """

    sigma_meas_rad: float
    q_accel_rad2_s3: float
    gate_sigma: float = 5.0
    max_dt_s: float = 0.05
    relock_after_rejects: int = 20
    disturbance_q_rad2_s5: float = 0.0

    def __post_init__(self) -> None:
        _check_noise(self.sigma_meas_rad, self.q_accel_rad2_s3)
        _check_disturbance(self.disturbance_q_rad2_s5)
        if not (self.gate_sigma > 0.0):  # +inf allowed: no gate
            raise ValueError(f"gate_sigma must be > 0, got {self.gate_sigma!r}")
        if not (math.isfinite(self.max_dt_s) and self.max_dt_s > _MIN_DT_S):
            raise ValueError(f"max_dt_s must be finite and > {_MIN_DT_S}, got {self.max_dt_s!r}")
        if self.relock_after_rejects < 0:
            raise ValueError(f"relock_after_rejects must be >= 0, got {self.relock_after_rejects}")


def _check_noise(sigma_meas_rad: float, q_accel_rad2_s3: float) -> None:
    if not (math.isfinite(sigma_meas_rad) and sigma_meas_rad > 0.0):
        raise ValueError(f"sigma_meas_rad must be finite and > 0, got {sigma_meas_rad!r}")
    if not (math.isfinite(q_accel_rad2_s3) and q_accel_rad2_s3 > 0.0):
        raise ValueError(f"q_accel_rad2_s3 must be finite and > 0, got {q_accel_rad2_s3!r}")


def _check_disturbance(q_d: float) -> None:
    if not (math.isfinite(q_d) and q_d >= 0.0):
        raise ValueError(f"disturbance_q_rad2_s5 must be finite and >= 0, got {q_d!r}")


class EstimateView(NamedTuple):
    """Snapshot of the estimate after one step; plain floats, immutable."""

    theta_x_rad: float
    rate_x_rad_s: float
    theta_y_rad: float
    rate_y_rad_s: float
    rate_var_x_rad2_s2: float  # nan when not available (finite-difference baseline)
    rate_var_y_rad2_s2: float


def process_noise(dt_s: float, q_accel_rad2_s3: float) -> tuple[float, float, float]:
    """Discrete Q entries (q00, q01, q11) of the white-noise-acceleration model over dt_s."""
    dt2 = dt_s * dt_s
    return (
        q_accel_rad2_s3 * dt2 * dt_s / 3.0,
        q_accel_rad2_s3 * dt2 / 2.0,
        q_accel_rad2_s3 * dt_s,
    )


def pendulum_transition(dt_s: float, w2: float) -> tuple[float, float, float, float, float]:
    """(F00 = F11, F01, F10, G0, G1) of θ'' = -w2 θ + b over dt_s, exact for a constant b.

    w2 (1/s²) >= 0; below 1e-12 the limit (constant velocity with a constant acceleration).
    """
    if w2 < 1e-12:
        return 1.0, dt_s, 0.0, 0.5 * dt_s * dt_s, dt_s
    w = math.sqrt(w2)
    c, s = math.cos(w * dt_s), math.sin(w * dt_s)
    return c, s / w, -w * s, (1.0 - c) / w2, s / w


class _AxisFilter(Protocol):
    """One axis' 2-state filter, split predict / innovation / update (no policy)."""

    def reset(self, angle_rad: float, rate_rad_s: float, p00: float, p11: float) -> None: ...

    def predict(self, dt_s: float, q: float) -> None: ...

    def predict_driven(self, dt_s: float, q: float, w2: float, b: float) -> None: ...

    def innovation(self, z_rad: float, r: float) -> tuple[float, float]: ...

    def update(self, z_rad: float, r: float) -> None: ...

    def values(self) -> tuple[float, float, float, float, float]: ...


class _ScalarAxis:
    """Hand-written 2-state filter on Python floats; P stored as its three distinct entries."""

    __slots__ = ("p00", "p01", "p11", "x0", "x1")

    def __init__(self) -> None:
        self.x0 = self.x1 = 0.0
        self.p00 = self.p11 = 1.0
        self.p01 = 0.0

    def reset(self, angle_rad: float, rate_rad_s: float, p00: float, p11: float) -> None:
        self.x0, self.x1, self.p00, self.p01, self.p11 = angle_rad, rate_rad_s, p00, 0.0, p11

    def predict(self, dt_s: float, q: float) -> None:
        dt2 = dt_s * dt_s
        p01, p11 = self.p01, self.p11
        self.x0 += dt_s * self.x1
        self.p00 += 2.0 * dt_s * p01 + dt2 * p11 + q * dt2 * dt_s / 3.0
        self.p01 = p01 + dt_s * p11 + q * dt2 / 2.0
        self.p11 = p11 + q * dt_s

    def predict_driven(self, dt_s: float, q: float, w2: float, b: float) -> None:
        f00, f01, f10, g0, g1 = pendulum_transition(dt_s, w2)
        x0, x1 = self.x0, self.x1
        self.x0 = f00 * x0 + f01 * x1 + g0 * b
        self.x1 = f10 * x0 + f00 * x1 + g1 * b
        p00, p01, p11 = self.p00, self.p01, self.p11
        q00, q01, q11 = process_noise(dt_s, q)
        # F P F' + Q with F = [[f00, f01], [f10, f00]]
        self.p00 = f00 * f00 * p00 + 2.0 * f00 * f01 * p01 + f01 * f01 * p11 + q00
        self.p01 = f00 * f10 * p00 + (f00 * f00 + f01 * f10) * p01 + f01 * f00 * p11 + q01
        self.p11 = f10 * f10 * p00 + 2.0 * f10 * f00 * p01 + f00 * f00 * p11 + q11

    def innovation(self, z_rad: float, r: float) -> tuple[float, float]:
        return z_rad - self.x0, self.p00 + r

    def update(self, z_rad: float, r: float) -> None:
        # Joseph form, as filterpy: P = (I-KH) P (I-KH)' + K r K'
        p00, p01, p11 = self.p00, self.p01, self.p11
        s = p00 + r
        k0 = p00 / s
        k1 = p01 / s
        y = z_rad - self.x0
        self.x0 += k0 * y
        self.x1 += k1 * y
        a = 1.0 - k0
        b = p01 - k1 * p00  # row 1 of (I-KH) P, first entry
        self.p00 = a * a * p00 + r * k0 * k0
        self.p01 = a * (p01 - k1 * p00) + r * k0 * k1
        self.p11 = -k1 * b + (p11 - k1 * p01) + r * k1 * k1

    def values(self) -> tuple[float, float, float, float, float]:
        return self.x0, self.x1, self.p00, self.p01, self.p11


class _FilterpyAxis:
    """filterpy ``KalmanFilter`` (dim_x=2, dim_z=1); F, Q, R written in place each step."""

    __slots__ = ("_F", "_Q", "_R", "_kf", "_u", "_z")

    def __init__(self) -> None:
        from filterpy.kalman import KalmanFilter  # reference only: not imported on the tick path

        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.H[0, 0] = 1.0
        self._kf = kf
        self._F = kf.F
        self._Q = kf.Q
        self._R = kf.R
        self._z = np.zeros((1, 1))
        self._u = np.zeros((1, 1))
        kf.B = np.zeros((2, 1))

    def reset(self, angle_rad: float, rate_rad_s: float, p00: float, p11: float) -> None:
        kf = self._kf
        kf.x[0, 0], kf.x[1, 0] = angle_rad, rate_rad_s
        kf.P = np.array([[p00, 0.0], [0.0, p11]])

    def predict(self, dt_s: float, q: float) -> None:
        q00, q01, q11 = process_noise(dt_s, q)
        F, Q = self._F, self._Q
        F[0, 0], F[0, 1], F[1, 0], F[1, 1] = 1.0, dt_s, 0.0, 1.0
        Q[0, 0], Q[0, 1], Q[1, 0], Q[1, 1] = q00, q01, q01, q11
        self._kf.predict()

    def predict_driven(self, dt_s: float, q: float, w2: float, b: float) -> None:
        f00, f01, f10, g0, g1 = pendulum_transition(dt_s, w2)
        q00, q01, q11 = process_noise(dt_s, q)
        kf, F, Q = self._kf, self._F, self._Q
        F[0, 0], F[0, 1], F[1, 0], F[1, 1] = f00, f01, f10, f00
        Q[0, 0], Q[0, 1], Q[1, 0], Q[1, 1] = q00, q01, q01, q11
        kf.B[0, 0], kf.B[1, 0] = g0, g1
        self._u[0, 0] = b
        kf.predict(u=self._u)

    def innovation(self, z_rad: float, r: float) -> tuple[float, float]:
        kf = self._kf
        return z_rad - float(kf.x[0, 0]), float(kf.P[0, 0]) + r

    def update(self, z_rad: float, r: float) -> None:
        self._R[0, 0] = r
        self._z[0, 0] = z_rad
        self._kf.update(self._z)

    def values(self) -> tuple[float, float, float, float, float]:
        x, P = self._kf.x, self._kf.P
        return float(x[0, 0]), float(x[1, 0]), float(P[0, 0]), float(P[0, 1]), float(P[1, 1])


class _ScalarAxis3:
    """The 2-state filter plus the disturbance state a (module docstring), on Python floats; P
    stored as its six distinct entries. H = [1, 0, 0]."""

    __slots__ = ("p00", "p01", "p02", "p11", "p12", "p22", "q_d", "x0", "x1", "x2")

    def __init__(self, q_d: float) -> None:
        self.q_d = q_d
        self.x0 = self.x1 = self.x2 = 0.0
        self.p00 = self.p11 = 1.0
        self.p01 = self.p02 = self.p12 = 0.0
        self.p22 = q_d * _DIST0_TIME_S

    def reset(self, angle_rad: float, rate_rad_s: float, p00: float, p11: float) -> None:
        self.x0, self.x1, self.x2 = angle_rad, rate_rad_s, 0.0
        self.p00, self.p11, self.p22 = p00, p11, self.q_d * _DIST0_TIME_S
        self.p01 = self.p02 = self.p12 = 0.0

    def predict(self, dt_s: float, q: float) -> None:
        self.predict_driven(dt_s, q, 0.0, 0.0)

    def predict_driven(self, dt_s: float, q: float, w2: float, b: float) -> None:
        f00, f01, f10, g0, g1 = pendulum_transition(dt_s, w2)
        x0, x1, u = self.x0, self.x1, self.x2 + b
        self.x0 = f00 * x0 + f01 * x1 + g0 * u
        self.x1 = f10 * x0 + f00 * x1 + g1 * u
        p00, p01, p02, p11, p12, p22 = self.p00, self.p01, self.p02, self.p11, self.p12, self.p22
        q00, q01, q11 = process_noise(dt_s, q)
        # F P F' + Q with F = [[f00, f01, g0], [f10, f00, g1], [0, 0, 1]]; M = F P (rows 0, 1)
        m00 = f00 * p00 + f01 * p01 + g0 * p02
        m01 = f00 * p01 + f01 * p11 + g0 * p12
        m02 = f00 * p02 + f01 * p12 + g0 * p22
        m10 = f10 * p00 + f00 * p01 + g1 * p02
        m11 = f10 * p01 + f00 * p11 + g1 * p12
        m12 = f10 * p02 + f00 * p12 + g1 * p22
        self.p00 = m00 * f00 + m01 * f01 + m02 * g0 + q00
        self.p01 = m00 * f10 + m01 * f00 + m02 * g1 + q01
        self.p11 = m10 * f10 + m11 * f00 + m12 * g1 + q11
        self.p02, self.p12 = m02, m12
        self.p22 = p22 + self.q_d * dt_s

    def innovation(self, z_rad: float, r: float) -> tuple[float, float]:
        return z_rad - self.x0, self.p00 + r

    def update(self, z_rad: float, r: float) -> None:
        # Joseph form P = (I-KH) P (I-KH)' + K r K' for H = [1, 0, 0]
        p00, p01, p02, p11, p12, p22 = self.p00, self.p01, self.p02, self.p11, self.p12, self.p22
        s = p00 + r
        k0, k1, k2 = p00 / s, p01 / s, p02 / s
        y = z_rad - self.x0
        self.x0 += k0 * y
        self.x1 += k1 * y
        self.x2 += k2 * y
        a = 1.0 - k0
        self.p00 = a * a * p00 + r * k0 * k0
        self.p01 = a * (p01 - k1 * p00) + r * k0 * k1
        self.p02 = a * (p02 - k2 * p00) + r * k0 * k2
        self.p11 = p11 - 2.0 * k1 * p01 + k1 * k1 * p00 + r * k1 * k1
        self.p12 = p12 - k1 * p02 - k2 * p01 + k1 * k2 * p00 + r * k1 * k2
        self.p22 = p22 - 2.0 * k2 * p02 + k2 * k2 * p00 + r * k2 * k2

    def values(self) -> tuple[float, float, float, float, float]:
        return self.x0, self.x1, self.p00, self.p01, self.p11

    @property
    def disturbance(self) -> float:
        """The disturbance state a (rad/s²)."""
        return self.x2


def _carried(old: _AxisFilter, new: _AxisFilter) -> _AxisFilter:
    """*new* (a scalar axis) holding *old*'s angle, rate and their covariance."""
    x0, x1, p00, p01, p11 = old.values()
    new.reset(x0, x1, p00, p11)
    new.p01 = p01  # type: ignore[attr-defined]  # both scalar axes store p01
    return new


def _make_axis(backend: Backend, q_d: float = 0.0) -> _AxisFilter:
    if q_d > 0.0:
        if backend != "scalar":
            raise ValueError(
                f"the disturbance state (disturbance_q_rad2_s5 {q_d!r}) needs the 'scalar' "
                f"backend, got {backend!r}"
            )
        return _ScalarAxis3(q_d)
    if backend == "scalar":
        return _ScalarAxis()
    if backend == "filterpy":
        return _FilterpyAxis()
    raise ValueError(f"unknown estimator backend {backend!r}; expected 'scalar' or 'filterpy'")


class SwingEstimator:
    """Swing angle and rate of θx and θy, two independent 2-state Kalman filters.

    An axis starts uninitialised and initialises at its first valid sample (angle = sample,
    rate = 0), unless ``reset()`` set it first. Counters count samples, per axis: a step with
    both samples missing adds 2 to ``missing``.
    """

    def __init__(self, cfg: EstimatorConfig, *, backend: Backend = "scalar") -> None:
        self._cfg = cfg
        self.backend: Backend = backend
        self._r = cfg.sigma_meas_rad * cfg.sigma_meas_rad
        self._q = cfg.q_accel_rad2_s3
        self._gate2 = cfg.gate_sigma * cfg.gate_sigma
        self._ax = _make_axis(backend, cfg.disturbance_q_rad2_s5)
        self._ay = _make_axis(backend, cfg.disturbance_q_rad2_s5)
        self._init = [False, False]
        self._consecutive_rejects = [0, 0]
        self.rejected = 0  # samples rejected by the innovation gate
        self.missing = 0  # samples absent or non-finite (including both of a step with bad dt)
        self.dt_clamped = 0  # steps whose dt was out of (0, max_dt_s] or non-finite
        self.relocks = 0  # axis re-initialisations after relock_after_rejects rejections
        self._view = EstimateView(0.0, 0.0, 0.0, 0.0, math.nan, math.nan)
        self._drive: tuple[float, float, float, float] | None = None

    @property
    def config(self) -> EstimatorConfig:
        """Current configuration, including the values of the last ``set_noise()``."""
        return self._cfg

    def reset(
        self,
        theta_x: float,
        theta_y: float,
        *,
        rate_x: float = 0.0,
        rate_y: float = 0.0,
        rate_std_rad_s: float = _RATE0_STD_RAD_S,
    ) -> None:
        """Initialise both axes at the given angles (rad) and rates (rad/s); keep counters."""
        for v in (theta_x, theta_y, rate_x, rate_y, rate_std_rad_s):
            if not math.isfinite(v):
                raise ValueError(f"reset() needs finite values, got {v!r}")
        p11 = rate_std_rad_s * rate_std_rad_s
        self._ax.reset(theta_x, rate_x, self._r, p11)
        self._ay.reset(theta_y, rate_y, self._r, p11)
        self._init[0] = self._init[1] = True
        self._consecutive_rejects[0] = self._consecutive_rejects[1] = 0
        self._refresh()

    def set_noise(
        self,
        sigma_meas: float,
        q: float,
        gate_sigma: float | None = None,
        disturbance_q: float | None = None,
    ) -> None:
        """Retune r = sigma_meas² (rad²), q (rad²/s³), the gate and the disturbance state's
        q_d (rad²/s⁵; None: unchanged) between ticks; all or nothing. Turning the disturbance
        state on or off keeps the angle, the rate and their covariance (a starts at 0).

        :raises ValueError: if a value is non-finite or out of range (nothing changes).
        """
        _check_noise(sigma_meas, q)
        gate = self._cfg.gate_sigma if gate_sigma is None else gate_sigma
        if not gate > 0.0:
            raise ValueError(f"gate_sigma must be > 0, got {gate!r}")
        q_d = self._cfg.disturbance_q_rad2_s5 if disturbance_q is None else disturbance_q
        _check_disturbance(q_d)
        if q_d != self._cfg.disturbance_q_rad2_s5:
            if (q_d > 0.0) != (self._cfg.disturbance_q_rad2_s5 > 0.0):
                self._ax = _carried(self._ax, _make_axis(self.backend, q_d))
                self._ay = _carried(self._ay, _make_axis(self.backend, q_d))
            elif isinstance(self._ax, _ScalarAxis3) and isinstance(self._ay, _ScalarAxis3):
                self._ax.q_d = self._ay.q_d = q_d
        self._cfg = replace(
            self._cfg,
            sigma_meas_rad=sigma_meas,
            q_accel_rad2_s3=q,
            gate_sigma=gate,
            disturbance_q_rad2_s5=q_d,
        )
        self._r = sigma_meas * sigma_meas
        self._q = q
        self._gate2 = gate * gate

    def set_drive(self, drive: tuple[float, float, float, float] | None) -> None:
        """The drive ``(w2_x, b_x, w2_y, b_y)`` (1/s², rad/s²) of the next steps' predictions
        (the driven pendulum, module docstring); None: the constant-velocity model. The caller
        gives finite values."""
        self._drive = drive

    def step(self, dt: float, z_x: float | None, z_y: float | None) -> EstimateView:
        """Advance by dt (s) and fold in the angle samples z_x, z_y (rad; None if missing),
        predicting with the drive last set (``set_drive``)."""
        if not math.isfinite(dt):
            # Unknown elapsed time: hold the state rather than guess a prediction.
            self.dt_clamped += 1
            self.missing += 2
            return self._view
        if dt <= 0.0:
            self.dt_clamped += 1
            dt = _MIN_DT_S
        elif dt > self._cfg.max_dt_s:
            self.dt_clamped += 1
            dt = self._cfg.max_dt_s
        self._step_axis(0, self._ax, dt, z_x)
        self._step_axis(1, self._ay, dt, z_y)
        return self._refresh()

    def _predict(self, i: int, f: _AxisFilter, dt: float) -> None:
        d = self._drive
        if d is None:
            f.predict(dt, self._q)
        elif i == 0:
            f.predict_driven(dt, self._q, d[0], d[1])
        else:
            f.predict_driven(dt, self._q, d[2], d[3])

    def _step_axis(self, i: int, f: _AxisFilter, dt: float, z: float | None) -> None:
        if z is None or not math.isfinite(z):
            self.missing += 1
            if self._init[i]:
                self._predict(i, f, dt)
            return
        r = self._r
        if not self._init[i]:
            f.reset(z, 0.0, r, _RATE0_STD_RAD_S * _RATE0_STD_RAD_S)
            self._init[i] = True
            return
        self._predict(i, f, dt)
        y, s = f.innovation(z, r)
        if y * y <= self._gate2 * s:
            f.update(z, r)
            self._consecutive_rejects[i] = 0
            return
        self.rejected += 1
        n = self._consecutive_rejects[i] + 1
        self._consecutive_rejects[i] = n
        if n >= self._cfg.relock_after_rejects > 0:
            x = f.values()
            f.reset(z, x[1], r, max(x[4], _RATE0_STD_RAD_S * _RATE0_STD_RAD_S))
            self._consecutive_rejects[i] = 0
            self.relocks += 1

    def _refresh(self) -> EstimateView:
        x0, x1, _, _, px11 = self._ax.values()
        y0, y1, _, _, py11 = self._ay.values()
        self._view = EstimateView(x0, x1, y0, y1, px11, py11)
        return self._view

    @property
    def estimate(self) -> EstimateView:
        """θx, θ̇x, θy, θ̇y and the two rate variances, as of the last step."""
        return self._view

    @property
    def disturbance(self) -> tuple[float, float]:
        """The disturbance states of x and y (rad/s²); 0, 0 without them."""
        ax, ay = self._ax, self._ay
        if isinstance(ax, _ScalarAxis3) and isinstance(ay, _ScalarAxis3):
            return ax.x2, ay.x2
        return 0.0, 0.0

    @property
    def initialised(self) -> tuple[bool, bool]:
        """Whether the x and y axes have been initialised (by ``reset()`` or a sample)."""
        return self._init[0], self._init[1]

    def covariance(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(p00, p01, p11) of the x and y axes: angle var (rad²), cross (rad²/s), rate var."""
        return self._ax.values()[2:], self._ay.values()[2:]


class FiniteDifferenceRate:
    """Baseline: rate = first-order low-pass of (z - z_prev) / dt; angle = last valid sample.

    No gate (``rejected`` stays 0); a missing sample holds angle and rate, and the next
    difference spans the whole gap. The low-pass is discretised exactly for each dt:
    alpha = 1 - exp(-2π·cutoff_hz·dt).
    """

    def __init__(self, cutoff_hz: float, *, max_dt_s: float = 0.05) -> None:
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0.0):
            raise ValueError(f"cutoff_hz must be finite and > 0, got {cutoff_hz!r}")
        self._w_rad_s = 2.0 * math.pi * cutoff_hz
        self._max_dt_s = max_dt_s
        self._z = [math.nan, math.nan]  # last valid sample per axis
        self._gap_s = [0.0, 0.0]  # time since that sample
        self._rate = [0.0, 0.0]
        self.rejected = 0
        self.missing = 0
        self.dt_clamped = 0
        self._view = EstimateView(0.0, 0.0, 0.0, 0.0, math.nan, math.nan)

    def reset(self, theta_x: float, theta_y: float) -> None:
        """Start from the given angles (rad) with zero rate."""
        self._z = [theta_x, theta_y]
        self._gap_s = [0.0, 0.0]
        self._rate = [0.0, 0.0]
        self._view = EstimateView(theta_x, 0.0, theta_y, 0.0, math.nan, math.nan)

    def step(self, dt: float, z_x: float | None, z_y: float | None) -> EstimateView:
        """Advance by dt (s) with samples z_x, z_y (rad; None if missing)."""
        if not math.isfinite(dt):
            self.dt_clamped += 1
            self.missing += 2
            return self._view
        if dt <= 0.0 or dt > self._max_dt_s:
            self.dt_clamped += 1
            dt = min(max(dt, _MIN_DT_S), self._max_dt_s)
        self._axis(0, dt, z_x)
        self._axis(1, dt, z_y)
        z, w = self._z, self._rate
        self._view = EstimateView(z[0], w[0], z[1], w[1], math.nan, math.nan)
        return self._view

    def _axis(self, i: int, dt: float, z: float | None) -> None:
        if z is None or not math.isfinite(z):
            self.missing += 1
            self._gap_s[i] += dt
            return
        gap = self._gap_s[i] + dt
        if math.isfinite(self._z[i]):
            alpha = 1.0 - math.exp(-self._w_rad_s * gap)
            self._rate[i] += alpha * ((z - self._z[i]) / gap - self._rate[i])
        self._z[i] = z
        self._gap_s[i] = 0.0

    @property
    def estimate(self) -> EstimateView:
        """θx, θ̇x, θy, θ̇y as of the last step (rate variances are nan)."""
        return self._view
