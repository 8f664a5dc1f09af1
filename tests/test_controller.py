"""The MIMO SMC: Lie derivatives against the plant, the sliding condition, the
flow-direction resolution and the valve outputs."""

import math

import pytest

from pmexo_fmu.errors import ParameterError
from pmexo_fmu.components.sliding_mode_controller.model import (
    ControllerParams,
    Reference,
    area_for_flow,
    model_terms,
    sat,
    smc_control,
)
from pmexo_fmu.components.shared.plant import PlantParams, PlantState, plant_derivatives, plant_signals
from pmexo_fmu.components.muscle_pressure.model import pressure_rates
from pmexo_fmu.components.gait_reference.model import GaitReference
from pmexo_fmu.components.valve_flow.model import valve_mass_flow, valve_voltage

MODEL = PlantParams()
STATES = [
    # theta, dtheta, P_F, P_E, inflating_F, inflating_E: high and low K pieces, both modes
    (0.6, 0.8, 350e3, 250e3, True, False),
    (0.3, -0.5, 150e3, 450e3, False, True),
    (0.9, 1.5, 420e3, 120e3, True, True),
    (0.15, -1.2, 180e3, 520e3, False, False),
]


def accel(x, modes, p=MODEL):
    """The plant's theta'' with closed valves, so that the modes stay as given."""
    return plant_signals(PlantState(*x), 0.0, 0.0, 0.0, modes, p).ddtheta


@pytest.mark.parametrize("state", STATES)
def test_partial_derivatives_match_finite_differences_of_the_plant(state):
    *x, mF, mE = state
    t = model_terms(*x, mF, mE, MODEL)
    assert t.a == pytest.approx(accel(x, (mF, mE)), rel=1e-12)
    steps = (1e-6, 1e-6, 1.0, 1.0)
    names = ("da_dtheta", "da_ddtheta", "da_dP_F", "da_dP_E")
    for i, (h, name) in enumerate(zip(steps, names)):
        hi, lo = list(x), list(x)
        hi[i] += h
        lo[i] -= h
        fd = (accel(hi, (mF, mE)) - accel(lo, (mF, mE))) / (2 * h)
        assert getattr(t, name) == pytest.approx(fd, rel=1e-6, abs=1e-12), name


@pytest.mark.parametrize("state", STATES)
def test_pressure_split_matches_eq8(state):
    *x, mF, mE = state
    t = model_terms(*x, mF, mE, MODEL)
    mdot_F, mdot_E = 2e-3, -1.5e-3
    dP_F, dP_E = pressure_rates(x[2], x[3], mdot_F, mdot_E, x[0], x[1], MODEL.geometry, MODEL.gas)
    assert t.f_F + t.g_F * mdot_F == pytest.approx(dP_F, rel=1e-12)
    assert t.f_E + t.g_E * mdot_E == pytest.approx(dP_E, rel=1e-12)


@pytest.mark.parametrize("state", STATES)
def test_third_derivative_L_f3_plus_Lg_u_matches_the_plant_trajectory(state):
    """d/dt theta'' along the plant's own flow equals h1 + q1 mdot_F + q2 mdot_E."""
    *x, mF, mE = state
    A_F = 1.0e-5 if mF else -1.0e-5
    A_E = 1.0e-5 if mE else -1.0e-5
    modes = (mF, mE)
    dx = plant_derivatives(PlantState(*x), A_F, A_E, 0.0, modes, MODEL)
    s = plant_signals(PlantState(*x), A_F, A_E, 0.0, modes, MODEL)
    assert (s.inflating_F, s.inflating_E) == modes
    eps = 1e-7
    xp = [xi + eps * d for xi, d in zip(x, dx)]
    xm = [xi - eps * d for xi, d in zip(x, dx)]
    fd = (accel(xp, modes) - accel(xm, modes)) / (2 * eps)
    t = model_terms(*x, mF, mE, MODEL)
    h1 = t.da_dtheta * x[1] + t.da_ddtheta * t.a + t.da_dP_F * t.f_F + t.da_dP_E * t.f_E
    q1, q2 = t.da_dP_F * t.g_F, t.da_dP_E * t.g_E
    assert h1 + q1 * s.mdot_F + q2 * s.mdot_E == pytest.approx(fd, rel=1e-6)


