"""Pressure-fed propulsion, closed forms stated once in pure Python (no numba; issue 16).

The scenario schema imports this module to validate input (reachable pressures, lock-up);
effectors/pressurisation.py compiles the same functions with numba for the kernel, as
tank_models.py does with formulas.py. Nothing here may import numba. SI units throughout
(Pa, m^3, K, kg), except GMAT's polynomial, which takes kPa and degrees Celsius as GMAT does.

Tank gas (the ullage) as a function of the tank's propellant mass m, never of time: the
models are algebraic in m, so no state is added (pressure, temperature and their mass
derivatives follow from m; time derivatives by the chain rule dp/dt = (dp/dm) mdot).

- regulated: feed pressure constant (the regulator's set pressure), dp/dm = 0.
- blowdown: ullage V_g(m) = V - m / rho; the gas expands polytropically,
  p V_g^n = p0 V_g0^n (n = 1: Boyle, isothermal, as GMAT's ChemicalTank does), hence with
  r = V_g0 / V_g:  p = p0 r^n, T = T0 r^(n-1) (ideal gas, p V_g = N R T, N fixed),
  dp/dm = n p / (rho V_g), dT/dm = (n - 1) T / (rho V_g)   (dV_g/dm = -1/rho).
- regulated_then_blowdown: a pressurant bottle (V_b, p_b0, T_b0) feeds the tank's ullage
  through a regulator at p_set. While regulated the tank is at p_set and its gas at T0 (the
  ullage gas is assumed held at its initial temperature by the propellant); the gas left in
  the bottle expands polytropically with exponent n: its amount is the fraction
      f = N_b / N_b0 = 1 - p_set T_b0 (V_g - V_g0) / (T0 p_b0 V_b)
  (N R = p V / T for the gas moved into the tank), p_b = p_b0 f^n, T_b = T_b0 f^(n-1).
  Lock-up: p_b = p_set, f* = (p_set / p_b0)^(1/n), at the ullage
      V_g* = V_g0 + (1 - f*) T0 p_b0 V_b / (p_set T_b0),  mass m* = rho (V - V_g*).
  Below m* the regulator stays open and bottle and ullage blow down together, each parcel
  polytropic with n: p = p_set ((V_b + V_g*) / (V_b + V_g))^n, the tank gas at
  T0 (p / p_set)^((n-1)/n), the bottle's at T_b* (p / p_set)^((n-1)/n).
  dp/dm jumps at m* (0 above, n p / (rho (V_b + V_g*)) below): a discontinuity of the
  flow's rate, made a segment boundary by the engine.
"""

from __future__ import annotations

import math

# pressurisation models, in the order of their kernel codes
PRESSURISATION_MODELS = ("regulated", "blowdown", "regulated_then_blowdown")
REGULATED, BLOWDOWN, REGULATED_THEN_BLOWDOWN = range(3)

# the row of gas parameters the kernel receives per tank: these columns, in this order
# (the last three derived by gas_parameters; the numba twins of these functions cannot call
# one another, so what one needs of another is precomputed into the row)
GAS_PARAMETERS = ("volume", "density", "pressure", "temperature", "exponent",
                  "bottle_volume", "bottle_pressure", "bottle_temperature", "initial_ullage",
                  "lockup_ullage", "lockup_bottle_temperature")
(GAS_VOLUME, GAS_DENSITY, GAS_PRESSURE, GAS_TEMPERATURE, GAS_EXPONENT, BOTTLE_VOLUME,
 BOTTLE_PRESSURE, BOTTLE_TEMPERATURE, GAS_INITIAL_ULLAGE, GAS_LOCKUP_ULLAGE,
 BOTTLE_LOCKUP_TEMPERATURE) = range(11)

