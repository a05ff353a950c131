"""The compiled flight software (engine/gnc/compiled_*.py) against the Python reference
(gnc/*.py, reference_flight_software.py) and against independent checks: scipy nnls / lsq_linear /
linprog / SLSQP for the mapping, DCM products for MRPs, finite differences for the rates."""

import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear, nnls

from propdyn.engine.compile import compile_model
from propdyn.engine.gnc import compiled_attitude as ca
from propdyn.engine.gnc import compiled_mapping as cm
from propdyn.engine.gnc import compiled_tick as ct
from propdyn.engine.gnc import feedback, references
from propdyn.engine.gnc.force_mapping import ThrusterForceMapping, uncontrollable_axes
from propdyn.engine.gnc.mrp import mrp_to_dcm
from propdyn.scenarios.load import load_scenario

from reference_flight_software import FlightSoftware, _HeldThrottles, _SaturationLog
from test_force_mapping import ASYM_G, ASYM_R, cube_corner_layout, slsqp_least_net_force, unit


def plan(D, G, available=None):
    P = D.shape[1]
    available = np.ones(P, bool) if available is None else available
    ut, fe = np.zeros((3, 2, P)), np.zeros((3, 2), bool)
    cm.plan_unit_thrusts(np.ascontiguousarray(D), np.ascontiguousarray(G), available, ut, fe)
    return ut, fe


def random_mrp(rng, n):
    s = rng.normal(size=(n, 3))
    return s * (rng.uniform(0.0, 1.0, n) / np.linalg.norm(s, axis=1))[:, None]


# ------------------------------------------------------------------------- NNLS

def test_nnls_matches_scipy_including_rank_deficient():
    rng = np.random.default_rng(3)
    for i in range(200):
        m, n = int(rng.integers(2, 15)), int(rng.integers(1, 12))
        A = rng.normal(size=(m, n))
        if i % 4 == 0 and n > 1:
            A[:, -1] = A[:, 0]  # two equal columns
        b = rng.normal(size=m)
        x, r = cm.nnls(A, b, 50 * n)
        xs, rs = nnls(A, b, maxiter=50 * n)
        assert x.min() >= 0.0
        assert r == pytest.approx(rs, abs=1e-9)  # the residual is unique, x maybe not
        if i % 4 and m >= n:  # full column rank: x is unique
            np.testing.assert_allclose(x, xs, atol=1e-9)
        # KKT, independent of scipy: gradient <= 0 on the zeros, = 0 on the positives
        grad = A.T @ (b - A @ x)
        assert np.all(grad <= 1e-9) and np.all(np.abs(grad[x > 0]) <= 1e-9)


# ------------------------------------------------------------------------- mapping

@pytest.mark.parametrize("layout", ["cube", "asymmetric", "tilted"])
def test_unit_plan_equals_python_reference(layout):
    if layout == "asymmetric":
        r, g = ASYM_R, unit(ASYM_G)
    else:
        r, g = cube_corner_layout()
        if layout == "tilted":  # the detumble Monte Carlo's out-of-plane tilts (< 0.1 deg)
            g = unit(g + np.array([0, 0, 1.0]) * np.random.default_rng(2).normal(0, 4e-4, (8, 1)))
    m = ThrusterForceMapping(r, g, 10.0)
    ut, fe = plan(m.D, m.G)
    assert fe.all()
    np.testing.assert_allclose(ut, m.unit_thrust, atol=1e-9)
    for h in range(3):
        for j, s in enumerate((1.0, -1.0)):
            np.testing.assert_allclose(m.D @ ut[h, j], s * np.eye(3)[h], atol=1e-10)