def test_signs_of_the_decoupling_matrix():
    """Eq 27-30 with D2's signs: flexor pressure flexes, extensor extends."""
    for *x, mF, mE in STATES:
        t = model_terms(*x, mF, mE, MODEL)
        assert t.da_dP_F > 0 and t.da_dP_E < 0 and t.g_F > 0 and t.g_E > 0


def _sigmas(x, t, modes, ref_fn, P0_fn, cp):
    theta, dtheta, P_F, P_E = x
    r = ref_fn(t)
    a = model_terms(theta, dtheta, P_F, P_E, modes[0], modes[1], cp.model).a
    s1 = cp.lam ** 2 * (theta - r.theta) + 2 * cp.lam * (dtheta - r.dtheta) + (a - r.ddtheta)
    s2 = 0.5 * (P_F + P_E) - P0_fn(t)[0]
    return s1, s2


def _rk4(x, h, A_F, A_E, modes, p):
    f = lambda y: plant_derivatives(PlantState(*y), A_F, A_E, 0.0, modes, p)
    k1 = f(x)
    k2 = f([a + 0.5 * h * b for a, b in zip(x, k1)])
    k3 = f([a + 0.5 * h * b for a, b in zip(x, k2)])
    k4 = f([a + h * b for a, b in zip(x, k3)])
    return [a + h / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


@pytest.mark.parametrize("reading", ["measured", "model"])
@pytest.mark.parametrize("phi1, k1", [(3.2e5, 1e7), (1.0, 31.25)])
@pytest.mark.parametrize("p0_offset", [0.0, 3e3, -50e3, 80e3])
def test_sliding_condition_on_the_nominal_model(phi1, k1, p0_offset, reading):
    """On the nominal model (plant = controller model, no area limit) the law
    gives sigma' = -k sat(sigma/phi) exactly, so sigma sigma' < 0 off the surface,
    whether sigma1 takes the measured acceleration (the plant's own) or the model's."""
    p = MODEL.with_changes(valve={"A_max": 1.0})
    cp = ControllerParams(k1=k1, phi1=phi1, model=p, acceleration=reading)
    ref_fn = GaitReference.fit(0.3)
    t0 = 0.7
    x = [ref_fn(t0).theta + 0.05, ref_fn(t0).dtheta - 0.2, 330e3, 300e3]
    P0 = 0.5 * (x[2] + x[3]) - p0_offset
    P0_fn = lambda t: (P0 + 2e3 * (t - t0), 2e3)  # a ramp, so dP0 enters too
    r = ref_fn(t0)
    ref = Reference(*r, *P0_fn(t0))
    if reading == "model":
        u = smc_control(*x, ref, cp)
    else:
        # the measured acceleration is the plant's under the flow directions the command sets
        modes = (True, True)
        for _ in range(4):
            u = smc_control(*x, ref, cp, ddtheta_measured=model_terms(*x, *modes, p).a)
            modes = (u.inflating_F, u.inflating_E)
    modes = (u.inflating_F, u.inflating_E)
    d = 1e-6
    xp = _rk4(x, d, u.A_F, u.A_E, modes, p)
    xm = _rk4(x, -d, u.A_F, u.A_E, modes, p)
    sp = _sigmas(xp, t0 + d, modes, ref_fn, P0_fn, cp)
    sm = _sigmas(xm, t0 - d, modes, ref_fn, P0_fn, cp)
    s0 = _sigmas(x, t0, modes, ref_fn, P0_fn, cp)
    assert s0[0] == pytest.approx(u.sigma1, rel=1e-12)
    assert s0[1] == pytest.approx(u.sigma2, rel=1e-12)
    ds1 = (sp[0] - sm[0]) / (2 * d)
    ds2 = (sp[1] - sm[1]) / (2 * d)
    assert ds1 == pytest.approx(-cp.gain_factor * k1 * sat(u.sigma1 / phi1), rel=1e-4, abs=1e-3)
    assert ds2 == pytest.approx(-cp.k2 * sat(u.sigma2 / cp.phi2), rel=1e-4, abs=1e-2)
    assert u.sigma1 * ds1 < 0
    if p0_offset:
        assert u.sigma2 * ds2 < 0


def test_flow_directions_are_resolved_consistently():
    """Whatever the previous modes, the command's flows have the signs assumed for them,
    and the areas give exactly the flows the law asks for."""
    cp = ControllerParams(acceleration="model")
    ref = Reference(0.5, 1.0, 0.0, 0.0, 300e3, 0.0)
    for prev in ((True, True), (False, False), (True, False), (False, True)):
        u = smc_control(0.45, 0.9, 320e3, 260e3, ref, cp, prev)
        assert u.inflating_F == (u.mdot_F > 0) and u.inflating_E == (u.mdot_E > 0)
        for A, P, mdot in ((u.A_F, 320e3, u.mdot_F), (u.A_E, 260e3, u.mdot_E)):
            assert abs(A) < cp.model.valve.A_max
            assert valve_mass_flow(A, P, cp.model.gas, cp.model.valve) == pytest.approx(mdot, rel=1e-9)
    # the answer does not depend on the starting guess
    a = smc_control(0.45, 0.9, 320e3, 260e3, ref, cp, (True, True))
    b = smc_control(0.45, 0.9, 320e3, 260e3, ref, cp, (False, False))
    assert a == b


def test_voltages_follow_eq51():
    cp = ControllerParams(acceleration="model")
    v = smc_control(0.45, 0.9, 320e3, 260e3, Reference(0.5, 1.0, 0.0, 0.0, 300e3, 0.0), cp)
    assert v.U_F == valve_voltage(v.A_F, cp.model.valve)
    assert v.U_E == valve_voltage(v.A_E, cp.model.valve)
    assert 0.0 <= v.U_F <= 10.0 and 0.0 <= v.U_E <= 10.0


def test_reported_modes_follow_the_commanded_flows():
    cp = ControllerParams(acceleration="model")
    # a state where the pressure loop saturates and the flexor flow sits near the B switch
    u = smc_control(0.3, 0.0, 50e3, 50e3, Reference(0.3, 0.0, 0.0, 0.0, 400e3, 0.0), cp)
    assert u.sigma2 == -350e3
    assert u.inflating_F == (u.mdot_F > 0) and u.inflating_E == (u.mdot_E > 0)


def test_area_for_flow_inverts_the_valve_saturates_and_closes_on_impossible_flows():
    m = PlantParams()
    A = area_for_flow(2e-3, 300e3, m)
    assert valve_mass_flow(A, 300e3, m.gas, m.valve) == pytest.approx(2e-3, rel=1e-12)
    A = area_for_flow(-2e-3, 300e3, m)
    assert A < 0 and valve_mass_flow(A, 300e3, m.gas, m.valve) == pytest.approx(-2e-3, rel=1e-12)
    assert area_for_flow(10.0, 300e3, m) == m.valve.A_max
    assert area_for_flow(-10.0, 300e3, m) == -m.valve.A_max
    # inflow above the supply, outflow below the atmosphere: the valve closes
    assert area_for_flow(1e-3, 620e3, m) == 0.0
    assert area_for_flow(-1e-3, -5e3, m) == 0.0
    assert area_for_flow(0.0, 300e3, m) == 0.0


def test_measured_acceleration_enters_sigma1():
    cp = ControllerParams(acceleration="measured")
    ref = Reference(0.5, 1.0, 2.0, 0.0, 300e3, 0.0)
    u = smc_control(0.45, 0.9, 320e3, 260e3, ref, cp, ddtheta_measured=7.0)
    expected = 64 * (0.45 - 0.5) + 16 * (0.9 - 1.0) + (7.0 - 2.0)
    assert u.sigma1 == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ParameterError, match="ddtheta_measured"):
        smc_control(0.45, 0.9, 320e3, 260e3, ref, cp)


