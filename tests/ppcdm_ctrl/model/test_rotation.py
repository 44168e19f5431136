"""Deck rotation Q = R_y(pitch) R_x(roll): orthonormality, derivatives, scalar path."""

import math

import numpy as np
import pytest

from ppcdm_ctrl.model.rotation import deck_rotation, deck_rotation_scalar
from sim_plant.ship import RegularCompoundMotion, ShipAngles, WaveDrivenShip


def _large_motion(t: np.ndarray) -> ShipAngles:
    """Smooth, large, incommensurate roll/pitch so every term of Q̈ matters."""
    return ShipAngles(
        roll=0.6 * np.sin(1.3 * t) + 0.2,
        roll_rate=0.78 * np.cos(1.3 * t),
        roll_acc=-1.014 * np.sin(1.3 * t),
        pitch=0.5 * np.cos(0.7 * t + 0.3) - 0.1,
        pitch_rate=-0.35 * np.sin(0.7 * t + 0.3),
        pitch_acc=-0.245 * np.cos(0.7 * t + 0.3),
    )


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_q_definition_and_orthonormality() -> None:
    t = np.linspace(0.0, 20.0, 101)
    a = _large_motion(t)
    q, _, _ = deck_rotation(a)
    assert q.shape == (101, 3, 3)
    for k in (0, 37, 100):
        expected = _ry(float(a.pitch[k])) @ _rx(float(a.roll[k]))
        assert np.allclose(q[k], expected, atol=1e-15)
    eye = np.broadcast_to(np.eye(3), q.shape)
    assert np.allclose(np.swapaxes(q, -1, -2) @ q, eye, atol=1e-14)
    assert np.allclose(np.linalg.det(q), 1.0, atol=1e-14)


def test_right_handed_signs() -> None:
    """Positive roll lifts the +y side (starboard/boom side) up; positive pitch drops the bow."""
    z = np.zeros(1)
    roll = ShipAngles(np.full(1, 0.1), z, z, z, z, z)
    pitch = ShipAngles(z, z, z, np.full(1, 0.1), z, z)
    q_r = deck_rotation(roll)[0][0]
    q_p = deck_rotation(pitch)[0][0]
    assert (q_r @ [0, 1, 0])[2] > 0
    assert (q_p @ [1, 0, 0])[2] < 0


def test_derivatives_match_finite_differences() -> None:
    t = np.linspace(0.0, 20.0, 201)
    h = 1e-4
    q, qd, qdd = deck_rotation(_large_motion(t))
    qp, qdp, _ = deck_rotation(_large_motion(t + h))
    qm, qdm, _ = deck_rotation(_large_motion(t - h))
    assert np.max(np.abs((qp - qm) / (2 * h) - qd)) < 1e-7
    assert np.max(np.abs((qdp - qdm) / (2 * h) - qdd)) < 1e-7
    assert np.max(np.abs((qp - 2 * q + qm) / h**2 - qdd)) < 1e-5
    # Qᵀ Q̇ is the skew matrix of the body angular velocity
    w = np.swapaxes(q, -1, -2) @ qd
    assert np.allclose(w, -np.swapaxes(w, -1, -2), atol=1e-14)


def test_angular_velocity_components() -> None:
    """Body rate ω_S = [φ̇, θ̇ cos φ, −θ̇ sin φ] for Q = R_y(θ) R_x(φ)."""
    a = _large_motion(np.linspace(0.0, 10.0, 11))
    q, qd, _ = deck_rotation(a)
    w = np.swapaxes(q, -1, -2) @ qd
    vec = np.stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]], axis=-1)
    expected = np.stack(
        [a.roll_rate, a.pitch_rate * np.cos(a.roll), -a.pitch_rate * np.sin(a.roll)], axis=-1
    )
    assert np.allclose(vec, expected, atol=1e-14)


@pytest.mark.parametrize(
    "motion",
    [
        RegularCompoundMotion(math.radians(10), 5.0, pitch_phase_rad=0.4, ramp_s=3.0),
        WaveDrivenShip.from_table(3, seed=1),
    ],
)
def test_scalar_equals_vector(motion) -> None:
    t = np.linspace(0.0, 30.0, 61)
    a = motion.angles(t)
    q, qd, qdd = deck_rotation(a)
    for k in range(t.size):
        args = [
            float(v[k])
            for v in (a.roll, a.roll_rate, a.roll_acc, a.pitch, a.pitch_rate, a.pitch_acc)
        ]
        sq, sqd, sqdd = deck_rotation_scalar(*args)
        assert all(isinstance(x, float) for x in sq + sqd + sqdd)
        assert np.allclose(np.reshape(sq, (3, 3)), q[k], atol=1e-15, rtol=0)
        assert np.allclose(np.reshape(sqd, (3, 3)), qd[k], atol=1e-15, rtol=0)
        assert np.allclose(np.reshape(sqdd, (3, 3)), qdd[k], atol=1e-15, rtol=0)


def test_scalar_equals_vector_large_angles() -> None:
    a = _large_motion(np.linspace(0.0, 20.0, 41))
    q, qd, qdd = deck_rotation(a)
    for k in range(41):
        args = [
            float(v[k])
            for v in (a.roll, a.roll_rate, a.roll_acc, a.pitch, a.pitch_rate, a.pitch_acc)
        ]
        sq, sqd, sqdd = deck_rotation_scalar(*args)
        assert np.allclose(np.reshape(sq, (3, 3)), q[k], atol=1e-14, rtol=0)
        assert np.allclose(np.reshape(sqd, (3, 3)), qd[k], atol=1e-14, rtol=0)
        assert np.allclose(np.reshape(sqdd, (3, 3)), qdd[k], atol=1e-14, rtol=0)
