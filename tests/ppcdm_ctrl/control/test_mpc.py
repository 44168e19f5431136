"""The predictive law (ppcdm_ctrl/control/laws/mpc.py): its QP's constraints on constructed
states, warm start against cold, the fallback on a solver failure, its config section, and a
short closed loop against the crane without the cables."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from ppcdm_ctrl.control.cable_geometry import CableModel
from ppcdm_ctrl.control.laws import hold, mpc
from ppcdm_ctrl.control.laws.base import LawInputs
from ppcdm_ctrl.control.laws.table import law_by_name as _law_by_name
from ppcdm_ctrl.model.geometry import ArmGeometry
from ppcdm_ctrl.model.params import Controller, Mpc, load_rig
from sim_plant.observe import TRUTH_INDEX

RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")
C = RIG.controller
LIM = C.limits
M, G, H0 = RIG.payload.mass_kg, RIG.gravity_m_s2, RIG.payload.hoist_length_m
# the constraint tests give the solver the largest budget: a cold first solve is not timed here
C = C.model_copy(update={"mpc": C.mpc.model_copy(update={"solver_time_limit_s": 0.05})})
HI = LIM.t_max_n - LIM.headroom_n
LO = LIM.t_min_n + C.mpc.tension_margin_n
TOL = 1e-5  # N: DAQP's primal feasibility tolerance (a bound may be missed by ~2 uN)


def _inputs(
    theta=(0.0, 0.0), rate=(0.0, 0.0), roll=0.0, pitch=0.0, cfg: Controller = C
) -> LawInputs:
    """Law inputs for a payload swung to *theta* (rad) at *rate*, the crane as in the rig."""
    cables = CableModel(ArmGeometry.from_params(RIG.crane))
    geo = cables.update(*theta, *rate, H0, 0.0, RIG.crane.slew_rad, RIG.crane.luff_rad, roll,
                        pitch, 0.005)  # fmt: skip
    x = LawInputs(M, G, cfg, geometry=geo, roll_rad=roll, pitch_rad=pitch, hoist_m=H0)
    x.roll_rate_rad_s = x.pitch_rate_rad_s = 0.0
    x.state = mpc.MpcState(x)
    return x


def _lift(x: LawInputs, plan: np.ndarray) -> np.ndarray:
    assert x.geometry is not None
    return plan @ np.array(x.geometry.ez_inertial)


def test_a_small_swing_is_opposed_within_the_bounds() -> None:
    x = _inputs(theta=(0.0, 0.02))
    plan = mpc.solve(x, x.state)
    assert plan is not None
    _fx, fy = mpc.force(_inputs(theta=(0.0, 0.02)))
    # the payload is displaced toward +y: the demand pulls it back (toward -y)
    assert fy < -1.0
    assert np.all(plan >= LO - TOL) and np.all(plan <= HI + TOL)


@pytest.mark.parametrize("theta", [(0.3, 0.3), (0.0, -0.35), (0.3, -0.3), (-0.3, -0.3)])
def test_a_demand_beyond_t_max_is_clipped_at_the_limit(theta) -> None:
    """A swing of ~17-20° fast away from the hold point asks for far more than T_max: the plan
    saturates at T_max - headroom, never beyond, and stays above T_min + margin."""
    x = _inputs(theta=theta, rate=(3 * theta[0], 3 * theta[1]))
    plan = mpc.solve(x, x.state)
    assert plan is not None
    assert plan.max() <= HI + TOL
    assert plan.max() >= HI - 1e-3  # at the limit, not short of it
    assert plan.min() >= LO - TOL


def test_the_lift_limit_holds_on_every_step() -> None:
    """With a low lift limit the vertical pull of the plan is at the limit, never above; with
    the slack guard on, at the limit less the guard's pull margin (the allocation's limit)."""
    cfg = C.model_copy(update={"limits": LIM.model_copy(update={"lift_fraction": 0.12})})
    x = _inputs(theta=(0.0, -0.3), rate=(0.0, -1.0), cfg=cfg)
    plan = mpc.solve(x, x.state)
    assert plan is not None
    assert cfg.limits.slack_guard and cfg.limits.pull_margin_n > 1.0  # the rig's default
    lift_max = (1.0 - cfg.mpc.lift_margin) * cfg.limits.lift_fraction * M * G
    lift_max -= cfg.limits.pull_margin_n
    lift = _lift(x, plan)
    assert np.all(lift <= lift_max + TOL)
    assert lift.max() >= lift_max - 1e-3  # the constraint binds here
    # and without the low limit the plan would have pulled harder upward
    free = _inputs(theta=(0.0, -0.3), rate=(0.0, -1.0))
    free_plan = mpc.solve(free, free.state)
    assert free_plan is not None
    assert _lift(free, free_plan).max() > lift_max + 1.0


def test_warm_start_gives_the_cold_solution() -> None:
    states = [((0.0, 0.3), (0.0, 1.0)), ((0.05, 0.28), (0.2, 0.8)), ((0.1, 0.2), (0.3, 0.1))]
    warm = _inputs(*states[0])
    cold = _inputs(*states[0])
    cold.state.warm_start = False
    for theta, rate in states:
        plans = []
        for x in (warm, cold):
            y = _inputs(theta, rate)
            y.state = x.state
            plan = mpc.solve(y, y.state)
            assert plan is not None
            plans.append(plan)
        np.testing.assert_allclose(plans[0], plans[1], atol=1e-5)
    assert warm.state.lam is not None  # the warm one was given the multipliers


def test_the_deck_prediction_extrapolates_the_measured_motion() -> None:
    """A deck rolling at a constant rate: the predicted deck force over the horizon follows
    hold's feed-forward at the extrapolated roll (within the interpolation's error)."""
    x = _inputs(roll=0.05)
    x.roll_rate_rad_s = 0.1
    pred = x.state.prediction(x)
    w = mpc.disturbance(x, x.state, pred).copy()
    assert x.geometry is not None
    for k in (0, pred.n // 2, pred.n - 1):
        tau = pred.tau[k]
        ff = hold.deck_feedforward(M, G, x.geometry.hold_point_m, 0.05 + 0.1 * tau, 0.1, 0.0,
                                   0.0, 0.0, 0.0)  # fmt: skip
        assert w[k] == pytest.approx(ff, rel=1e-3, abs=1e-3)
    assert abs(w[-1][1] - w[0][1]) > 0.1  # it does change over the horizon
    # one time base: the plan's first step starts latency_s from now, and the forces already
    # applied act over the window before it, [now, plan start]: its deck force is the one at
    # the window's middle, in the future, not latency_s / 2 ago
    start = pred.tau[0] - 0.5 * C.mpc.step_lengths_s[0]
    assert start == pytest.approx(C.mpc.latency_s) and start > 0.0
    ff = hold.deck_feedforward(M, G, x.geometry.hold_point_m, 0.05 + 0.1 * 0.5 * start, 0.1,
                               0.0, 0.0, 0.0, 0.0)  # fmt: skip
    assert pred.w_lat == pytest.approx(ff, rel=1e-6)
    now = hold.deck_feedforward(M, G, x.geometry.hold_point_m, 0.05, 0.1, 0.0, 0.0, 0.0, 0.0)
    # the roll grows: the window's force lies between now's and the first step's
    for axis in (0, 1):
        lo, hi = sorted((now[axis], w[0][axis]))
        assert lo - 1e-9 <= pred.w_lat[axis] <= hi + 1e-9
    none = C.model_copy(update={"mpc": C.mpc.model_copy(update={"deck_prediction": "none"})})
    y = _inputs(roll=0.05, cfg=none)
    y.roll_rate_rad_s = 0.1
    wn = mpc.disturbance(y, y.state, y.state.prediction(y))
    assert np.all(wn == wn[0])


def test_the_prediction_follows_the_mass_estimate() -> None:
    """The online mass estimate moves x.mass_kg: the model (1/m in the swing) is rebuilt when
    it moves more than REBUILD_SHARE, and kept (with its warm start) for smaller moves."""
    x = _inputs()
    first = x.state.prediction(x)
    x.mass_kg = M * (1.0 + 0.5 * mpc.REBUILD_SHARE)
    assert x.state.prediction(x) is first
    x.mass_kg = 0.6 * M
    light = x.state.prediction(x)
    assert light is not first and light.mass_kg == pytest.approx(0.6 * M)
    # the same force moves a lighter payload further: the input's gain scales with 1/m
    assert np.max(np.abs(light.su)) == pytest.approx(np.max(np.abs(first.su)) / 0.6, rel=0.05)


def test_a_long_step_predicts_what_two_short_ones_with_the_same_input_do() -> None:
    """The non-uniform grid: 2 x 50 ms then 100 ms steps against 4 x 50 ms, the input held
    over each 100 ms; the states at the common times agree (the model is exact per step)."""
    mixed_p = C.mpc.model_copy(
        update={"step_s": 0.05, "short_steps": 2, "long_step_s": 0.1, "horizon_steps": 3}
    )
    fine_p = C.mpc.model_copy(update={"step_s": 0.05, "short_steps": 4, "horizon_steps": 4})
    mixed = mpc.Prediction(M, G, H0, C.model_copy(update={"mpc": mixed_p}))
    fine = mpc.Prediction(M, G, H0, C.model_copy(update={"mpc": fine_p}))
    # mid-step times from now: the horizon starts latency_s ahead
    np.testing.assert_allclose(mixed.tau, np.array([0.025, 0.075, 0.15]) + mixed.latency_s)
    z0 = np.array([0.02, -0.1])
    u_mixed = np.array([3.0, -2.0, 5.0])
    u_fine = np.array([3.0, -2.0, 5.0, 5.0])
    z_mixed = (mixed.sx @ z0 + mixed.su @ u_mixed).reshape(-1, 2)  # after each step
    z_fine = (fine.sx @ z0 + fine.su @ u_fine).reshape(-1, 2)
    np.testing.assert_allclose(z_mixed, z_fine[[0, 1, 3]], rtol=1e-9, atol=1e-12)
    # and both are the model's motion, integrated finely
    np.testing.assert_allclose(z_mixed[-1], _simulate((0.05, 0.05, 0.1), z0, u_mixed),
                               rtol=1e-6, atol=1e-9)  # fmt: skip
    assert mixed.speed4.shape[0] == mixed_p.short_steps  # speed rows on the short steps


def _simulate(steps: tuple[float, ...], z0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """m d'' = u - (m g / H) d, integrated finely (RK4, 1 ms) over *steps*, u held per step."""
    z = z0.astype(float).copy()
    w2 = G / H0

    def f(z: np.ndarray, uk: float) -> np.ndarray:
        return np.array([z[1], uk / M - w2 * z[0]])

    for dt, uk in zip(steps, u, strict=True):
        n = round(dt / 1e-3)
        h = dt / n
        for _ in range(n):
            k1 = f(z, uk)
            k2 = f(z + 0.5 * h * k1, uk)
            k3 = f(z + 0.5 * h * k2, uk)
            k4 = f(z + h * k3, uk)
            z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


def test_the_lift_rows_turn_with_the_predicted_deck() -> None:
    """A still deck: every step's vertical parts are this tick's; a rolling one: they follow
    the extrapolated roll (the cables' ship-frame directions held)."""
    x = _inputs(roll=0.1)
    assert x.geometry is not None
    pred = x.state.prediction(x)
    mpc.disturbance(x, x.state, pred)
    a2 = np.array(x.geometry.a_matrix)
    ez = mpc.predicted_vertical_pull(x, pred, a2)
    np.testing.assert_allclose(ez, np.tile(x.geometry.ez_inertial, (pred.n, 1)), atol=1e-12)
    x.roll_rate_rad_s = 0.2
    mpc.disturbance(x, x.state, pred)
    ez = mpc.predicted_vertical_pull(x, pred, a2).copy()
    k = pred.n - 1
    later = _inputs(roll=0.1 + 0.2 * pred.tau[k])  # the deck where the prediction puts it
    assert later.geometry is not None
    # the payload held at the hold point: ship-frame directions fixed, so the vertical parts
    # at the later roll are what the cable model gives there (to the interpolation's error)
    np.testing.assert_allclose(ez[k], later.geometry.ez_inertial, atol=2e-3)
    assert np.max(np.abs(ez[k] - ez[0])) > 0.01  # it does change over the horizon


def test_the_frequency_estimate_finds_a_sinusoid_and_waits_for_its_window() -> None:
    f = mpc.Frequency()
    w, dt, window = 2 * np.pi / 8.0, 0.005, 20.0
    band = (2 * np.pi / 25.0, 2 * np.pi / 3.0)
    t = 0.0
    while t < window - 1.0:
        assert f.update(0.2 * np.sin(w * t), 0.2 * w * np.cos(w * t), dt, window, band) == 0.0
        t += dt
    while t < 4 * window:
        got = f.update(0.2 * np.sin(w * t), 0.2 * w * np.cos(w * t), dt, window, band)
        t += dt
    assert got == pytest.approx(w, rel=0.03)
    # a motion far outside the band is clipped into it
    g = mpc.Frequency()
    for i in range(int(2 * window / dt)):
        g.update(0.1 * np.sin(10.0 * i * dt), np.cos(10.0 * i * dt), dt, window, band)
    assert g.omega == pytest.approx(band[1])


def test_the_harmonic_prediction_follows_a_sinusoid_the_taylor_one_drifts_from() -> None:
    w, tau = 2 * np.pi / 8.0, 1.5
    ang, rate, acc = 0.2 * np.sin(0.3), 0.2 * w * np.cos(0.3), -0.2 * w * w * np.sin(0.3)
    exact = 0.2 * np.sin(0.3 + w * tau), 0.2 * w * np.cos(0.3 + w * tau)
    harm = mpc._oscillate(ang, rate, acc, w, tau)
    taylor = mpc._oscillate(ang, rate, acc, 0.0, tau)
    assert harm[0] == pytest.approx(exact[0], abs=1e-12)
    assert harm[1] == pytest.approx(exact[1], abs=1e-12)
    assert abs(taylor[0] - exact[0]) > 0.01
    held = (ang + tau * rate + 0.5 * tau * tau * acc, rate + tau * acc, acc)
    assert taylor == pytest.approx(held)


def test_the_allocation_floor_is_the_plan_floor_and_a_floor_above_the_pretension_is_refused():
    """The targets stay at t_min + tension_margin_n for mpc (the plan's floor), at t_min for
    the other laws; a margin that would put the floor above t_pre is refused, naming keys."""
    from ppcdm_ctrl.control.controller import Controller as Ctl

    assert Ctl(RIG, "mpc").alloc_limits.t_min_n == LIM.t_min_n + C.mpc.tension_margin_n
    assert Ctl(RIG, "hold").alloc_limits.t_min_n == LIM.t_min_n
    big = C.model_copy(update={"mpc": C.mpc.model_copy(update={"tension_margin_n": 50.0})})
    rig = RIG.model_copy(update={"controller": big})
    with pytest.raises(ValueError, match=r"tension_margin_n.*t_pre_n"):
        Ctl(rig, "mpc")
    Ctl(rig, "hold")  # the other laws do not use it


def test_a_floor_above_the_pretension_is_refused_by_the_schema_before_any_reload() -> None:
    """tension_margin_n is reloadable: the schema refuses a margin that puts mpc's floor above
    t_pre (so check-config and the reloader's validation do), not the controller in the tick."""
    doc = C.model_dump()
    doc["mpc"]["tension_margin_n"] = LIM.t_pre_n - LIM.t_min_n + 1.0
    with pytest.raises(ValidationError, match=r"t_min_n \+ mpc.tension_margin_n <= limits.t_pre_n"):
        Controller.model_validate(doc)
    doc["mpc"]["tension_margin_n"] = LIM.t_pre_n - LIM.t_min_n
    assert Controller.model_validate(doc).mpc.tension_margin_n == LIM.t_pre_n - LIM.t_min_n


def test_a_forced_solver_failure_falls_back_to_hold_and_is_counted() -> None:
    x = _inputs(theta=(0.0, 0.05), rate=(0.0, 0.1))
    x.state.force_failure = True
    f = mpc.force(x)
    assert f == hold.force(x)
    assert x.state.fallback
    assert x.state.counts["fallback"] == 1 and x.state.counts["solver_failed"] == 1
    assert "forced" in x.state.last_status
    x.state.force_failure = False
    mpc.force(x)
    assert not x.state.fallback
    assert x.state.counts["solved"] == 1 and x.state.counts["fallback"] == 1


def test_an_iteration_limit_the_solver_cannot_meet_falls_back() -> None:
    cfg = C.model_copy(update={"mpc": C.mpc.model_copy(update={"iteration_limit": 1})})
    x = _inputs(theta=(0.0, 0.35), rate=(0.0, 1.0), cfg=cfg)
    assert mpc.force(x) == hold.force(x)
    assert x.state.counts["solver_failed"] == 1
    assert x.state.last_status.startswith("DAQP exit flag")


def test_a_solve_over_the_time_budget_falls_back(monkeypatch) -> None:
    cfg = C.model_copy(update={"mpc": C.mpc.model_copy(update={"solver_time_limit_s": 1e-9})})
    x = _inputs(theta=(0.0, 0.05), cfg=cfg)
    assert mpc.force(x) == hold.force(x)
    assert x.state.counts["timeout"] + x.state.counts["solver_failed"] == 1


def test_the_controller_reports_the_law_counts() -> None:
    from ppcdm_ctrl.control.controller import Controller as Ctl

    ctl = Ctl(RIG, "mpc")
    assert ctl.law_counts == {"solved": 0, "fallback": 0, "solver_failed": 0, "timeout": 0}
    assert Ctl(RIG, "hold").law_counts == {}


def test_the_plan_starts_from_the_state_latency_ahead() -> None:
    """state_ahead runs the model tick by tick under the last ticks' forces minus the deck
    force: it agrees with the motion integrated finely; without a latency it is the state."""
    tick = 1.0 / C.rate_hz
    cfg = C.model_copy(update={"mpc": C.mpc.model_copy(update={"latency_s": 5 * tick})})
    pred = mpc.Prediction(M, G, H0, cfg)
    assert pred.n_lat == 5 and pred.latency_s == pytest.approx(5 * tick)
    st = _inputs(cfg=cfg).state
    assert st is not None
    forces = np.array([[30.0, -10.0], [25.0, -5.0], [10.0, 0.0], [-5.0, 8.0], [-20.0, 12.0]])
    st.history(pred.n_lat)
    for f in [(99.0, 99.0), *forces]:  # the oldest falls out of the window
        st.push_force(*f)
    z0 = np.array([[0.01, -0.004], [0.05, 0.02]])  # rows d, d'; columns x, y
    w0 = np.array([4.0, -6.0])
    z = mpc.state_ahead(pred, st, z0, w0)
    for axis in (0, 1):
        want = _simulate((tick,) * 5, z0[:, axis], forces[:, axis] - w0[axis])
        np.testing.assert_allclose(z[:, axis], want, rtol=1e-6, atol=1e-9)
    assert abs(z[1, 0] - z0[1, 0]) > 1e-3  # the forces did move it
    none = C.model_copy(update={"mpc": C.mpc.model_copy(update={"latency_s": 0.0})})
    assert mpc.state_ahead(mpc.Prediction(M, G, H0, none), st, z0, w0) is z0


def test_the_force_history_keeps_the_newest_forces() -> None:
    st = _inputs().state
    assert st is not None
    st.history(4)
    for k in range(6):
        st.push_force(float(k), -float(k))
    np.testing.assert_array_equal(st.history(4)[:, 0], [2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(st.history(2)[:, 1], [-4.0, -5.0])  # a shorter window
    np.testing.assert_array_equal(st.history(3)[:, 0], [0.0, 4.0, 5.0])  # a longer one


def test_engaging_clears_the_force_history_and_the_warm_start() -> None:
    """The controller builds the law's state once; entering ACTIVE again (after HOLD, a stop,
    a re-arm) must not start from the forces and warm start of the earlier engagement."""
    from ppcdm_ctrl.control.controller import Controller as Ctl
    from ppcdm_ctrl.control.supervisor import State

    ctl = Ctl(RIG.model_copy(update={"controller": C}), "mpc")
    ctl._law = ctl._law._replace(force=lambda x: (0.0, 0.0))  # the solve is not the subject
    st = ctl._law_in.state
    st.history(5)

    def leftovers() -> None:
        for k in range(5):
            st.push_force(100.0 + k, -50.0)
        st.t_prev, st.lam = np.full(3, 80.0), np.ones(4)

    leftovers()
    ctl._demand(1.0, State.ACTIVE, None)  # type: ignore[arg-type]
    assert not st.f_hist.any() and st.t_prev is None and st.lam is None
    leftovers()
    ctl._demand(1.005, State.ACTIVE, None)  # type: ignore[arg-type]
    assert st.f_hist.any() and st.t_prev is not None  # within an engagement: kept
    ctl._demand(1.01, State.HOLD, None)  # type: ignore[arg-type]
    ctl._demand(1.015, State.ACTIVE, None)  # type: ignore[arg-type]
    assert not st.f_hist.any() and st.t_prev is None and st.lam is None


def test_the_force_history_holds_the_targets_net_force_not_the_demand(monkeypatch) -> None:
    """The latency window's forces are the ones commanded: A times the shaped targets, after
    the 0.1 s engage ramp; the law's own demand at the first ACTIVE ticks is far larger."""
    from ppcdm_ctrl.control.controller import Controller as Ctl
    from ppcdm_ctrl.tools.offline import run_closed_loop
    from sim_plant.scenario import load_scenario

    seen: list[tuple[float, float, float, float]] = []  # recorded x, y; A T (targets) x, y
    real_applied = mpc.applied

    def spy(state, a, targets) -> None:
        real_applied(state, a, targets)
        t = np.array(targets)
        fa = np.array(a) @ t
        seen.append((state.f_hist[-1, 0], state.f_hist[-1, 1], fa[0], fa[1]))

    demands: list[np.ndarray] = []
    real_force = mpc.force

    def force_spy(x):
        f = real_force(x)
        demands.append(np.array(f))
        return f

    monkeypatch.setattr(mpc, "LAW", mpc.LAW._replace(applied=spy, force=force_spy))
    monkeypatch.setattr(
        "ppcdm_ctrl.control.controller.law_by_name",
        lambda name: mpc.LAW if name == "mpc" else _law_by_name(name),
    )
    sc = load_scenario("table4-5deg").model_copy(update={"duration_s": 2.0})
    run = run_closed_loop(RIG.model_copy(update={"controller": C}), sc, "mpc")
    assert isinstance(run.controller, Ctl)
    assert [t for t in run.transitions if t.target.name == "ACTIVE"]
    rec = np.array(seen)
    assert rec.shape[0] == len(demands) > 100
    np.testing.assert_allclose(rec[:, :2], rec[:, 2:], rtol=1e-12, atol=1e-9)
    # the first ACTIVE tick: ramp weight 0, the targets pull no net force; the demand does
    first = np.hypot(*demands[0])
    assert first > 5.0 and np.hypot(*rec[0, :2]) < 0.05 * first
    # over the first half of the ramp (weights 0-0.5) the targets pull well under the demand
    dem = np.hypot(*np.array(demands[:10]).T)
    assert np.hypot(*rec[:10, :2].T).sum() < 0.5 * dem.sum()


def test_mpc_stays_active_with_20_ms_more_sensor_delay() -> None:
    """Every sensor 20 ms later than the config says (robustness case delay+20ms): with the
    plan started latency_s ahead the loop stays ACTIVE without a slack cable; without it
    (latency_s 0) it went SAFE on a slack cable after 3.3 s of sea-state-2."""
    from ppcdm_ctrl.tools.offline import run_closed_loop
    from sim_plant.scenario import load_scenario

    sc = load_scenario("sea-state-2").model_copy(update={"duration_s": 6.0})
    doc = RIG.model_dump()
    for name in ("swing_angle", "load_cell", "ship_motion", "crane_encoder"):
        doc["sensors"][name]["delay_s"] += 0.020
    plant = type(RIG).model_validate(doc)
    rig = RIG.model_copy(update={"controller": C})
    run = run_closed_loop(rig, sc, "mpc", plant_rig=plant)
    entered = [t.t_s for t in run.transitions if t.target.name == "ACTIVE"]
    assert entered and entered[0] < 1.0  # it did engage, early in the run
    assert not [t for t in run.transitions if t.source.name == "ACTIVE"]
    assert run.controller.supervisor.state.name == "ACTIVE"  # and is still engaged at the end
    ix = TRUTH_INDEX
    active = run.record[run.record[:, ix["t_s"]] >= entered[0]]
    tens = active[:, [ix["T1_N"], ix["T2_N"], ix["T3_N"]]]
    assert tens.min() > LIM.t_min_n and active[:, ix["T_lift_N"]].min() > 0.1 * RIG.weight_n
    assert np.ptp(active[:, ix["theta_x_rad"]]) < np.radians(0.5)


def test_the_config_section_is_validated() -> None:
    with pytest.raises(ValidationError, match="horizon_steps"):
        Mpc(horizon_steps=1)
    with pytest.raises(ValidationError, match="deck_prediction"):
        Mpc(deck_prediction="fourier")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="long_step_s"):
        Mpc(step_s=0.1, long_step_s=0.05)
    with pytest.raises(ValidationError, match="short_steps"):
        Mpc(short_steps=12, horizon_steps=10)
    with pytest.raises(ValidationError, match="harmonic_min_period_s"):
        Mpc(harmonic_min_period_s=10.0, harmonic_max_period_s=5.0)
    with pytest.raises(ValidationError, match="lift_margin"):
        Mpc(lift_margin=1.0)
    with pytest.raises(ValidationError, match="latency_s"):
        Mpc(latency_s=-0.01)
    # the latency window is whole ticks: 2 ms at 200 Hz is refused, not rounded to none
    with pytest.raises(ValidationError, match=r"controller\.mpc\.latency_s 0\.002 must be a whole"):
        Controller(law="mpc", rate_hz=200.0, mpc=Mpc(latency_s=0.002))
    with pytest.raises(ValidationError, match=r"controller\.mpc\.latency_s 0\.025"):
        Controller(law="mpc", rate_hz=100.0)
    assert Controller(law="hold", rate_hz=100.0).mpc.latency_s == 0.025  # mpc not in use
    assert (
        Controller(law="mpc", rate_hz=1000.0, mpc=Mpc(latency_s=0.007)).mpc.latency_ticks(1000.0)
        == 7
    )
    # a run that picks mpc over a rig file's other law: refused when the law is built
    hold_100 = Controller(law="hold", rate_hz=100.0)
    with pytest.raises(ValueError, match=r"controller\.mpc\.latency_s"):
        mpc.MpcState(LawInputs(M, G, hold_100))
    assert Mpc.model_fields["step_s"].description


def test_mpc_reduces_the_swing_against_none_in_a_short_run() -> None:
    from ppcdm_ctrl.tools.offline import run_closed_loop
    from sim_plant.run import run_scenario
    from sim_plant.scenario import load_scenario

    sc = load_scenario("table4-5deg").model_copy(update={"duration_s": 4.0})
    free = run_scenario(RIG, sc).record
    # the largest solve budget: a loaded machine's pre-emption is no time-out of the law here
    rig = RIG.model_copy(update={"controller": C})
    run = run_closed_loop(rig, sc, "mpc")
    ix = TRUTH_INDEX

    def pp(rec: np.ndarray) -> float:
        late = rec[rec[:, ix["t_s"]] >= 1.0]
        return float(np.ptp(late[:, ix["theta_x_rad"]]) + np.ptp(late[:, ix["theta_y_rad"]]))

    assert pp(run.record) < 0.2 * pp(free)
    tens = run.record[:, [ix["T1_N"], ix["T2_N"], ix["T3_N"]]]
    assert tens.min() > 0.0 and tens.max() < LIM.t_max_n
    counts = run.controller.law_counts
    assert counts["solver_failed"] == 0
    assert counts["solved"] + counts["fallback"] > 0.9 * (4.0 * C.rate_hz - 40)  # every tick


@pytest.mark.slow
@pytest.mark.parametrize(("name", "angle"), [("table4-10deg", 0.95), ("sea-state-2", 0.95),
                                             ("push", 0.93)])  # fmt: skip
def test_mpc_meets_the_targets_in_a_whole_scenario(name: str, angle: float) -> None:
    """The whole scenario on the direct backend: the angle reduction (>= 95 %; the push, its y
    swing: 93.9 % through the bus with the plan started latency_s ahead, 95.7 % with latency_s
    0 (docs/control.md, the predictive law), hold 86.7 %, so 93 % here, as a tick that times
    out uses hold) and >= 99 % space against the crane without the cables; no slack, none over
    t_max; it engages and stays ACTIVE."""
    from ppcdm_ctrl.tools.offline import run_closed_loop
    from sim_plant.metrics import add_reductions, compute_metrics
    from sim_plant.run import run_scenario
    from sim_plant.scenario import load_scenario

    sc = load_scenario(name)
    base = run_scenario(RIG, sc).metrics
    run = run_closed_loop(RIG, sc, "mpc")
    m = dict(compute_metrics(run.record, RIG.weight_n, True, t_from_s=sc.metrics_from_s))
    add_reductions(base, m)
    assert m["eta_theta_y"] >= angle
    if name != "push":  # no x swing and no swing space without the cables there
        assert m["eta_theta_x"] >= angle and m["eta_space"] >= 0.99
    assert m["slack_events"] == 0
    assert m["cable_tension_max_n"] < LIM.t_max_n
    assert [t for t in run.transitions if t.target.name == "ACTIVE"]  # it did engage
    assert not [t for t in run.transitions if t.source.name == "ACTIVE"]
    assert run.controller.supervisor.state.name == "ACTIVE"


@pytest.mark.slow
def test_the_mpc_overlay_meets_the_push_and_keeps_20_ms_more_delay_active() -> None:
    """config/mpc.yaml (the deck-driven estimate with its disturbance state, latency_s 0;
    docs/control.md, the loop's latency): the push's y swing reduced by >= 94.5 % (95.5 %
    measured; a tick that times out uses hold), and with every sensor 20 ms later than the
    config knows sea-state-2 (30 s) stays ACTIVE, without slack, >= 95 % (rig.yaml's
    constant-velocity estimate with latency_s 0 ends there in SAFE at -488 % in θx)."""
    from ppcdm_ctrl.model.config_loader import load_model
    from ppcdm_ctrl.model.params import Rig
    from ppcdm_ctrl.tools.offline import run_closed_loop
    from sim_plant.metrics import add_reductions, compute_metrics
    from sim_plant.run import run_scenario
    from sim_plant.scenario import load_scenario

    rig = load_rig(Path(__file__).resolve().parents[3] / "config" / "mpc.yaml")
    sc = load_scenario("push")
    base = run_scenario(rig, sc).metrics
    run = run_closed_loop(rig, sc, "mpc")
    m = dict(compute_metrics(run.record, rig.weight_n, True, t_from_s=sc.metrics_from_s))
    add_reductions(base, m)
    assert m["eta_theta_y"] >= 0.945
    assert run.controller.estimator.rejected == 0  # the gate lets the push's samples in
    doc = rig.model_dump()
    for name in ("swing_angle", "load_cell", "ship_motion", "crane_encoder"):
        doc["sensors"][name]["delay_s"] += 0.020
    plant = load_model(Rig, "mpc.yaml, sensors 20 ms later", doc)
    sc2 = load_scenario("sea-state-2").model_copy(update={"duration_s": 30.0})
    late = run_closed_loop(rig, sc2, "mpc", plant_rig=plant)
    m2 = dict(compute_metrics(late.record, plant.weight_n, True, t_from_s=0.0))
    add_reductions(run_scenario(plant, sc2).metrics, m2)
    assert m2["eta_theta_x"] >= 0.95 and m2["eta_theta_y"] >= 0.95  # 97.6 / 98.0 % measured
    assert late.controller.supervisor.state.name == "ACTIVE"
    assert not [t for t in late.transitions if t.source.name == "ACTIVE"]
    assert m2["slack_events"] == 0 and m2["lift_slack_events"] == 0
