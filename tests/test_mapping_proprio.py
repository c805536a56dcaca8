"""Proprioceptive metrics (eqs. 5-8) against analytic cases, and Pinocchio vs MuJoCo."""

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from scout_env.mapping import (GlobalGridMap, ProprioceptiveEstimator, ProprioConfig, ProprioSample,
                               attribute_step, com_state, cost_of_transport, gravito_inertial_acceleration,
                               joint_power, load_pinocchio_model, mujoco_to_pinocchio_state,
                               proprio_traversability, slip_deviation, slip_events, stability_margin,
                               stability_margin_numpy)

GO2 = Path(__file__).resolve().parents[1] / "assets" / "go2.xml"
G_MOON = np.array([0.0, 0.0, -1.62])
FEET = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")


def _rect(a, b, z=0.0):
    return np.array([[a, b, z], [a, -b, z], [-a, b, z], [-a, -b, z]])


# --- slip (eq. 5) ----------------------------------------------------------------------------


def test_slip_event_needs_both_deviations():
    dv, dp = slip_deviation([[0.2, 0, 0], [0.2, 0, 0], [0.01, 0, 0], [0.2, 0, 0]],
                            [[0.05, 0, 0], [0.005, 0, 0], [0.05, 0, 0], [0.05, 0, 0]], np.zeros((4, 3)), v_ref=0.5)
    np.testing.assert_allclose(dv, [0.4, 0.4, 0.02, 0.4])
    np.testing.assert_allclose(dp, [0.05, 0.005, 0.05, 0.05])
    flags = slip_events(dv, dp, [True, True, True, False], eps_v=0.1, eps_p=0.02)
    # foot 0 slides; 1 moves fast but has not gone far; 2 crept far but slowly; 3 is in swing
    assert flags.tolist() == [True, False, False, False]


def _home_state():
    m = mujoco.MjModel.from_xml_path(str(GO2))
    d = mujoco.MjData(m)
    d.qpos[:] = 0.0
    d.qpos[2] = 0.27
    d.qpos[3] = 1.0
    d.qpos[7:] = [0.0, 0.9, -1.8] * 4
    mujoco.mj_forward(m, d)
    feet = np.array([d.site(n).xpos for n in FEET])
    return m, d, feet


def _sample(d, feet, contact, foot_vel=None, qacc=None, dt=0.02, torque=None, joint_vel=None, qpos=None):
    return ProprioSample(joint_vel=np.zeros(12) if joint_vel is None else joint_vel,
                         joint_torque=np.zeros(12) if torque is None else torque,
                         foot_pos_world=feet, foot_vel_world=np.zeros((4, 3)) if foot_vel is None else foot_vel,
                         foot_contact=np.asarray(contact, dtype=bool), qpos=d.qpos.copy() if qpos is None else qpos,
                         qvel=np.zeros(18), qacc=np.zeros(18) if qacc is None else qacc, dt=dt, gravity=G_MOON)


def test_estimator_slip_trace_with_and_without_slip():
    _, d, feet0 = _home_state()
    est = ProprioceptiveEstimator()
    dt = 0.02
    # 0.5 s standing still: no slip anywhere
    for _ in range(25):
        step = est.update(_sample(d, feet0, [True] * 4, dt=dt))
        assert not step.slip.any() and step.slip_ratio == 0.0
    # FL slides at 0.3 m/s (Delta V = 0.6 > 0.1): slip once it is 2 cm from touchdown (t > 0.067 s)
    flagged = []
    for k in range(1, 16):
        feet = feet0.copy()
        feet[0, 0] += 0.3 * k * dt
        vel = np.zeros((4, 3))
        vel[0, 0] = 0.3
        step = est.update(_sample(d, feet, [True] * 4, foot_vel=vel, dt=dt))
        flagged.append(bool(step.slip[0]))
        assert not step.slip[1:].any()
        assert step.slip_ratio == (0.25 if step.slip[0] else 0.0)
    assert flagged == [0.3 * k * dt > 0.02 for k in range(1, 16)]
    # lift-off and new touchdown 10 cm further: the displacement restarts from the new contact
    est.update(_sample(d, feet, [False, True, True, True], dt=dt))
    feet[0, 0] += 0.1
    step = est.update(_sample(d, feet, [True] * 4, foot_vel=vel, dt=dt))
    assert step.delta_p[0] == 0.0 and not step.slip[0]