def test_unit_plan_is_the_least_net_force_on_random_layouts():
    """Independent of the reference: torque exact, F >= 0, |G F| equal to SLSQP's minimum."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(30):
        P = int(rng.integers(4, 11))
        r, g = rng.uniform(-1, 1, (P, 3)), unit(rng.normal(size=(P, 3)))
        D, G = np.cross(r, g).T, g.T
        ut, fe = plan(D, G)
        for h in range(3):
            for j, s in enumerate((1.0, -1.0)):
                b = s * np.eye(3)[h]
                lp = linprog(np.zeros(P), A_eq=D, b_eq=b, bounds=(0, None), method="highs")
                assert fe[h, j] == (lp.status == 0)
                if fe[h, j]:
                    F = ut[h, j]
                    assert F.min() >= 0.0
                    np.testing.assert_allclose(D @ F, b, atol=1e-9)
                    scale = np.max(np.linalg.norm(D, axis=0))
                    best = slsqp_least_net_force(D / scale, G, b / scale)  # same F: D F = b
                    assert np.linalg.norm(G @ F) <= best + 1e-6
                    checked += 1
    assert checked > 40


def test_masked_thruster_is_replanned_with_the_remaining_ones():
    """A thruster taken out: the plan equals the Python mapping built on the others alone,
    with zero thrust on the taken one; taking out more leaves axes uncontrollable, as
    force_mapping.uncontrollable_axes says."""
    r, g = cube_corner_layout()
    m = ThrusterForceMapping(r, g, 10.0)
    for k in range(8):
        keep = np.arange(8) != k
        ut, fe = plan(m.D, m.G, keep)
        ref = ThrusterForceMapping(r[keep], g[keep], 10.0)
        assert fe.all()
        np.testing.assert_allclose(ut[:, :, keep], ref.unit_thrust, atol=1e-9)
        assert np.all(ut[:, :, k] == 0.0)
    keep = np.array([1, 1, 1, 1, 1, 1, 0, 0], bool)  # acs7, acs8 out: x and y lost
    ut, fe = plan(m.D, m.G, keep)
    bad = uncontrollable_axes(r[keep], g[keep])
    assert 0 < len(bad) < 3
    for h in range(3):
        assert fe[h].all() == (h not in bad)


def test_scaled_saturation_equals_python_reference():
    rng = np.random.default_rng(7)
    for r, g, fmax in ((*cube_corner_layout(), 2.0), (ASYM_R, unit(ASYM_G), 5.0)):
        m = ThrusterForceMapping(r, g, fmax)
        ut, fe = plan(m.D, m.G)
        avail = np.ones(len(r), bool)
        n_sat = 0
        for _ in range(100):
            u = rng.normal(size=3) * rng.choice([0.1, 1.0, 10.0])
            F = np.zeros(len(r))
            f, over = cm.map_torque(u, m.D, m.G, m.max_thrust, avail, ut, fe, cm.SATURATE_SCALE, F)
            np.testing.assert_allclose(F, m.thrust(u), atol=1e-9)
            n_sat += f < 1.0
            assert over == (f < 1.0)
        assert n_sat > 10


def test_torque_priority_is_the_bounded_least_squares_solution():
    """Saturated requests: the box QP equals scipy's BVLS on the same objective, delivers at
    least the torque of the scaled vector's, and never exceeds a limit; unsaturated requests
    are mapped exactly as the reference does."""
    rng = np.random.default_rng(9)
    r, g = cube_corner_layout()
    g = unit(g + np.array([0, 0, 1.0]) * rng.normal(0, 4e-4, (8, 1)))  # tilted: run-2-like
    fmax = np.full(8, 10.0)
    m = ThrusterForceMapping(r, g, fmax)
    ut, fe = plan(m.D, m.G)
    avail = np.ones(8, bool)
    s2 = np.max(np.sum(m.D ** 2, axis=0))
    w = np.sqrt(cm.QP_TIE_WEIGHT * s2)
    M = np.vstack([m.D, w * m.G, w * np.eye(8)])
    n_sat = 0
    for _ in range(60):
        u = rng.normal(size=3) * rng.choice([1.0, 10.0, 30.0])
        F = np.zeros(8)
        f, over = cm.map_torque(u, m.D, m.G, fmax, avail, ut, fe, cm.TORQUE_PRIORITY, F)
        if not np.isnan(f):
            np.testing.assert_allclose(F, m.thrust(u), atol=1e-9)
            assert not over
            continue
        n_sat += 1
        assert over
        assert F.min() >= 0.0 and np.all(F <= fmax + 1e-12)
        ref = lsq_linear(M, np.concatenate([u, np.zeros(11)]), bounds=(0, fmax),
                         method="bvls", tol=1e-14, lsmr_tol=None)
        cost = lambda x: np.sum((M @ x - np.concatenate([u, np.zeros(11)])) ** 2)  # noqa: E731
        assert cost(F) <= cost(ref.x) + 1e-9 * (1 + cost(ref.x))
        scaled = m.thrust(u)
        assert np.linalg.norm(m.D @ F - u) <= np.linalg.norm(m.D @ scaled - u) + 1e-9
    assert n_sat > 20


def test_torque_priority_on_an_uncontrollable_remainder():
    """With thrusters masked so an axis is lost, the request still gets the best torque the
    rest can give (box QP), zero on the masked ones."""
    r, g = cube_corner_layout()
    m = ThrusterForceMapping(r, g, 10.0)
    keep = np.array([1, 1, 1, 1, 1, 1, 0, 0], bool)
    ut, fe = plan(m.D, m.G, keep)
    assert not fe.all()
    u = np.array([3.0, -4.0, 2.0])
    for mode in (cm.SATURATE_SCALE, cm.TORQUE_PRIORITY):
        F = np.zeros(8)
        cm.map_torque(u, m.D, m.G, m.max_thrust, keep, ut, fe, mode, F)
        assert np.all(F[~keep] == 0.0) and F.min() >= 0.0
        ref = lsq_linear(m.D[:, keep], u, bounds=(0, 10.0), method="bvls", tol=1e-14)
        assert np.linalg.norm(m.D @ F - u) == pytest.approx(np.linalg.norm(m.D[:, keep] @ ref.x - u),
                                                             abs=1e-6)


# ------------------------------------------------------------------------- attitude

def test_tracking_errors_against_dcm_products_and_python():
    rng = np.random.default_rng(1)
    sB, sR = random_mrp(rng, 300), random_mrp(rng, 300)
    sB[:20] *= 1.0 / np.linalg.norm(sB[:20], axis=1)[:, None]  # |sigma| = 1 exactly
    for b, rr in zip(sB, sR):
        w, wr = rng.normal(size=3), rng.normal(size=3)
        s, e = ca.tracking_errors(b, w, rr, wr)
        sp, ep = feedback.tracking_errors(b, w, rr, wr)
        np.testing.assert_allclose(s, sp, atol=1e-12)
        np.testing.assert_allclose(e, ep, atol=1e-12)
        assert s @ s <= 1.0 + 1e-12
        np.testing.assert_allclose(mrp_to_dcm(s), mrp_to_dcm(b) @ mrp_to_dcm(rr).T, atol=1e-12)


def test_feedback_and_torque_limit_match_python():
    rng = np.random.default_rng(4)
    for _ in range(200):
        s, w = random_mrp(rng, 1)[0], rng.normal(size=3)
        K, P = rng.uniform(1, 50), rng.uniform(1, 100, 3)
        lim = rng.choice([np.inf, 0.0, 1.0, 20.0])
        u = ca.mrp_feedback(s, w, K, P, lim)
        up = feedback.mrp_feedback(s, w, K, P, None if np.isinf(lim) else lim)
        np.testing.assert_allclose(u, up, atol=1e-12)
        assert np.all(np.abs(u) <= lim + 1e-12)


def _frame_rate_by_finite_differences(frame, r, v, a, j, dt=1e-4):
    """omega_RN_N from [RN](t +- dt) along r(t) = r + v t + a t^2/2 + j t^3/6:
    [RN]' = -[w_R~][RN], omega_N = [RN]^T w_R."""
    def at(t):
        return frame(r + v * t + a * t * t / 2 + j * t ** 3 / 6, v + a * t + j * t * t / 2, a + j * t)
    C = [mrp_to_dcm(at(t)[0]) for t in (-dt, dt)]
    RN = mrp_to_dcm(at(0.0)[0])
    Wt = -((C[1] - C[0]) / (2 * dt)) @ RN.T
    return RN.T @ np.array([Wt[2, 1], Wt[0, 2], Wt[1, 0]])