def test_model_acceleration_sigma1_uses_the_model():
    cp = ControllerParams(acceleration="model")
    ref = Reference(0.5, 1.0, 2.0, 0.0, 300e3, 0.0)
    u = smc_control(0.45, 0.9, 320e3, 260e3, ref, cp)
    a = model_terms(0.45, 0.9, 320e3, 260e3, u.inflating_F, u.inflating_E, cp.model).a
    assert u.sigma1 == pytest.approx(64 * -0.05 + 16 * -0.1 + (a - 2.0), rel=1e-12)


def test_only_k1_over_phi1_matters_inside_the_boundary_layer():
    """TABLE I's k1 and phi1 share units (D12): scaled together they give the same
    command wherever |sigma1| < phi1, and another ratio gives another one."""
    ref = Reference(0.5, 1.0, 2.0, 0.0, 300e3, 0.0)
    a = smc_control(0.45, 0.9, 320e3, 260e3, ref, ControllerParams(), ddtheta_measured=1.0)
    assert abs(a.sigma1) < ControllerParams().phi1
    b = smc_control(0.45, 0.9, 320e3, 260e3, ref, ControllerParams(k1=3e7, phi1=9.6e5), ddtheta_measured=1.0)
    c = smc_control(0.45, 0.9, 320e3, 260e3, ref, ControllerParams(k1=3e7), ddtheta_measured=1.0)
    assert b.A_F == pytest.approx(a.A_F, rel=1e-12) and b.A_E == pytest.approx(a.A_E, rel=1e-12)
    assert abs(c.A_F - a.A_F) > 1e-3 * abs(a.A_F)