# --- CoT (eq. 6) -----------------------------------------------------------------------------


def test_cot_constant_trace_exact():
    t = 1000
    dt = 0.01  # 10 s
    tau = np.full((t, 12), 2.0)
    qd = np.full((t, 12), -3.0)  # braking: negative power on every joint
    m, g, dist = 15.2064, 1.62, 5.0
    assert cost_of_transport(tau, qd, dt, m, g, dist) == pytest.approx(12 * 6.0 * 10.0 / (m * g * dist))
    assert cost_of_transport(tau, qd, dt, m, g, dist, power="positive") == 0.0


def test_cot_sinusoid_trace():
    # tau = A sin wt, qdot = B cos wt: |tau qdot| = AB/2 |sin 2wt| averages AB/pi, its positive part AB/(2 pi)
    a, b, w = 10.0, 4.0, 2 * math.pi  # 1 s period
    t = np.arange(0, 20.0, 1e-4)
    tau = np.zeros((t.size, 12))
    qd = np.zeros((t.size, 12))
    tau[:, 3] = a * np.sin(w * t)
    qd[:, 3] = b * np.cos(w * t)
    m, g, dist = 15.2064, 1.62, 4.0
    expect_abs = a * b / math.pi * 20.0 / (m * g * dist)
    assert cost_of_transport(tau, qd, 1e-4, m, g, dist) == pytest.approx(expect_abs, rel=1e-4)
    assert cost_of_transport(tau, qd, 1e-4, m, g, dist, power="positive") == pytest.approx(expect_abs / 2, rel=1e-4)
    with pytest.raises(ValueError, match="distance"):
        cost_of_transport(tau, qd, 1e-4, m, g, 0.0)
    with pytest.raises(ValueError, match="power"):
        joint_power(tau, qd, power="net")


def test_estimator_windowed_cot():
    m, d, feet = _home_state()
    cfg = ProprioConfig(cot_window_s=1.0)
    est = ProprioceptiveEstimator(cfg)
    dt, v = 0.01, 0.4  # base moves at 0.4 m/s with 12 joints at 1.5 N m x 2 rad/s = 36 W
    qpos = d.qpos.copy()
    cots = []
    for k in range(300):
        qpos[0] = v * k * dt
        step = est.update(_sample(d, feet, [True] * 4, dt=dt, qpos=qpos.copy(), torque=np.full(12, 1.5),
                                  joint_vel=np.full(12, 2.0)))
        cots.append(step.cot)
        assert step.power == pytest.approx(36.0)
    mass = est.model_mass
    assert mass == pytest.approx(float(m.body_subtreemass[1]), rel=1e-9)  # Pinocchio's model = MuJoCo's
    # the first sample has no previous position; a full window covers 1 s of power and
    # 0.4 m of path: CoT = 36 / (m g v)
    assert cots[-1] == pytest.approx(36.0 / (mass * 1.62 * v), rel=1e-9)
    assert math.isnan(cots[0])  # no distance yet
    assert est.cot_total == pytest.approx(36.0 * 3.0 / (mass * 1.62 * v * 2.99), rel=1e-9)


def test_a_stand_up_elsewhere_is_not_read_as_slip_or_as_a_walked_jump():
    _, d, feet = _home_state()
    est = ProprioceptiveEstimator(ProprioConfig(cot_window_s=1.0))
    qpos = d.qpos.copy()
    work = dict(torque=np.full(12, 1.5), joint_vel=np.full(12, 2.0))  # 36 W
    for k in range(50):  # walking at 0.4 m/s, all feet in stance
        qpos[0] = 0.4 * k * 0.02
        est.update(_sample(d, feet, [True] * 4, qpos=qpos.copy(), **work))
    energy, dist = est.energy_total, est.distance_total
    # stood up 5 m away, feet in contact again: the same contacts seen without the break read as 5 m slides
    moved, qpos2 = feet + [5.0, 0.0, 0.0], qpos.copy()
    qpos2[0] += 5.0
    est.break_continuity()
    step = est.update(_sample(d, moved, [True] * 4, qpos=qpos2, **work))
    assert not step.slip.any() and (step.delta_p == 0.0).all()
    assert math.isnan(step.cot)  # a new window: no distance walked yet, none jumped
    assert est.distance_total == dist and est.energy_total == pytest.approx(energy + 36.0 * 0.02)
    for k in range(1, 51):  # the window refills with what is walked from the new place
        qpos2[0] += 0.4 * 0.02
        step = est.update(_sample(d, moved, [True] * 4, qpos=qpos2.copy(), **work))
    assert step.cot == pytest.approx(36.0 / (est.model_mass * 1.62 * 0.4), rel=1e-9)