@pytest.mark.parametrize("name", ["velocity", "nadir"])
def test_orbit_frames_match_python_and_finite_differences(name):
    rng = np.random.default_rng(6)
    frame = ca.velocity_aligned if name == "velocity" else ca.hill_frame
    py = references.velocity_aligned if name == "velocity" else references.hill_frame
    for _ in range(30):
        r, v = rng.normal(size=3) * 7e6, rng.normal(size=3) * 7e3
        a, j = rng.normal(size=3) * 8.0, rng.normal(size=3) * 1e-2
        s, w = frame(r, v, a)
        sp, wp = py(r, v, a)
        np.testing.assert_allclose(s, sp, atol=1e-12)
        np.testing.assert_allclose(w, wp, atol=1e-15)
        np.testing.assert_allclose(w, _frame_rate_by_finite_differences(frame, r, v, a, j),
                                   rtol=1e-5, atol=1e-12)


def test_spin_and_pointing_references_match_python():
    rng = np.random.default_rng(8)
    for _ in range(50):
        s0 = random_mrp(rng, 1)[0]
        ax = unit(rng.normal(size=(1, 3)))[0]
        rate, t = rng.normal() * 0.1, rng.uniform(0, 500)
        s, w = ca.constant_spin(s0, ax, rate, t)
        sp, wp = references.constant_spin(s0, ax, rate, t)
        np.testing.assert_allclose(s, sp, atol=1e-12)
        np.testing.assert_allclose(w, wp, atol=1e-15)
        # finite differences of [RN](t) for the rate
        dt = 1e-4
        C = [mrp_to_dcm(ca.constant_spin(s0, ax, rate, t + e)[0]) for e in (-dt, dt)]
        Wt = -((C[1] - C[0]) / (2 * dt)) @ mrp_to_dcm(s).T
        np.testing.assert_allclose(mrp_to_dcm(s).T @ np.array([Wt[2, 1], Wt[0, 2], Wt[1, 0]]),
                                   w, atol=1e-8)