def test_lambda_is_table_Is_458_deg_per_s_read_in_radians():
    assert ControllerParams().lam == pytest.approx(math.radians(458.0), rel=2e-3)


# -- the integral sliding surface (D23) ------------------------------------------------------


def _sigma1_integral(x, t, z, modes, ref_fn, cp, acc=None):
    """sigma1 = e'' + 3 lam e' + 3 lam^2 e + lam^3 z, written out from the plant."""
    theta, dtheta, P_F, P_E = x
    r = ref_fn(t)
    a = model_terms(theta, dtheta, P_F, P_E, modes[0], modes[1], cp.model).a if acc is None else acc
    lam = cp.lam
    return lam ** 3 * z + 3 * lam ** 2 * (theta - r.theta) + 3 * lam * (dtheta - r.dtheta) + (a - r.ddtheta)


@pytest.mark.parametrize("reading", ["measured", "model"])
@pytest.mark.parametrize("phi1, k1", [(3.2e5, 1e7), (1.0, 31.25)])
@pytest.mark.parametrize("z0", [0.0, 0.02, -0.03])
def test_integral_surface_sliding_condition_on_the_nominal_model(phi1, k1, z0, reading):
    """The integral surface re-derived through the same Lie derivatives: along the nominal
    plant under the command, d sigma1/dt (finite differences of sigma1 written out from the
    plant, with dz/dt = e) equals -k1 sat(sigma1/phi1); outside the boundary layer
    (phi1 = 1, |sigma1| >> 1) that is -k1 sign(sigma1), so sigma1 sigma1' < 0."""
    p = MODEL.with_changes(valve={"A_max": 1.0})
    cp = ControllerParams(k1=k1, phi1=phi1, model=p, acceleration=reading, surface="integral")
    ref_fn = GaitReference.fit(0.3)
    t0 = 0.7
    # a state where the law's flows agree with the flow directions assumed for them (D10); at
    # the standard surface's state the integral law's flows sit on the boundary where B switches
    x = [ref_fn(t0).theta + 0.05, ref_fn(t0).dtheta - 0.2, 250e3, 350e3]
    P0 = 0.5 * (x[2] + x[3]) - 3e3
    ref = Reference(*ref_fn(t0), P0, 2e3)  # as for the standard surface: a set-point ramp
    modes = (True, True)
    for _ in range(4):
        acc = model_terms(*x, *modes, p).a if reading == "measured" else None
        u = smc_control(*x, ref, cp, modes, ddtheta_measured=acc, integral=z0)
        modes = (u.inflating_F, u.inflating_E)
    e0 = x[0] - ref_fn(t0).theta
    assert u.sigma1 == pytest.approx(_sigma1_integral(x, t0, z0, modes, ref_fn, cp), rel=1e-12)
    # the integral the controller carries on: one forward-Euler step of dz/dt = e
    assert u.integral == pytest.approx(z0 + cp.period * e0, rel=1e-12)
    d = 1e-6
    xp = _rk4(x, d, u.A_F, u.A_E, modes, p)
    xm = _rk4(x, -d, u.A_F, u.A_E, modes, p)
    ep = xp[0] - ref_fn(t0 + d).theta
    em = xm[0] - ref_fn(t0 - d).theta
    zp = z0 + d * (e0 + ep) / 2  # the trapezoid is exact to O(d^3) here
    zm = z0 - d * (e0 + em) / 2
    ds1 = (_sigma1_integral(xp, t0 + d, zp, modes, ref_fn, cp)
           - _sigma1_integral(xm, t0 - d, zm, modes, ref_fn, cp)) / (2 * d)
    assert ds1 == pytest.approx(-cp.gain_factor * k1 * sat(u.sigma1 / phi1), rel=1e-4, abs=1e-3)
    assert u.sigma1 * ds1 < 0
    if phi1 == 1.0:
        assert abs(u.sigma1) > phi1  # outside the boundary layer: the sliding condition proper
        assert ds1 == pytest.approx(-cp.gain_factor * k1 * math.copysign(1.0, u.sigma1), rel=1e-4)