# --- GIA and stability (eq. 7) ---------------------------------------------------------------


def test_gia_static_is_gravity():
    np.testing.assert_allclose(gravito_inertial_acceleration(G_MOON, [0.0, 0.0, 0.0]), G_MOON)
    np.testing.assert_allclose(gravito_inertial_acceleration(G_MOON, [0.5, 0.0, 0.2]), [-0.5, 0.0, -1.82])


def test_static_rectangle_margin_is_half_shorter_side():
    assert stability_margin([0, 0, 0.25], G_MOON, _rect(0.2, 0.15)) == pytest.approx(0.15)
    assert stability_margin([0, 0, 0.25], [0, 0, -9.81], _rect(0.1, 0.3, z=0.4)) == pytest.approx(0.1)
    # CoM off-centre by 5 cm in y
    assert stability_margin([0, 0.05, 0.25], G_MOON, _rect(0.2, 0.15)) == pytest.approx(0.10)


def test_tilted_gia_shifts_the_margin():
    h, g = 0.25, 1.62
    com = [0.0, 0.0, h]
    for ax, ay in ((0.5, 0.0), (0.0, 0.3), (-0.8, 0.2)):
        a_gia = gravito_inertial_acceleration(G_MOON, [ax, ay, 0.0])
        px, py = -ax * h / g, -ay * h / g  # GIA line hits the ground here
        expect = min(0.2 - abs(px), 0.15 - abs(py))
        assert stability_margin(com, a_gia, _rect(0.2, 0.15)) == pytest.approx(expect, rel=1e-9)
    # accelerating hard enough puts the point outside: negative distance to the polygon
    a_gia = gravito_inertial_acceleration(G_MOON, [2.0, 0.0, 0.0])
    assert stability_margin(com, a_gia, _rect(0.2, 0.15)) == pytest.approx(-(2.0 * h / g - 0.2), rel=1e-9)


def test_margin_on_tilted_support_plane():
    th = math.radians(20.0)
    # feet on a plane pitched about y; in-plane half-lengths a (along the slope) and b
    a, b = 0.2, 0.15
    feet = np.array([[sx * a * math.cos(th), sy * b, sx * a * math.sin(th)] for sx in (1, -1) for sy in (1, -1)])
    # vertical GIA through the CoM above the plane centre: hits the centre, margin = min(a, b)
    assert stability_margin([0.0, 0.0, 0.3], G_MOON, feet) == pytest.approx(0.15, rel=1e-9)
    # CoM shifted 0.1 m downhill (horizontal): along the plane that is 0.1 / cos(th)
    assert stability_margin([-0.1, 0.0, 0.3], G_MOON, feet) == pytest.approx(a - 0.1 / math.cos(th), rel=1e-9)
    # degenerate supports give NaN
    assert math.isnan(stability_margin([0, 0, 0.3], G_MOON, feet[:2]))
    assert math.isnan(stability_margin([0, 0, 0.3], G_MOON, [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]]))


def test_margin_kernel_matches_numpy_reference():
    rng = np.random.default_rng(11)
    n_out = 0
    for trial in range(300):
        k = 3 + trial % 3  # 3, 4 and 5 support points
        pts = np.column_stack([rng.uniform(-0.3, 0.3, (k, 2)), rng.normal(0.0, 0.05, k)])
        com = np.array([*rng.uniform(-0.2, 0.2, 2), 0.3])
        a_gia = gravito_inertial_acceleration(G_MOON, rng.normal(0.0, 0.8, 3))
        got = stability_margin(com, a_gia, pts)
        ref = stability_margin_numpy(com, a_gia, pts)
        assert got == pytest.approx(ref, rel=1e-9, abs=1e-12), (trial, got, ref)
        n_out += got < 0
    assert 30 < n_out < 270  # both inside and outside cases were exercised