# thruster performance against feed pressure, in the order of their kernel codes
PERFORMANCE_MODELS = ("constant", "table", "polynomial")
PERF_CONSTANT, PERF_TABLE, PERF_POLYNOMIAL = range(3)
PERF_ORIFICE = 3  # a leak through an orifice (scenario [[leak]], carried as a nozzle)
N_GMAT_COEFFICIENTS = 16  # C1..C16 (thrust), K1..K16 (Isp)
CELSIUS_ZERO = 273.15  # [K]


def gas_parameters(volume, density, pressure, temperature, exponent, mass,
                   bottle_volume=0.0, bottle_pressure=0.0, bottle_temperature=0.0):
    """The GAS_PARAMETERS row of a tank holding `mass` kg at t = 0: the given values, the
    initial ullage V_g0 = V - m0 / rho and, with a bottle, the lock-up ullage and bottle
    temperature (module note). Unused entries are 0 (a pressure of 0: none stated)."""
    row = [0.0] * len(GAS_PARAMETERS)
    row[GAS_VOLUME], row[GAS_DENSITY], row[GAS_PRESSURE] = volume, density, pressure
    row[GAS_TEMPERATURE], row[GAS_EXPONENT] = temperature, exponent
    row[BOTTLE_VOLUME], row[BOTTLE_PRESSURE] = bottle_volume, bottle_pressure
    row[BOTTLE_TEMPERATURE] = bottle_temperature
    vg0 = volume - mass / density if density > 0.0 else 0.0
    row[GAS_INITIAL_ULLAGE] = vg0
    if bottle_volume > 0.0:
        f_lock = (pressure / bottle_pressure) ** (1.0 / exponent)  # p_b = p_set
        row[GAS_LOCKUP_ULLAGE] = vg0 + (1.0 - f_lock) * temperature * bottle_pressure * \
            bottle_volume / (pressure * bottle_temperature)
        row[BOTTLE_LOCKUP_TEMPERATURE] = bottle_temperature * f_lock ** (exponent - 1.0)
    return row


def lockup_mass(row):
    """[kg] propellant left at regulator lock-up (negative: the tank empties first)."""
    return row[GAS_DENSITY] * (row[GAS_VOLUME] - row[GAS_LOCKUP_ULLAGE])


def gas_state(model, row, m):
    """(p [Pa], dp/dm [Pa/kg], T [K], dT/dm [K/kg], V_g [m^3], p_b [Pa], T_b [K]) of a tank
    holding m kg (module note). A regulated tank: its stated pressure (0: none stated),
    dp/dm = 0, no ullage modelled (V_g = 0); no bottle: p_b = T_b = 0. (Zeros, not NaN: the
    result files hold finite samples only.)"""
    if model == REGULATED:
        return row[GAS_PRESSURE], 0.0, row[GAS_TEMPERATURE], 0.0, 0.0, 0.0, 0.0
    rho, n = row[GAS_DENSITY], row[GAS_EXPONENT]
    vg = row[GAS_VOLUME] - m / rho  # the ullage
    vg0 = row[GAS_INITIAL_ULLAGE]
    p0, t0 = row[GAS_PRESSURE], row[GAS_TEMPERATURE]
    if model == BLOWDOWN:  # p V_g^n = p0 V_g0^n
        r = vg0 / vg
        p = p0 * r ** n
        t = t0 * r ** (n - 1.0)
        return p, n * p / (rho * vg), t, (n - 1.0) * t / (rho * vg), vg, 0.0, 0.0
    vb, pb0, tb0 = row[BOTTLE_VOLUME], row[BOTTLE_PRESSURE], row[BOTTLE_TEMPERATURE]
    vg_lock = row[GAS_LOCKUP_ULLAGE]
    if vg <= vg_lock:  # regulated: the bottle's gas left expands polytropically
        f = 1.0 - p0 * tb0 * (vg - vg0) / (t0 * pb0 * vb)
        return p0, 0.0, t0, 0.0, vg, pb0 * f ** n, tb0 * f ** (n - 1.0)
    # locked up: bottle and ullage blow down together from p_set
    r = (vb + vg_lock) / (vb + vg)
    p = p0 * r ** n
    s = r ** (n - 1.0)
    return p, n * p / (rho * (vb + vg)), t0 * s, (n - 1.0) * t0 * s / (rho * (vb + vg)), vg, \
        p, row[BOTTLE_LOCKUP_TEMPERATURE] * s