def test_integral_surface_sigma1_by_hand_and_standard_surface_unchanged():
    ref = Reference(0.5, 1.0, 2.0, 0.0, 300e3, 0.0)
    z = 0.01
    u = smc_control(0.45, 0.9, 320e3, 260e3, ref, ControllerParams(surface="integral"), ddtheta_measured=7.0,
                    integral=z)
    assert u.sigma1 == pytest.approx(512 * z + 3 * 64 * -0.05 + 3 * 8 * -0.1 + 5.0, rel=1e-12)
    assert u.integral == pytest.approx(z + 0.01 * -0.05, rel=1e-12)
    s = smc_control(0.45, 0.9, 320e3, 260e3, ref, ControllerParams(), ddtheta_measured=7.0, integral=z)
    assert s.sigma1 == pytest.approx(64 * -0.05 + 16 * -0.1 + 5.0, rel=1e-12)  # the integral is ignored
    assert s.integral == 0.0


def test_integral_anti_windup_clamps_and_bad_values_are_refused():
    ref = Reference(0.5, 1.0, 2.0, 0.0, 300e3, 0.0)
    cp = ControllerParams(surface="integral", integral_limit=0.004)
    u = smc_control(0.45, 0.9, 320e3, 260e3, ref, cp, ddtheta_measured=7.0, integral=-0.0038)
    assert u.integral == -0.004  # -0.0038 - 0.0005 clamped
    u = smc_control(0.55, 0.9, 320e3, 260e3, ref, cp, ddtheta_measured=7.0, integral=-0.0038)
    assert u.integral == pytest.approx(-0.0033, rel=1e-12)  # a positive error unwinds it
    with pytest.raises(ParameterError, match="ControllerParams.surface"):
        ControllerParams(surface="integrl")
    with pytest.raises(ParameterError, match="integral_limit"):
        ControllerParams(integral_limit=-1.0)
    with pytest.raises(ParameterError, match="smc_control.integral"):
        smc_control(0.45, 0.9, 320e3, 260e3, ref, cp, ddtheta_measured=7.0, integral=float("nan"))


# -- commands the valves cannot give (D25) ---------------------------------------------------

from pmexo_fmu.components.sliding_mode_controller.model import SATURATIONS, allocate, flow_box  # noqa: E402


def _true_box(P, p=MODEL):
    """A valve's feasible mass flows from the plant's own valve law at +-A_max: filling only
    below the supply, exhausting only above the atmosphere."""
    a = p.valve.A_max
    return min(0.0, valve_mass_flow(-a, P, p.gas, p.valve)), max(0.0, valve_mass_flow(a, P, p.gas, p.valve))