# ------------------------------------------------------------------------- held throttles

def test_held_throttles_match_python():
    rng = np.random.default_rng(10)
    ramp = np.array([0.0, 0.02, 0.1, 0.3])
    ref = _HeldThrottles(ramp)
    law = ct.Law(True, 1.0, np.ones(3), np.inf, 0, np.zeros(3), np.array([0, 0, 1.0]), 0.0,
                 np.arange(4), np.zeros((3, 4)), np.zeros((3, 4)), np.ones(4), ramp, 0)
    st = ct.new_state(ct.Law(*law[:8], np.zeros(0, np.int64), np.zeros((3, 0)),
                             np.zeros((3, 0)), np.zeros(0), np.zeros(0), 0))
    st = ct.FswState(st.t0, np.zeros(4), np.zeros(4), *st[3:])
    t = 0.0
    for _ in range(50):
        target = rng.uniform(0, 1, 4)
        ref.retarget(t, target)
        ct.retarget(st, ramp, t, target)
        for tt in t + rng.uniform(0, 0.25, 5):
            np.testing.assert_allclose(ct.held_level(ramp, st.t0[0], st.start, st.target, tt),
                                       ref.level(tt), atol=1e-15)
            np.testing.assert_allclose(ct.held_slope(ramp, st.t0[0], st.start, st.target, tt),
                                       ref.slope(tt), atol=1e-12)
        a, b = np.zeros(4), np.zeros(4)
        t0, t1 = t + 0.005, t + 0.015
        ct.segment_throttles(t0, t1, law, ct.Busy(np.zeros(0, np.int64), np.zeros(0), np.zeros(0)),
                             st, a, b)
        tm = 0.5 * (t0 + t1)  # the affine throttle is the level on the whole segment
        np.testing.assert_allclose(a + b * (tm - t0), ref.level(tm), atol=1e-14)
        t += 0.25


# ------------------------------------------------------------------------- whole tick

def _detumble_model(*overrides):
    return compile_model(load_scenario("detumble", list(overrides)).scenario)


@pytest.mark.parametrize("overrides", [(), ("control.reference=spin", "control.omega_RN_N=[0.0,0.01,0.02]"),
                                       ("control.max_torque=5.0",)])