def table_performance(p, pressures, thrusts, isps, n_points, extrapolate):
    """(F [N], dF/dp, Isp [s], dIsp/dp) interpolated linearly in a table of n_points rows
    (pressures ascending, Pa). Outside the table: the end segment continued when
    `extrapolate`, else NaN (the schema rejects a table that does not cover the pressures
    its tanks can reach, so this is only a safety net)."""
    last = n_points - 1
    if not extrapolate and (p < pressures[0] or p > pressures[last]):
        nan = math.nan
        return nan, nan, nan, nan
    k = 0
    while k < last - 1 and p > pressures[k + 1]:
        k += 1
    dp = pressures[k + 1] - pressures[k]
    s = (p - pressures[k]) / dp
    dF = (thrusts[k + 1] - thrusts[k]) / dp
    dI = (isps[k + 1] - isps[k]) / dp
    return thrusts[k] + s * (thrusts[k + 1] - thrusts[k]), dF, \
        isps[k] + s * (isps[k + 1] - isps[k]), dI


def gmat_polynomial(c, P, T, T_ref):
    """GMAT ChemicalThruster's thrust (C1..C16 -> N) or Isp (K1..K16 -> s) polynomial, with
    its partial derivatives: (value, d/dP, d/dT). P in kPa, T and T_ref in degrees Celsius
    (GMAT's units, its temperature ratio T / T_ref taken in Celsius as GMAT does):
        F = C1 + C2 P + {C3 + C4 P + C5 P^2 + C6 P^C7 + C8 P^C9 + C10 P^C11
                         + C12 C13^(C14 P)} (T / T_ref)^(1 + C15 + C16 P)
    (nasa/GMAT, src/base/hardware/ChemicalThruster.cpp, CalculateThrustAndIsp). `c` holds
    C1..C16 at indices 0..15."""
    bracket = c[2] + c[3] * P + c[4] * P * P
    d_bracket = c[3] + 2.0 * c[4] * P
    for a in (5, 7, 9):  # C6 P^C7, C8 P^C9, C10 P^C11
        if c[a] != 0.0:
            bracket += c[a] * P ** c[a + 1]
            d_bracket += c[a] * c[a + 1] * P ** (c[a + 1] - 1.0)
    if c[11] != 0.0:  # C12 C13^(C14 P)
        g = c[11] * c[12] ** (c[13] * P)
        bracket += g
        d_bracket += g * math.log(c[12]) * c[13]
    e = 1.0 + c[14] + c[15] * P
    value, dP, dT = c[0] + c[1] * P, c[1], 0.0
    if bracket != 0.0 or d_bracket != 0.0:
        tau = T / T_ref
        factor = tau ** e
        d_factor_dP = factor * math.log(tau) * c[15] if c[15] != 0.0 else 0.0
        value += bracket * factor
        dP += d_bracket * factor + bracket * d_factor_dP
        dT += bracket * e * tau ** (e - 1.0) / T_ref
    return value, dP, dT



def orifice_flow(cd_area, density, ambient, p):
    """(Q [kg/s], dQ/dp, v [m/s], dv/dp) of liquid leaking through an orifice from a tank at
    p [Pa] (Bernoulli, incompressible): v = sqrt(2 dp / rho), Q = Cd A rho v
    = Cd A sqrt(2 rho dp), dp = p - ambient; nothing leaks when dp <= 0."""
    dp = p - ambient
    if not dp > 0.0:
        return 0.0, 0.0, 0.0, 0.0
    Q = cd_area * math.sqrt(2.0 * density * dp)
    v = math.sqrt(2.0 * dp / density)
    return Q, Q / (2.0 * dp), v, v / (2.0 * dp)