def _random_commands(n, seed=20):
    """Law outputs at random states: Q from the controller's model, (v1, v2) from random
    mass-flow requests of up to 3x the valves' reach, pressures from below the atmosphere's
    gauge zero to above the supply."""
    import numpy as np
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        theta, dtheta = rng.uniform(0.05, 1.1), rng.uniform(-3.0, 3.0)
        P_F, P_E = rng.choice([rng.uniform(0.0, 650e3), 0.0, 620e3]), rng.uniform(0.0, 650e3)
        mF, mE = bool(rng.integers(2)), bool(rng.integers(2))
        t = model_terms(theta, dtheta, P_F, P_E, mF, mE, MODEL)
        q1, q2, q3, q4 = t.da_dP_F * t.g_F, t.da_dP_E * t.g_E, 0.5 * t.g_F, 0.5 * t.g_E
        if not q1 * q4 - q2 * q3 > 0.0:
            continue
        w = rng.uniform(-3.0, 3.0, 2) * 4e-3
        out.append((P_F, P_E, (q1, q2, q3, q4), q1 * w[0] + q2 * w[1], q3 * w[0] + q4 * w[1], tuple(w)))
    return out


def test_pressure_allocation_matches_a_brute_force_search_of_the_flow_box():
    """Over many random commands, sigma2's residual first, then sigma1's: no point of a fine
    grid over the plant's feasible box (with its edges) does better than the allocation, and
    the allocation stays in that box."""
    import numpy as np
    infeasible = 0
    for P_F, P_E, (q1, q2, q3, q4), v1, v2, (wF, wE) in _random_commands(300):
        bF, bE = _true_box(P_F), _true_box(P_E)
        f, e = allocate(wF, wE, flow_box(P_F, MODEL), flow_box(P_E, MODEL), q3, q4, v2, "pressure")
        tol_F, tol_E = 1e-9 * (bF[1] - bF[0]) + 1e-15, 1e-9 * (bE[1] - bE[0]) + 1e-15
        assert bF[0] - tol_F <= f <= bF[1] + tol_F and bE[0] - tol_E <= e <= bE[1] + tol_E
        gF, gE = np.linspace(*bF, 401), np.linspace(*bE, 401)
        F, E = np.meshgrid(gF, gE)
        r2 = np.abs(q3 * F + q4 * E - v2)
        r1 = np.abs(q1 * F + q2 * E - v1)
        dF, dE = gF[1] - gF[0], gE[1] - gE[0]
        slack2 = q3 * dF + q4 * dE  # how far the grid can sit from sigma2's line
        a2, a1 = abs(q3 * f + q4 * e - v2), abs(q1 * f + q2 * e - v1)
        assert a2 <= r2.min() + 1e-9 * abs(v2) + 1e-6
        near = r2 <= r2.min() + slack2
        # the grid's strip around sigma2's line lets sigma1's residual move by its gradient times
        # the strip's half-width, and by a grid step along the line
        strip = math.hypot(q1, q2) * slack2 / math.hypot(q3, q4)
        assert a1 <= r1[near].min() + strip + abs(q1) * dF + abs(q2) * dE + 1e-9 * abs(v1)
        infeasible += not (bF[0] <= wF <= bF[1] and bE[0] <= wE <= bE[1])
    assert infeasible > 100  # the search saw many commands beyond the valves


def test_a_feasible_command_passes_unchanged_under_every_reading():
    """At every controller sample of a recorded push at 180 kPa where the command the law asks
    for lies inside the valves' flow box, the three readings give the same output, bit for
    bit; where it does not, they part."""
    from pmexo_fmu.engines.monolithic import run_monolithic
    from pmexo_fmu.system.scenarios import build

    setup = build("compliance", {"subject": "S1", "p0_kpa": 180, "human": "obstruct", "obstruct_torque_nm": 30.0,
                                 "settle_cycles": 0}, stop_time=5.0)
    r = run_monolithic(setup)
    feasible = parted = 0
    for k in range(0, len(r["time"]), 2):
        g = lambda c: float(r[c][k])
        ref = Reference(*(g(f"reference.{n}") for n in ("theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref",
                                                         "P0_ref", "dP0_ref")))
        x = tuple(g(f"sensors.{n}_meas") for n in ("theta", "dtheta", "P_F", "P_E"))
        u = {s: smc_control(*x, ref, ControllerParams(saturation=s), ddtheta_measured=g("sensors.ddtheta_meas"))
             for s in SATURATIONS}
        bF, bE = flow_box(x[2], MODEL), flow_box(x[3], MODEL)
        if bF[0] <= u["clip"].mdot_F <= bF[1] and bE[0] <= u["clip"].mdot_E <= bE[1]:
            feasible += 1
            assert u["pressure"] == u["clip"] == u["scale"], r["time"][k]
        else:
            parted += u["pressure"] != u["clip"]
    assert feasible > 150 and parted > 5