def test_tick_equals_python_flight_software(overrides):
    """Random states: the compiled tick's series row and throttle targets equal
    FlightSoftware.tick's (saturated and unsaturated requests)."""
    model = _detumble_model(*overrides)
    fsw = FlightSoftware(model)
    law, pts, busy, st = ct.from_spec(model.flight_software)
    rng = np.random.default_rng(12)
    x = model.x0.copy()
    saturated = 0
    for i in range(40):
        x[6:9], x[9:12] = random_mrp(rng, 1)[0], rng.normal(size=3) * rng.choice([0.001, 0.05])
        t = 0.25 * i
        fsw.tick(t, x, None)
        sig, om = x[6:9].copy(), x[9:12].copy()
        kind = ct.tick(t, x[0:3], x[3:6], np.zeros(3), sig, om, law, pts, busy, st)
        assert kind == ct.TICK_CONTROL
        np.testing.assert_allclose(st.row, fsw.held_row(), atol=1e-10)
        np.testing.assert_allclose(st.target, fsw.held.target, atol=1e-10)
        np.testing.assert_allclose(st.start, fsw.held.start, atol=1e-10)
        saturated += fsw.held.target.max() > 1 - 1e-9
        for tt in (t, t + 0.01, t + 0.1):
            a, b = np.zeros(8), np.zeros(8)
            ct.segment_throttles(tt, tt + 0.005, law, busy, st, a, b)
            ap, bp = fsw.throttles(tt, tt + 0.005)
            np.testing.assert_allclose(a, ap, atol=1e-12)
            np.testing.assert_allclose(b, bp, atol=1e-10)
    assert saturated > 3 if "control.max_torque=5.0" not in overrides else saturated == 0
    # the saturation count and its spells, as the reference logs them
    assert st.counts[ct.N_TICKS] == 40
    assert st.counts[ct.N_SATURATED] == fsw.saturation.ticks > 0
    assert ct.spell_events(st) == fsw.events()


def test_saturated_spells_match_the_python_log_when_drained():
    """Random saturated / free ticks: the compiled count and spells equal
    flight_software._SaturationLog's, whether the closed spells are drained on the way or not;
    an open spell at the end says so."""
    rng = np.random.default_rng(13)
    law = ct.Law(True, 1.0, np.ones(3), np.inf, 0, np.zeros(3), np.array([0, 0, 1.0]), 0.0,
                 np.zeros(0, np.int64), np.zeros((3, 0)), np.zeros((3, 0)), np.zeros(0),
                 np.zeros(0), 0)
    names = {ct.LIMIT_MAX_TORQUE: ["max_torque"], ct.LIMIT_THRUST: ["thrust"],
             ct.LIMIT_MAX_TORQUE | ct.LIMIT_THRUST: ["max_torque", "thrust"], 0: []}
    for trial in range(20):
        ref, kept, drained = _SaturationLog(), ct.new_state(law), ct.new_state(law)
        events = []
        for i in range(int(rng.integers(1, 50))):
            mask = int(rng.choice([0, 0, 1, 2, 3]))
            ref.tick(0.5 * i, names[mask])
            ct._count(0.5 * i, mask, kept)
            ct._count(0.5 * i, mask, drained)
            if rng.uniform() < 0.3:
                events += ct.drain_spells(drained)
        assert kept.counts[ct.N_SATURATED] == drained.counts[ct.N_SATURATED] == ref.ticks
        assert ct.spell_events(kept) == ref.events()
        assert events + ct.spell_events(drained) == ref.events()


def test_tick_with_a_burn_taking_a_thruster_replans():
    """acs1 fired by a burn on [1, 2) s: the tick there gives the full commanded torque with
    the other seven (the Python reference drops acs1's share and falls short)."""
    doc = load_scenario("detumble").scenario.model_dump()
    doc["burn"] = [{"thruster": "acs1", "start": 1.0, "duration": 1.0}]
    from propdyn.scenarios.schema import Scenario
    model = compile_model(Scenario.model_validate(doc))
    fsw = FlightSoftware(model)
    law, pts, busy, st = ct.from_spec(model.flight_software)
    x = model.x0.copy()
    x[6:9], x[9:12] = [0.01, -0.02, 0.005], [0.001, 0.002, -0.001]  # unsaturated request
    for t in (0.5, 1.5):
        fsw.i_tick = 0
        fsw.tick(t, x, None)
        sig, om = x[6:9].copy(), x[9:12].copy()
        ct.tick(t, x[0:3], x[3:6], np.zeros(3), sig, om, law, pts, busy, st)
        np.testing.assert_allclose(st.row[9:12], st.row[6:9], atol=1e-10)  # mapped == commanded
        if t == 1.5:
            assert st.F[0] == 0.0 and not st.plan_mask[0]
            assert np.linalg.norm(fsw.torque_mapped_B - fsw.torque_B) > 1e-3  # reference falls short
        else:
            np.testing.assert_allclose(st.row, fsw.held_row(), atol=1e-10)