def test_estimator_home_pose_margin_and_trot_window():
    _, d, feet = _home_state()
    est = ProprioceptiveEstimator()
    step = est.update(_sample(d, feet, [True] * 4))
    # the home feet form an axis-aligned rectangle (front / rear x, left / right y pairwise equal), so with gravity
    # straight down the margin is the CoM's distance to its nearest side (CoM from MuJoCo, not Pinocchio)
    fx, fy = np.sort(feet[:, 0]), np.sort(feet[:, 1])
    assert fx[1] - fx[0] < 1e-6 and fx[3] - fx[2] < 1e-6 and fy[1] - fy[0] < 1e-6 and fy[3] - fy[2] < 1e-6
    cx, cy = d.subtree_com[1][:2]
    rect = min(fx[3] - cx, cx - fx[0], fy[3] - cy, cy - fy[0])
    assert step.margin == pytest.approx(rect, abs=1e-6) and rect == pytest.approx(0.142, abs=1e-3)
    assert step.gamma_bar == 1.0 and step.t_p == 1.0 and step.n_support == 4
    np.testing.assert_allclose(step.gia, G_MOON, atol=1e-12)
    # trot: diagonal pairs alternate every 0.25 s; the 0.5 s window keeps all four feet
    est = ProprioceptiveEstimator()
    pairs = ([True, False, False, True], [False, True, True, False])
    steps = [est.update(_sample(d, feet, pairs[(k // 25) % 2], dt=0.01)) for k in range(100)]
    assert all(s.n_support == 4 and s.margin == pytest.approx(rect, abs=1e-6) for s in steps[25:])
    assert all(s.n_support == 2 and math.isnan(s.margin) and math.isnan(s.t_p) for s in steps[:25])
    # three feet down: their triangle only, even right after the fourth lifted
    step = est.update(_sample(d, feet, [True, True, True, False], dt=0.01))
    assert step.n_support == 3
    assert step.margin == pytest.approx(stability_margin(step.com, step.gia, feet[:3]), rel=1e-12)
    assert step.margin < 0.142 - 0.01
    short = ProprioceptiveEstimator(ProprioConfig(support_window_s=0.05))
    steps = [short.update(_sample(d, feet, pairs[(k // 25) % 2], dt=0.01)) for k in range(100)]
    # 4 feet only for the 0.05 s (5 steps) after each of the 3 pair swaps
    assert sum(np.isfinite(s.margin) for s in steps) == 15


def test_gia_uses_the_low_passed_com_acceleration():
    _, d, feet = _home_state()
    dt, tau, a_x = 0.02, 0.25, 3.0
    alpha = dt / (tau + dt)
    push = np.zeros(18)
    push[0] = a_x  # base linear acceleration, no velocity: every point of the body (and its CoM) gets it
    est = ProprioceptiveEstimator(ProprioConfig(com_acc_filter_s=tau))
    est.update(_sample(d, feet, [True] * 4, dt=dt))
    spike = est.update(_sample(d, feet, [True] * 4, qacc=push, dt=dt))
    after = est.update(_sample(d, feet, [True] * 4, dt=dt))
    assert spike.com_acc[0] == pytest.approx(alpha * a_x, rel=1e-9)  # a one-step impact is damped to alpha
    assert after.com_acc[0] == pytest.approx((1 - alpha) * alpha * a_x, rel=1e-9)
    np.testing.assert_allclose(spike.gia, G_MOON - spike.com_acc, atol=1e-12)
    assert spike.margin == pytest.approx(stability_margin(spike.com, spike.gia, feet), rel=1e-12)
    # a held acceleration: the step response 1 - (1 - alpha)^n of a first-order filter
    est.reset()
    held = [est.update(_sample(d, feet, [True] * 4, qacc=push, dt=dt)) for _ in range(30)]
    assert held[0].com_acc[0] == pytest.approx(a_x, rel=1e-9)  # the filter starts at the first sample
    est.reset()
    est.update(_sample(d, feet, [True] * 4, dt=dt))
    held = [est.update(_sample(d, feet, [True] * 4, qacc=push, dt=dt)) for _ in range(30)]
    assert held[-1].com_acc[0] == pytest.approx(a_x * (1 - (1 - alpha) ** 30), rel=1e-9)
    # 0 = the raw acceleration (eq. 7 on the instantaneous value): the unfiltered spike tilts the GIA so far
    # back (0.25 m CoM height x 3 / 1.62) that its point leaves the polygon; low-passed it stays inside
    raw = ProprioceptiveEstimator(ProprioConfig(com_acc_filter_s=0.0))
    raw.update(_sample(d, feet, [True] * 4, dt=dt))
    step = raw.update(_sample(d, feet, [True] * 4, qacc=push, dt=dt))
    assert step.com_acc[0] == pytest.approx(a_x, rel=1e-9)
    assert step.margin < -0.2 and spike.margin == pytest.approx(0.142, abs=1e-4)
    with pytest.raises(ValueError, match="com_acc_filter_s must be >= 0, got -0.1"):
        ProprioConfig(com_acc_filter_s=-0.1)


def test_proprio_traversability_eq8():
    assert proprio_traversability(0.0, 1.0) == 1.0
    assert proprio_traversability(1.0, 0.0) == 0.0
    assert proprio_traversability(0.25, 0.5, w_s=0.6, w_g=0.4) == pytest.approx(0.6 * 0.75 + 0.4 * 0.5)
    assert math.isnan(proprio_traversability(np.nan, 0.5))
    with pytest.raises(ValueError, match="sum to 1"):
        proprio_traversability(0.0, 1.0, w_s=0.6, w_g=0.6)
    with pytest.raises(ValueError, match="w_s"):
        ProprioConfig(w_s=0.3, w_g=0.3)


def test_attribution_to_footprint_cells():
    _, d, feet = _home_state()
    est = ProprioceptiveEstimator()
    step = est.update(_sample(d, feet, [True, True, False, True]))
    assert step.footprint_xy.shape == (4, 2)  # base + 3 stance feet
    m = GlobalGridMap(extent=(-1.0, 1.0, -1.0, 1.0))
    st = attribute_step(m, step)
    assert st["traversability_proprio"].n_cells == 4
    assert st["cot"].n_nonfinite == 4  # no distance yet: CoT undefined, dropped and counted
    assert np.nansum(m["traversability_proprio"]) == pytest.approx(4 * step.t_p)
    assert m["slip"][10, 10] == 0.0  # base cell (0, 0)


# --- Pinocchio vs MuJoCo ---------------------------------------------------------------------


def _mj_com(m, qpos):
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    return d.subtree_com[1].copy()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pinocchio_com_matches_mujoco(seed):
    m = mujoco.MjModel.from_xml_path(str(GO2))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    d.qpos[:] = m.qpos0
    d.qpos[:3] = rng.normal(size=3)
    q4 = rng.normal(size=4)
    d.qpos[3:7] = q4 / np.linalg.norm(q4)
    d.qpos[7:] += rng.normal(scale=0.4, size=12)
    d.qvel[:] = rng.normal(scale=1.5, size=18)
    qacc = rng.normal(scale=2.0, size=18)
    mujoco.mj_forward(m, d)
    model = load_pinocchio_model()
    data = model.createData()
    q, v, a = mujoco_to_pinocchio_state(d.qpos, d.qvel, qacc)
    com, vcom, acom = com_state(model, data, q, v, a)
    np.testing.assert_allclose(com, d.subtree_com[1], atol=1e-9)
    # finite differences along q(t) = q0 (+) (v t + a t^2 / 2) in MuJoCo
    h = 1e-4
    qp, qm = d.qpos.copy(), d.qpos.copy()
    mujoco.mj_integratePos(m, qp, d.qvel * h + 0.5 * qacc * h * h, 1.0)
    mujoco.mj_integratePos(m, qm, -d.qvel * h + 0.5 * qacc * h * h, 1.0)
    cp, c0, cm = _mj_com(m, qp), _mj_com(m, d.qpos), _mj_com(m, qm)
    np.testing.assert_allclose(vcom, (cp - cm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(acom, (cp - 2 * c0 + cm) / h ** 2, atol=1e-4)
    # the conversion matters: treating MuJoCo's world-frame linear velocity as Pinocchio's
    # body-frame one gives a different CoM velocity
    q_bad = q.copy()
    v_bad = np.concatenate([d.qvel[:3], d.qvel[3:]])
    _, vcom_bad, _ = com_state(model, data, q_bad, v_bad, a)
    assert np.abs(vcom_bad - vcom).max() > 1e-3


def test_step_kernel_equals_the_reference_functions():
    """_contact_step_kernel (the estimator's per-step path) against eqs. 5, 7, 8 composed from the numpy functions."""
    from scout_env.mapping.proprio import _contact_step_kernel, normalized_stability, slip_ratio
    cfg = ProprioConfig()
    rng = np.random.default_rng(3)
    prev, touchdown = np.zeros(4, bool), np.full((4, 3), np.nan)
    last_pos, last_time = np.full((4, 3), np.nan), np.full(4, -np.inf)
    t = 0.0
    for _ in range(400):
        t += 0.02
        contact = rng.random(4) < 0.6
        pos = _rect(0.19, 0.13) + rng.normal(scale=0.03, size=(4, 3))
        vel = rng.normal(scale=0.08, size=(4, 3))
        com, gia = np.array([0.0, 0.0, 0.3]) + rng.normal(scale=0.02, size=3), G_MOON + rng.normal(scale=0.5, size=3)
        # reference, on copies of the state
        td = touchdown.copy()
        td[contact & ~prev] = pos[contact & ~prev]
        td[~contact] = np.nan
        dv, dp = slip_deviation(vel, pos, np.where(contact[:, None], td, pos), cfg.slip_v_ref)
        slip = slip_events(dv, dp, contact, cfg.eps_v, cfg.eps_p)
        lp, lt = last_pos.copy(), last_time.copy()
        lp[contact], lt[contact] = pos[contact], t
        recent = contact if contact.sum() >= 3 else lt >= t - cfg.support_window_s - 1e-12
        margin = stability_margin(com, gia, lp[recent])
        gamma = float(normalized_stability(margin, cfg.margin_ref))
        rho = slip_ratio(slip, contact)
        t_p = float(proprio_traversability(rho, gamma, cfg.w_s, cfg.w_g))
        got = _contact_step_kernel(contact, pos, vel, t, com, gia, prev, touchdown, last_pos, last_time, cfg.slip_v_ref,
                                   cfg.eps_v, cfg.eps_p, cfg.support_window_s, cfg.margin_ref, cfg.w_s, cfg.w_g)
        np.testing.assert_array_equal(got[0], slip)
        np.testing.assert_array_equal(got[1], dv)
        np.testing.assert_array_equal(got[2], dp)
        np.testing.assert_array_equal(np.array(got[3:]), np.array([rho, recent.sum(), margin, gamma, t_p]))
        np.testing.assert_array_equal(touchdown, td)
        np.testing.assert_array_equal(last_pos, lp)
        np.testing.assert_array_equal(prev, contact)


def test_spread_radius_credits_every_cell_within_it_and_none_beyond():
    from scout_env.mapping.proprio import spread_offsets

    assert spread_offsets(0.0).shape == (0, 2)
    m, d, feet = _home_state()
    base = d.qpos[:2].copy()
    plain = ProprioceptiveEstimator().update(_sample(d, feet, [True] * 4))
    step = ProprioceptiveEstimator(ProprioConfig(spread_radius_m=1.0)).update(_sample(d, feet, [True] * 4))
    np.testing.assert_array_equal(step.footprint_xy[: len(plain.footprint_xy)], plain.footprint_xy)  # the paper's first
    gm = GlobalGridMap(extent=(-3.0, 3.0, -3.0, 3.0), resolution=0.1)
    attribute_step(gm, step)
    known = np.isfinite(gm["traversability_proprio"])
    xc, yc = gm.cell_centers()
    dist = np.hypot(xc[None, :] - base[0], yc[:, None] - base[1])
    assert known[dist <= 1.0 - 0.05].all() and not known[dist > 1.0 + 0.08].any()
    with pytest.raises(ValueError, match="spread_radius_m"):
        ProprioConfig(spread_radius_m=-0.5)