def test_scale_keeps_the_direction_and_fits_both_valves():
    bF, bE = flow_box(300e3, MODEL), flow_box(200e3, MODEL)
    wF, wE = 3.0 * bF[1], 0.5 * bE[0]
    f, e = allocate(wF, wE, bF, bE, 1.0, 1.0, wF + wE, "scale")
    assert f == pytest.approx(bF[1], rel=1e-12) and e / f == pytest.approx(wE / wF, rel=1e-12)


def test_flow_box_fills_only_below_supply_and_exhausts_only_above_atmosphere():
    s = MODEL.valve.P_s
    assert flow_box(s + 1e3, MODEL)[1] == 0.0 and flow_box(s + 1e3, MODEL)[0] < 0.0
    assert flow_box(0.0, MODEL)[0] == 0.0 and flow_box(0.0, MODEL)[1] > 0.0
    for P in (50e3, 300e3, 580e3):
        assert flow_box(P, MODEL) == pytest.approx(_true_box(P), rel=1e-12)


def _push_state():
    """A sample of a 30 N m push at 180 kPa where the law asks more than the valves give."""
    ref = Reference(0.9, 2.0, 0.0, 0.0, 180e3, 0.0)
    return (0.5, -3.0, 220e3, 150e3, ref)


def test_the_readings_differ_where_the_command_is_infeasible():
    theta, dtheta, P_F, P_E, ref = _push_state()
    u = {s: smc_control(theta, dtheta, P_F, P_E, ref, ControllerParams(saturation=s), ddtheta_measured=-80.0)
         for s in SATURATIONS}
    bF, bE = flow_box(P_F, MODEL), flow_box(P_E, MODEL)
    raw = u["clip"]  # clip reports the flows as asked
    assert not (bF[0] <= raw.mdot_F <= bF[1] and bE[0] <= raw.mdot_E <= bE[1])
    # under pressure the commanded flows meet sigma2's equation: the average pressure's rate
    # is what sigma2's law asks, however far sigma1's is
    t = model_terms(theta, dtheta, P_F, P_E, u["pressure"].inflating_F, u["pressure"].inflating_E, MODEL)
    p = u["pressure"]
    dP0 = 0.5 * (t.f_F + t.g_F * p.mdot_F + t.f_E + t.g_E * p.mdot_E)
    v2 = -ControllerParams().k2 * sat((0.5 * (P_F + P_E) - ref.P0) / ControllerParams().phi2)
    assert dP0 == pytest.approx(v2, rel=1e-9)
    assert len({(x.A_F, x.A_E) for x in u.values()}) == 3
    for x in u.values():
        assert abs(x.A_F) <= MODEL.valve.A_max and abs(x.A_E) <= MODEL.valve.A_max


def test_an_unknown_saturation_names_the_three_readings():
    with pytest.raises(ParameterError, match="pressure.*scale.*clip"):
        ControllerParams(saturation="clamp")


@pytest.mark.parametrize("saturation", ["pressure", "scale"])
def test_a_feasible_direction_pair_wins_over_one_held_by_the_box(saturation):
    """A sample recorded as a 30 N m push ends (extensor just below the atmosphere, so it
    cannot exhaust): the flexor-filling pair is self-consistent only because the box holds the
    extensor's flow at zero; the other pair's command is feasible and meets both equations. It
    is chosen whatever the previous modes were, so the command does not rest on a mode held
    from long before (D25)."""
    ref = Reference(1.0553526150093568, 0.1247391489532737, -2.942278035486602, 2.1997715323510976, 200e3, 0.0)
    state = (0.7505681394796405, 0.07902810686761516, 401914.3732557028, -810.4036571003932)
    cp = ControllerParams(saturation=saturation)
    out = {prev: smc_control(*state, ref, cp, prev, 14.413714611013141)
           for prev in ((True, True), (True, False), (False, True), (False, False))}
    assert len({(u.A_F, u.A_E) for u in out.values()}) == 1
    u = out[(True, False)]
    assert (u.inflating_F, u.inflating_E) == (False, True) and u.A_F < 0.0 < u.A_E
