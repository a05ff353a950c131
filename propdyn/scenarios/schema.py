"""Pydantic models of a scenario file: the public format (docs/scenario-format.md).

Attribute names are the TOML names. Every model forbids unknown keys and every check of
physical sense lives here, so that the engine can compile a `Scenario` without re-checking it.
Validators that see several fields at once raise `FieldProblems`, which carries the TOML path
of each offending field so that the loader can report it precisely.
"""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    model_validator,
)

from propdyn.scenarios.bodies import CENTRAL_BODIES, CentralBody  # noqa: F401  (re-exported)
from propdyn.scenarios.field_paths import (  # noqa: F401  (re-exported for older imports)
    ByName,
    PathStep,
    field_value,
    format_field_path,
    parse_field_path,
)

from propdyn.engine.formulas import (  # noqa: F401 - stated once, pure Python
    G0, TANK_MODELS, cylinder_full_mass, max_mass_flow, sphere_full_mass,
)
from propdyn.engine import pressure_formulas as pf

UNIT_TOLERANCE = 1e-6  # unit vectors and orthonormal frames, as the format promises
SYMMETRY_TOLERANCE = 1e-9  # relative to the largest entry of the matrix
FEED_SUM_TOLERANCE = 1e-9  # a column of [A] conserves mass (ERRATA 5)
FILL_TOLERANCE = 1e-9  # relative: an initial mass equal to the full tank's is allowed
PARALLEL_TOLERANCE = 1e-12  # relative |r x v|: r and v parallel (no orbit plane)
TIME_TOLERANCE = 1e-12  # relative: start + duration rounding must not reject a burn that fits


NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_-]*$"  # used in HDF5 paths and `tank[name]` paths
SCENARIO_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"  # used in file names


class FieldProblems(ValueError):
    """Problems found by one validator, each at a path relative to the model validated."""

    def __init__(self, problems: list[tuple[tuple[str | int, ...], str]]):
        self.problems = problems
        super().__init__("; ".join(reason for _, reason in problems))


def _raise_if_any(problems: list[tuple[tuple[str | int, ...], str]]) -> None:
    if problems:
        raise FieldProblems(problems)


# ---------------------------------------------------------------- numbers, vectors, matrices

# Strict: a TOML string "1.0" or a boolean is not a number; integers are accepted.
Real = Annotated[float, Strict()]
Positive = Annotated[Real, Field(gt=0)]
NonNegative = Annotated[Real, Field(ge=0)]
Share = Annotated[Real, Field(ge=0, le=1)]
Count = Annotated[int, Strict()]
Name = Annotated[str, Field(pattern=NAME_PATTERN)]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _three_numbers(value: Any) -> Any:
    if not isinstance(value, (list, tuple)):
        raise ValueError("expected a list of 3 numbers")
    if len(value) != 3:
        raise ValueError(f"expected 3 numbers, got {len(value)}")
    return value


def _three_rows(value: Any) -> Any:
    rows_ok = isinstance(value, (list, tuple)) and len(value) == 3
    if not rows_ok or not all(isinstance(row, (list, tuple)) and len(row) == 3 for row in value):
        raise ValueError("expected a 3x3 matrix: a list of 3 rows of 3 numbers")
    return value


Vec3 = Annotated[tuple[Real, Real, Real], BeforeValidator(_three_numbers)]
Mat3 = Annotated[tuple[Vec3, Vec3, Vec3], BeforeValidator(_three_rows)]
PositiveVec3 = Annotated[tuple[Positive, Positive, Positive], BeforeValidator(_three_numbers)]

ZERO3 = (0.0, 0.0, 0.0)
ZERO33 = (ZERO3, ZERO3, ZERO3)
IDENTITY33 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _unit(vector: tuple[float, float, float]) -> tuple[float, float, float]:
    norm = math.sqrt(sum(c * c for c in vector))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise ValueError(f"must be a unit vector (norm 1 within {UNIT_TOLERANCE:g}); "
                         f"its norm is {norm:.9g}")
    return vector


def _asymmetry(matrix: np.ndarray) -> float:
    scale = max(float(np.abs(matrix).max()), 1e-300)
    return float(np.abs(matrix - matrix.T).max()) / scale


def _rotation(matrix: Mat3) -> Mat3:
    c = np.array(matrix)
    error = float(np.abs(c @ c.T - np.eye(3)).max())
    if error > UNIT_TOLERANCE:
        raise ValueError(f"must be orthonormal (C C^T = 1 within {UNIT_TOLERANCE:g}); "
                         f"largest error {error:.3g}")
    if np.linalg.det(c) < 0:
        raise ValueError("must be a proper rotation (determinant +1), not a reflection")
    return matrix


def _inertia(matrix: Mat3) -> Mat3:
    i = np.array(matrix)
    if _asymmetry(i) > SYMMETRY_TOLERANCE:
        raise ValueError("must be symmetric")
    principal = np.linalg.eigvalsh(i)
    if principal[0] <= 0:
        raise ValueError(f"must be positive-definite; principal moments {_fmt(principal)}")
    # A real body's principal moments obey I1 + I2 >= I3 (equal for a flat plate).
    if principal[0] + principal[1] < principal[2] * (1 - SYMMETRY_TOLERANCE):
        raise ValueError("principal moments violate the triangle inequality I1 + I2 >= I3: "
                         f"{_fmt(principal)}; no rigid body has this inertia")
    return matrix


def _damping(matrix: Mat3) -> Mat3:
    d = np.array(matrix)
    if _asymmetry(d) > SYMMETRY_TOLERANCE:
        raise ValueError("must be symmetric (ERRATA 12)")
    eigenvalues = np.linalg.eigvalsh(d)
    if eigenvalues[0] < -SYMMETRY_TOLERANCE * max(float(np.abs(d).max()), 1e-300):
        raise ValueError("must be positive semi-definite (it may only dissipate energy); "
                         f"eigenvalues {_fmt(eigenvalues)}")
    return matrix


def _fmt(values: Any) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"


def _within(low: float | None = None, high: float | None = None, why: str = ""):
    """A bound that numbers can be stated to respect, with the reason for it in the message
    (what cannot be integrated, sampled or stored)."""

    def check(value: Any) -> Any:
        if value is None:
            return value
        if low is not None and value < low:
            raise ValueError(f"must be at least {low:g}; got {value:g} ({why})")
        if high is not None and value > high:
            raise ValueError(f"must be at most {high:g}; got {value:g} ({why})")
        return value

    return AfterValidator(check)


MIN_RTOL = 1e-14
MIN_ATOL = 1e-30
MIN_CONTROL_PERIOD = 1e-4  # [s]
MAX_SAMPLES = 1_000_000_000  # stored samples per run
MAX_RK4_STEPS = 10_000_000_000
MAX_ADAPTIVE_STEPS = 10_000_000_000  # dop853 / rk45 steps a run could take (days of wall)
RADIANS_PER_STEP = 1.0  # a generous bound of what one adaptive step can turn
MAX_CONTROL_TICKS = 100_000_000
MAX_EXIT_RADIUS = 100.0  # [m]
MAX_THRUST = 1e10  # [N]
MAX_MU = 1e22  # [m^3/s^2]
MIN_PENDULUM_LENGTH = 1e-4  # [m]
MIN_TRUNCATION = 0.1  # [sigma]
MAX_RUNS = 2**62  # run indices are 64-bit integers (len(), file names, the table)

UnitVec3 = Annotated[Vec3, AfterValidator(_unit)]
RotationMatrix = Annotated[Mat3, AfterValidator(_rotation)]
InertiaMatrix = Annotated[Mat3, AfterValidator(_inertia)]
DampingMatrix = Annotated[Mat3, AfterValidator(_damping)]


def _scalar_or_vector(positive: bool):
    """A number or a list of 3 numbers, kept as given (a scalar applies to every component)."""

    def check(value: Any) -> Any:
        if _is_number(value):
            components = [value]
        elif isinstance(value, (list, tuple)) and len(value) == 3 and all(map(_is_number, value)):
            components = list(value)
        else:
            raise ValueError("expected a number or a list of 3 numbers")
        if positive and min(components) <= 0:
            raise ValueError(f"must be greater than 0; got {value}")
        if not all(math.isfinite(c) for c in components):
            raise ValueError("must be finite")
        return float(value) if _is_number(value) else tuple(float(c) for c in value)

    return BeforeValidator(check)


PositiveScalarOrVec3 = Annotated[Union[Positive, PositiveVec3], _scalar_or_vector(True)]
ScalarOrVec3 = Annotated[Union[Real, Vec3], _scalar_or_vector(False)]


def _per_axis(value: Any) -> Any:
    """P may be written as a scalar; it is stored per axis."""
    return (value, value, value) if _is_number(value) else value


PerAxisGain = Annotated[PositiveVec3, BeforeValidator(
    _per_axis, json_schema_input_type=Union[Positive, PositiveVec3])]


def _feed_column(feed: dict[str, float]) -> dict[str, float]:
    if not feed:
        raise ValueError("must name at least one tank, e.g. { main = 1.0 }")
    total = sum(feed.values())
    if abs(total - 1.0) > FEED_SUM_TOLERANCE:
        raise ValueError(f"the shares (a column of [A]) must sum to 1; they sum to {total:.12g}")
    return feed


Feed = Annotated[dict[str, Share], AfterValidator(_feed_column)]


def _format_version(value: int) -> int:
    if value != 1:
        raise ValueError(f"unsupported format {value}; this propdyn reads format = 1")
    return value


FormatVersion = Annotated[Count, AfterValidator(_format_version),
                          Field(json_schema_extra={"const": 1})]


class StrictModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# ------------------------------------------------------------------------------- sections


class Simulation(StrictModel):
    duration: Positive = Field(description="[s] simulated time span, from t = 0")
    output_interval: Positive = Field(1.0, description="[s] spacing of the stored time series")
    integrator: Literal["dop853", "rk45", "rk4"] = "dop853"
    rtol: Annotated[Positive, _within(MIN_RTOL, None, "below 1e-14 a double (precision "
                                      "2.2e-16) cannot meet it and the step size "
                                      "collapses")] = Field(
        1e-10, description="relative tolerance of adaptive integrators")
    atol: Annotated[Positive, _within(MIN_ATOL, None, "below 1e-30 the error test divides by "
                                      "numbers near underflow and the step size collapses")] = \
        Field(1e-12, description="absolute tolerance of adaptive integrators")
    step: Positive | None = Field(None, description="[s] rk4 step; max step for adaptive ones")
    mass_model: Literal["full", "quasi-static"] = "full"

    @model_validator(mode="after")
    def _rk4_needs_a_step(self) -> Simulation:
        if self.integrator == "rk4" and self.step is None:
            raise FieldProblems([(("step",), "required when integrator = \"rk4\"")])
        problems = []
        samples = self.duration / self.output_interval
        if samples > MAX_SAMPLES:
            problems.append((("output_interval",), (
                f"{samples:.3g} samples (duration / output_interval) is more than "
                f"{MAX_SAMPLES:.0e}: the time grid alone would take {24 * samples / 2**30:.3g} "
                "GiB of memory; raise output_interval")))
        if self.integrator == "rk4" and self.step is not None and \
                self.duration / self.step > MAX_RK4_STEPS:
            problems.append((("step",), f"{self.duration / self.step:.3g} steps of rk4 are more "
                                        f"than {MAX_RK4_STEPS:.0e}: the run would not end"))
        _raise_if_any(problems)
        return self


class Environment(StrictModel):
    central_body: Literal["earth", "moon", "mars", "sun", "none"] = Field(
        "none", description="fixes mu and radius; \"none\" is free space (no gravity)")
    mu: Annotated[Positive, _within(None, MAX_MU, "10^22 is 75 000 solar masses; larger values "
                                    "overflow the gravity terms")] | None = Field(
        None, description="[m^3/s^2] defaults to the body's")
    radius: Positive | None = Field(None, description="[m] equatorial; defaults to the body's")
    j2: NonNegative = Field(0.0, description="zonal harmonic J2; 0 = point mass")
    allow_below_surface: bool = Field(
        False, description="the body is a point mass B may pass through: no surface impact "
                           "(by default the run ends where |r_BN_N| reaches radius) and a "
                           "start inside the body is accepted")

    @model_validator(mode="before")
    @classmethod
    def _body_defaults(cls, data: Any) -> Any:
        body = CENTRAL_BODIES.get(data.get("central_body")) if isinstance(data, dict) else None
        if body is None:
            return data
        return {"mu": body.mu, "radius": body.radius, **data}

    @model_validator(mode="after")
    def _free_space_has_no_gravity(self) -> Environment:
        if self.central_body != "none":
            return self
        reason = "free space (central_body = \"none\") has no gravity; choose a central_body"
        given = [name for name in ("mu", "radius") if getattr(self, name) is not None]
        given += ["j2"] if self.j2 != 0.0 else []
        given += ["allow_below_surface"] if self.allow_below_surface else []
        _raise_if_any([((name,), reason) for name in given])
        return self


ELEMENT_NAMES = ("a", "e", "i_deg", "raan_deg", "argp_deg", "nu_deg")
CARTESIAN_NAMES = ("r_BN_N", "v_BN_N")


class Orbit(StrictModel):
    """Point B's initial orbit: classical elements, or position and velocity in N."""

    a: Positive | None = Field(None, description="[m] semi-major axis")
    e: Annotated[Real, Field(ge=0, lt=1)] | None = Field(None, description="eccentricity")
    i_deg: Annotated[Real, Field(ge=0, le=180)] | None = Field(None, description="[deg]")
    raan_deg: Real | None = Field(None, description="[deg] right ascension of the node")
    argp_deg: Real | None = Field(None, description="[deg] argument of periapsis")
    nu_deg: Real | None = Field(None, description="[deg] true anomaly")
    r_BN_N: Vec3 | None = Field(None, description="[m] position of B")
    v_BN_N: Vec3 | None = Field(None, description="[m/s] velocity of B")

    @property
    def uses_elements(self) -> bool:
        return self.a is not None

    @model_validator(mode="after")
    def _one_complete_form(self) -> Orbit:
        elements = [n for n in ELEMENT_NAMES if getattr(self, n) is not None]
        cartesian = [n for n in CARTESIAN_NAMES if getattr(self, n) is not None]
        if elements and cartesian:
            reason = "give either the classical elements or r_BN_N and v_BN_N, not both"
            raise FieldProblems([((n,), reason) for n in cartesian])
        given, names, form = ((elements, ELEMENT_NAMES, "with the other classical elements")
                              if elements else (cartesian, CARTESIAN_NAMES, "with r_BN_N/v_BN_N"))
        if not given:
            raise FieldProblems([((), "give the classical elements (a, e, i_deg, raan_deg, "
                                      "argp_deg, nu_deg) or r_BN_N and v_BN_N")])
        _raise_if_any([((n,), f"required {form}") for n in names if n not in given])
        return self


class Attitude(StrictModel):
    sigma_BN: Vec3 = Field(ZERO3, description="MRP of B relative to N")
    omega_BN_B: Vec3 = Field(ZERO3, description="[rad/s] angular velocity of B relative to N")


class Initial(StrictModel):
    orbit: Orbit | None = Field(None, description="absent: B starts at the origin of N, at rest")
    attitude: Attitude = Field(default_factory=Attitude)


class Hub(StrictModel):
    mass: Positive = Field(description="[kg] rigid hub, propellant excluded")
    r_BcB_B: Vec3 = Field(ZERO3, description="[m] hub centre of mass from B")
    inertia_Bc_B: InertiaMatrix = Field(description="[kg m^2] about the hub centre of mass")


# ------------------------------------------------------------------ tank pressurisation

ROOM_TEMPERATURE_K = 293.15  # [K] GMAT's default tank temperature, 20 degrees Celsius
MAX_POLYTROPIC_EXPONENT = 5.0 / 3.0 + 1e-9  # a monatomic gas's adiabatic exponent
PolytropicExponent = Annotated[Positive, _within(1.0, MAX_POLYTROPIC_EXPONENT,
                                                 "between isothermal (1) and adiabatic for a "
                                                 "monatomic gas such as helium (5/3)")]


class GasBase(StrictModel):
    temperature_K: Positive = Field(ROOM_TEMPERATURE_K,
                                    description="[K] initial temperature of the tank's gas")
    volume: Positive | None = Field(
        None, description="[m^3] tank volume (gas + propellant); default: the tank "
                          "geometry's, when it is fixed")
    density: Positive | None = Field(
        None, description="[kg/m^3] propellant density; default: the tank's `density`")


class RegulatedGas(GasBase):
    """Feed pressure held constant by a regulator (the default; no pressure: not modelled)."""

    model: Literal["regulated"] = "regulated"
    pressure: Positive | None = Field(
        None, description="[Pa] the constant feed pressure (needed only by a thruster whose "
                          "performance depends on it)")


class BlowdownGas(GasBase):
    """Ullage gas expanding as the propellant leaves: p V_g^n = p0 V_g0^n."""

    model: Literal["blowdown"]
    pressure: Positive = Field(description="[Pa] initial tank pressure")
    polytropic_exponent: PolytropicExponent = Field(
        1.0, description="n of p V^n = const: 1 isothermal (Boyle, as GMAT), gamma adiabatic")


class RegulatedThenBlowdownGas(GasBase):
    """A pressurant bottle feeds the ullage through a regulator until it falls to the set
    pressure (lock-up); then bottle and ullage blow down together."""

    model: Literal["regulated_then_blowdown"]
    pressure: Positive = Field(description="[Pa] regulator set pressure (the tank's "
                                           "pressure until lock-up)")
    polytropic_exponent: PolytropicExponent = Field(
        1.0, description="n of the pressurant's expansion: 1 isothermal, gamma adiabatic")
    bottle_volume: Positive = Field(description="[m^3] pressurant bottle volume")
    bottle_pressure: Positive = Field(description="[Pa] initial bottle pressure")
    bottle_temperature_K: Positive = Field(ROOM_TEMPERATURE_K,
                                           description="[K] initial bottle gas temperature")

    @model_validator(mode="after")
    def _bottle_above_set_pressure(self) -> RegulatedThenBlowdownGas:
        if self.bottle_pressure <= self.pressure:
            raise FieldProblems([(("bottle_pressure",), f"must exceed the regulator's set "
                                  f"pressure {self.pressure:.6g} Pa; got "
                                  f"{self.bottle_pressure:.6g} Pa (the regulator could "
                                  f"never hold it)")])
        return self


Pressurisation = Annotated[Union[RegulatedGas, BlowdownGas, RegulatedThenBlowdownGas],
                           Field(discriminator="model")]


# ----------------------------------------------------------------------------------- tanks


class TankBase(StrictModel):
    name: Name
    model: str
    mass: Positive = Field(description="[kg] initial propellant")
    r_TB_B: Vec3 = Field(description="[m] tank centre from B")
    dcm_TB: RotationMatrix = Field(IDENTITY33, description="[TB]: v_T = [TB] v_B")
    pressurisation: Pressurisation = Field(
        default_factory=RegulatedGas, description="the tank's feed pressure (issue 16)")

    def fixed_volume(self) -> float | None:
        """[m^3] the volume of the tank geometry, when it does not change with the fill."""
        return None

    def gas_parameters(self) -> list[float]:
        """The kernel's row of pressure_formulas.GAS_PARAMETERS for this tank (validated)."""
        g = self.pressurisation
        if g.model == "regulated":  # (no ullage modelled; a pressure of 0: none stated)
            return pf.gas_parameters(0.0, 0.0, 0.0 if g.pressure is None else g.pressure,
                                     g.temperature_K, 1.0, self.mass)
        volume = g.volume if g.volume is not None else self.fixed_volume()
        density = g.density if g.density is not None else getattr(self, "density", None)
        bottle = ((g.bottle_volume, g.bottle_pressure, g.bottle_temperature_K)
                  if g.model == "regulated_then_blowdown" else (0.0, 0.0, 0.0))
        return pf.gas_parameters(volume, density, g.pressure, g.temperature_K,
                                 g.polytropic_exponent, self.mass, *bottle)

    @model_validator(mode="after")
    def _gas_fits(self) -> TankBase:
        g = self.pressurisation
        if g.model == "regulated":
            return self
        where = ("pressurisation",)
        problems = []
        if g.volume is None and self.fixed_volume() is None:
            problems.append((where + ("volume",), f"required: a {self.model} tank has no "
                             "fixed volume to take the gas volume from"))
        if g.density is None and getattr(self, "density", None) is None:
            problems.append((where + ("density",), f"required: a {self.model} tank states "
                             "no propellant density (the ullage is volume - mass / density)"))
        _raise_if_any(problems)
        row = self.gas_parameters()
        if row[pf.GAS_INITIAL_ULLAGE] <= 0.0:
            problems.append((where, f"no room for gas: {self.mass:.6g} kg of propellant at "
                             f"{row[pf.GAS_DENSITY]:.6g} kg/m^3 fill "
                             f"{self.mass / row[pf.GAS_DENSITY]:.6g} m^3 of the "
                             f"{row[pf.GAS_VOLUME]:.6g} m^3 tank"))
        _raise_if_any(problems)
        return self

    def propellant_density(self) -> float | None:
        """[kg/m^3] the pressurisation's density, else the tank model's, else None."""
        density = getattr(self.pressurisation, "density", None)
        return density if density is not None else getattr(self, "density", None)

    def pressure_range(self) -> tuple[float, float]:
        """[Pa] (lowest, highest) feed pressure this tank can have (at empty, at t = 0);
        0 when no pressure is stated."""
        code = pf.PRESSURISATION_MODELS.index(self.pressurisation.model)
        row = self.gas_parameters()
        return pf.gas_state(code, row, 0.0)[0], pf.gas_state(code, row, self.mass)[0]

    def temperature_range(self) -> tuple[float, float]:
        """[K] (lowest, highest) temperature of the tank's gas over its emptying."""
        code = pf.PRESSURISATION_MODELS.index(self.pressurisation.model)
        row = self.gas_parameters()
        ends = [pf.gas_state(code, row, m)[2] for m in (0.0, self.mass)]
        return min(ends), max(ends)


class ConstantVolumeTank(TankBase):
    model: Literal["constant_volume"]
    radius: Positive = Field(description="[m] sphere radius (fixed)")

    def fixed_volume(self) -> float:
        return sphere_full_mass(self.radius, 1.0)  # the sphere's volume


class ConstantDensityTank(TankBase):
    model: Literal["constant_density"]
    density: Positive = Field(description="[kg/m^3] the radius follows from mass and density")


class EmptyingTank(TankBase):
    model: Literal["emptying"]
    radius: Positive = Field(description="[m] sphere radius")
    density: Positive = Field(description="[kg/m^3]")

    def fixed_volume(self) -> float:
        return sphere_full_mass(self.radius, 1.0)  # the sphere's volume

    @property
    def full_mass(self) -> float:
        return sphere_full_mass(self.radius, self.density)

    @model_validator(mode="after")
    def _not_overfilled(self) -> EmptyingTank:
        _check_fill(self.mass, self.full_mass, "density * 4/3 pi radius^3")
        return self


class UniformBurnTank(TankBase):
    model: Literal["uniform_burn"]
    radius: Positive = Field(description="[m] cylinder radius")
    half_height: Positive = Field(description="[m] half the cylinder length")


class CentrifugalBurnTank(TankBase):
    model: Literal["centrifugal_burn"]
    radius: Positive = Field(description="[m] cylinder radius")
    half_height: Positive = Field(description="[m] half the cylinder length")
    density: Positive = Field(description="[kg/m^3] full when the burn radius is 0")

    @property
    def full_mass(self) -> float:
        return cylinder_full_mass(self.radius, self.half_height, self.density)

    @model_validator(mode="after")
    def _not_overfilled(self) -> CentrifugalBurnTank:
        _check_fill(self.mass, self.full_mass, "density * pi radius^2 * 2 half_height")
        return self


def _check_fill(mass: float, full_mass: float, formula: str) -> None:
    if mass > full_mass * (1 + FILL_TOLERANCE):
        raise FieldProblems([(("mass",), f"initial propellant {mass:.6g} kg exceeds the full "
                                         f"tank's {full_mass:.6g} kg ({formula})")])


Tank = Annotated[
    Union[ConstantVolumeTank, ConstantDensityTank, EmptyingTank, UniformBurnTank,
          CentrifugalBurnTank],
    Field(discriminator="model"),
]


# ----------------------------------------------------------------------- thrusters, burns


class ConstantPerformance(StrictModel):
    """`thrust` and `isp` whatever the feed pressure (the default)."""

    model: Literal["constant"] = "constant"


def _ascending(values: tuple[float, ...]) -> tuple[float, ...]:
    if any(b <= a for a, b in zip(values, values[1:])):
        raise ValueError(f"must increase strictly; got {_fmt(values)}")
    return values


class TablePerformance(StrictModel):
    """Thrust and Isp at full throttle against feed pressure, interpolated linearly."""

    model: Literal["table"]
    pressure: Annotated[tuple[Positive, ...], Field(min_length=2),
                        AfterValidator(_ascending)] = Field(
        description="[Pa] feed pressures, increasing")
    thrust: Annotated[tuple[Positive, ...], Field(min_length=2)] = Field(
        description="[N] full-throttle thrust at each pressure")
    isp: Annotated[tuple[Positive, ...], Field(min_length=2)] = Field(
        description="[s] specific impulse at each pressure")
    extrapolate: bool = Field(False, description="continue the end segments beyond the "
                                                 "table (else a pressure outside it is an "
                                                 "error)")

    @model_validator(mode="after")
    def _same_lengths(self) -> TablePerformance:
        n = len(self.pressure)
        _raise_if_any([((key,), f"needs one value per pressure ({n}); got "
                                f"{len(getattr(self, key))}")
                       for key in ("thrust", "isp") if len(getattr(self, key)) != n])
        return self


GmatCoefficients = Annotated[tuple[Real, ...], Field(min_length=1,
                                                     max_length=pf.N_GMAT_COEFFICIENTS)]


class PolynomialPerformance(StrictModel):
    """GMAT's ChemicalThruster polynomials, in GMAT's units (kPa, degrees Celsius)."""

    model: Literal["polynomial"]
    thrust_coefficients: GmatCoefficients = Field(
        description="GMAT's C1..C16 (N; P in kPa, T in Celsius); missing ones are 0")
    isp_coefficients: GmatCoefficients = Field(
        description="GMAT's K1..K16 (s; P in kPa, T in Celsius); missing ones are 0")
    reference_temperature_C: Real = Field(
        20.0, description="[Celsius] GMAT's RefTemperature of T / T_ref (GMAT's default 20)")

    def coefficients(self) -> tuple[list[float], list[float]]:
        pad = lambda c: list(c) + [0.0] * (pf.N_GMAT_COEFFICIENTS - len(c))  # noqa: E731
        return pad(self.thrust_coefficients), pad(self.isp_coefficients)


Performance = Annotated[Union[ConstantPerformance, TablePerformance, PolynomialPerformance],
                        Field(discriminator="model")]


class Thruster(StrictModel):
    name: Name
    r_NB_B: Vec3 = Field(description="[m] nozzle exit centre from B")
    exhaust_B: UnitVec3 = Field(description="unit exhaust direction; thrust acts opposite")
    thrust: Annotated[Positive, _within(None, MAX_THRUST, "300 times a Saturn V first stage; "
                                        "larger values overflow the mass-flow terms")] = Field(
        description="[N] at full throttle")
    isp: Positive = Field(description="[s] specific impulse")
    exit_radius: Annotated[Positive, _within(None, MAX_EXIT_RADIUS, "no nozzle is larger; its "
                                             "square enters [K] and would overflow")] = Field(
        description="[m] nozzle exit radius (enters [K])")
    model: Literal["impulsive", "ramping"] = "impulsive"
    ramp_time: Positive | None = Field(None, description="[s] ramping only")
    feed: Feed = Field(description="its column of [A]: share drawn from each tank")
    feed_mode: Literal["parallel", "mixture"] = Field(
        "parallel", description="parallel: tanks of one propellant, an empty one's share is "
                                "lost; mixture: the shares are a mixture ratio of different "
                                "propellants, the thruster stops when any tank runs dry")
    performance: Performance = Field(
        default_factory=ConstantPerformance,
        description="thrust and Isp against feed pressure (issue 16); `thrust` and `isp` "
                    "stay the rated values the flight software maps with")

    @property
    def max_mass_flow(self) -> float:
        """[kg/s] outflow at full throttle: thrust = isp g0 mass_flow."""
        return max_mass_flow(self.thrust, self.isp)

    @model_validator(mode="after")
    def _mixture_of_two(self) -> Thruster:
        if self.feed_mode == "mixture" and sum(1 for v in self.feed.values() if v > 0) < 2:
            raise FieldProblems([(("feed",), "a mixture needs at least two tanks with a share "
                                  "(e.g. { ox = 0.62, fuel = 0.38 })")])
        return self

    @model_validator(mode="after")
    def _ramp_time_iff_ramping(self) -> Thruster:
        if self.model == "ramping" and self.ramp_time is None:
            raise FieldProblems([(("ramp_time",), "required when model = \"ramping\"")])
        if self.model != "ramping" and self.ramp_time is not None:
            raise FieldProblems([(("ramp_time",), "only for model = \"ramping\"")])
        return self


class Burn(StrictModel):
    """An open-loop firing of one thruster over [start, start + duration]."""

    thruster: str
    start: NonNegative = Field(description="[s]")
    duration: Positive = Field(description="[s]")
    throttle: Annotated[Real, Field(gt=0, le=1)] = 1.0
    attitude: Literal["velocity"] | None = Field(
        None, description="thrust along the inertial velocity during the burn")
    direction_N: UnitVec3 | None = Field(
        None, description="thrust along this fixed inertial direction during the burn")

    @property
    def end(self) -> float:
        return self.start + self.duration

    @property
    def pointed(self) -> bool:
        """A prescribed attitude or direction (its pointing is slaved without [control],
        commanded to the controller with it)."""
        return self.attitude is not None or self.direction_N is not None

    @model_validator(mode="after")
    def _one_pointing(self) -> Burn:
        if self.attitude is not None and self.direction_N is not None:
            raise FieldProblems([(("direction_N",), "give attitude or direction_N, not both")])
        return self


class Valve(StrictModel):
    """Extension: at `time`, `thruster` starts drawing from the tanks as `feed` says."""

    time: NonNegative = Field(description="[s] inside [0, simulation.duration]")
    thruster: str
    feed: Feed = Field(description="the thruster's new column of [A]")


# ----------------------------------------------------------------------------------- leaks


class Leak(StrictModel):
    """Propellant leaving a tank outside any thruster (issue 16): at a constant rate, or
    through an orifice, Q = Cd A sqrt(2 rho (p - p_ambient)), from `start` on; vented at
    r_LB_B along direction_B (it pushes and twists the craft the other way), or
    isotropically (no thrust: mass loss only). The engine carries it as a nozzle."""

    name: Name
    tank: str | None = Field(None, description="the tank that leaks (or give line)")
    line: str | None = Field(None, description="a thruster whose feed line leaks: it draws "
                             "from that thruster's tanks in its feed shares (its valves "
                             "included) at its feed pressure (or give tank)")
    model: Literal["constant", "orifice"]
    rate: Positive | None = Field(None, description="[kg/s] constant model")
    speed: Positive | None = Field(None, description="[m/s] jet speed of a directed constant "
                                                     "leak (orifice: sqrt(2 dp / rho))")
    discharge_coefficient: Annotated[Real, Field(gt=0, le=1)] = Field(
        0.61, description="Cd of the orifice (0.61: a sharp-edged hole)")
    area: Positive | None = Field(None, description="[m^2] orifice area")
    ambient_pressure: NonNegative = Field(0.0, description="[Pa] outside (0: vacuum)")
    r_LB_B: Vec3 = Field(description="[m] where it vents, from B")
    direction_B: UnitVec3 | None = Field(None, description="unit venting direction; the "
                                                           "leak pushes opposite")
    isotropic: bool = Field(False, description="vents in every direction alike: no thrust")
    start: NonNegative = Field(0.0, description="[s] the leak opens (impulsively: ERRATA "
                                                "11 applies after t = 0)")

    @model_validator(mode="after")
    def _complete(self) -> Leak:
        problems = []
        if (self.tank is None) == (self.line is None):
            problems.append((("tank",), "give tank (a tank leaks) or line (a thruster's feed "
                                        "line leaks), one of them"))
        if self.isotropic == (self.direction_B is not None):
            problems.append((("direction_B",), "give direction_B or isotropic = true (one "
                                               "of them)"))
        if self.model == "constant":
            if self.rate is None:
                problems.append((("rate",), "required for model = \"constant\""))
            if self.direction_B is not None and self.speed is None:
                problems.append((("speed",), "required for a directed constant leak"))
            if self.area is not None:
                problems.append((("area",), "only for model = \"orifice\""))
        else:
            if self.area is None:
                problems.append((("area",), "required for model = \"orifice\""))
            for key in ("rate", "speed"):
                if getattr(self, key) is not None:
                    problems.append(((key,), "only for model = \"constant\" (an orifice's "
                                             "flow and speed follow from the pressure)"))
        if self.isotropic and self.speed is not None:
            problems.append((("speed",), "an isotropic leak has no jet"))
        _raise_if_any(problems)
        return self


# ------------------------------------------------------------------------------- pendulums


class Pendulum(StrictModel):
    name: Name
    mass: Positive = Field(description="[kg]")
    length: Annotated[Positive, _within(MIN_PENDULUM_LENGTH, None, "a slosh pendulum shorter "
                                        "than 0.1 mm swings so fast that no step size can "
                                        "follow it")] = Field(description="[m]")
    r_TB_B: Vec3 = Field(description="[m] d: tank centre, the pendulum pivot, from B")
    p1_B: UnitVec3
    p2_B: UnitVec3
    p3_B: UnitVec3
    phi: Real = Field(0.0, description="[rad]")
    theta: Real = Field(0.0, description="[rad]")
    phi_dot: Real = Field(0.0, description="[rad/s]")
    theta_dot: Real = Field(0.0, description="[rad/s]")
    damping: DampingMatrix = Field(ZERO33, description="D [N s/m], symmetric PSD")
    tank: str | None = Field(None, description="drains with this tank")

    @model_validator(mode="after")
    def _right_handed_orthonormal_frame(self) -> Pendulum:
        axes = {"p1_B": self.p1_B, "p2_B": self.p2_B, "p3_B": self.p3_B}
        problems = [((b,), f"must be perpendicular to {a} (dot product {np.dot(u, v):.3g})")
                    for (a, u), (b, v) in _pairs(axes) if abs(np.dot(u, v)) > UNIT_TOLERANCE]
        if not problems and np.dot(np.cross(self.p1_B, self.p2_B), self.p3_B) < 0:
            problems = [(("p3_B",), "the frame must be right-handed: p3_B = p1_B x p2_B")]
        _raise_if_any(problems)
        return self


def _pairs(items: dict) -> list:
    return list(itertools.combinations(items.items(), 2))


# --------------------------------------------------------------------------------- control


class Control(StrictModel):
    """Flight software: discrete MRP feedback, held between ticks."""

    period: Annotated[Positive, _within(MIN_CONTROL_PERIOD, None, "faster than 10 kHz: each "
                                        "tick starts a new integration segment")] = Field(
        description="[s] between ticks (zero-order hold)")
    law: Literal["mrp_feedback"] = "mrp_feedback"
    K: Positive = Field(description="[N m] attitude gain")
    P: PerAxisGain = Field(description="[N m s] rate gain, scalar or per axis (stored per axis)")
    reference: Literal["inertial", "spin", "velocity", "nadir"] = "inertial"
    sigma_RN: Vec3 = Field(ZERO3, description="MRP of R (inertial, spin: at t = 0)")
    omega_RN_N: Vec3 | None = Field(
        None, description="[rad/s] spin reference only: R's constant inertial angular velocity")
    thrusters: list[str] = Field(default_factory=list,
                                 description="actuators the mapping may use; empty = ideal torque")
    max_torque: Positive | None = Field(None, description="[N m] per-axis saturation")
    saturation: Literal["scale", "torque_priority"] = Field(
        "scale", description="a thrust over its maximum: scale the whole thrust vector down, "
        "or the thrusts within the limits closest to the torque (torque_priority)")
    mapping_thrust: Literal["rated", "feed_pressure"] = Field(
        "rated", description="the full-throttle thrust the mapping assumes: each thruster's "
        "rated `thrust`, or its thrust at the present feed pressure (read at each tick)")

    @model_validator(mode="after")
    def _reference_fields(self) -> Control:
        problems = []
        if self.reference == "spin" and self.omega_RN_N is None:
            problems.append((("omega_RN_N",), "required when reference = \"spin\""))
        if self.reference != "spin" and self.omega_RN_N is not None:
            problems.append((("omega_RN_N",), "only for reference = \"spin\""))
        if self.reference in ("velocity", "nadir") and "sigma_RN" in self.model_fields_set:
            problems.append((("sigma_RN",), f"not used by reference = \"{self.reference}\""))
        _raise_if_any(problems)
        return self


# ------------------------------------------------------------------------------ montecarlo


class NormalDispersion(StrictModel):
    field: str = Field(description="scenario path, e.g. tank[0].mass")
    distribution: Literal["normal"]
    sigma: PositiveScalarOrVec3 = Field(description="nominal + N(0, sigma) per component")
    limit: Annotated[Positive, _within(MIN_TRUNCATION, None, "narrower than 0.1 sigma, fewer "
                                       "than 8 % of the draws fall inside and rejection "
                                       "sampling may not end")] | None = Field(
        None, description="truncate at +-limit sigmas")


class UniformDispersion(StrictModel):
    field: str = Field(description="scenario path, e.g. tank[0].mass")
    distribution: Literal["uniform"]
    low: ScalarOrVec3 = Field(description="absolute lower bound (per component)")
    high: ScalarOrVec3 = Field(description="absolute upper bound (per component)")

    @model_validator(mode="after")
    def _low_below_high(self) -> UniformDispersion:
        if np.any(np.asarray(self.low) >= np.asarray(self.high)):
            raise FieldProblems([(("high",), "must be greater than low in every component")])
        return self


Dispersion = Annotated[Union[NormalDispersion, UniformDispersion],
                       Field(discriminator="distribution")]


class MonteCarlo(StrictModel):
    runs: Annotated[Count, Field(ge=1), _within(None, MAX_RUNS, "a run's index is a 64-bit "
                                                "integer; what a campaign stores is checked "
                                                "against the disk when it starts")]
    seed: Annotated[Count, Field(ge=0)] = 0
    dispersion: list[Dispersion] = Field(default_factory=list)


# -------------------------------------------------------------------------------- scenario

Loc = tuple[Union[str, int], ...]


class Scenario(StrictModel):
    format: FormatVersion = Field(description="scenario format version; must be 1")
    name: Annotated[str, Field(pattern=SCENARIO_NAME_PATTERN)]
    description: str = ""
    simulation: Simulation
    environment: Environment = Field(default_factory=Environment)
    initial: Initial = Field(default_factory=Initial)
    hub: Hub
    tank: list[Tank] = Field(default_factory=list)
    thruster: list[Thruster] = Field(default_factory=list)
    burn: list[Burn] = Field(default_factory=list)
    valve: list[Valve] = Field(default_factory=list)
    leak: list[Leak] = Field(default_factory=list)
    pendulum: list[Pendulum] = Field(default_factory=list)
    control: Control | None = None
    montecarlo: MonteCarlo | None = None

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        checks = (_unique_names, _feeds_name_tanks, _burns_fit, _valves_fit, _pendulum_tanks,
                  _pendulum_shares, _performance_fits_feed, _leaks_fit,
                  _control_thrusters, _orbit_fits_environment, _velocity_needs_orbit,
                  _dispersions_resolve, _rotation_fits)
        _raise_if_any([problem for check in checks for problem in check(self)])
        return self

    @property
    def has_pointed_burns(self) -> bool:
        """Whether any burn is pointed (Burn.pointed)."""
        return any(burn.pointed for burn in self.burn)

    def feeding_tanks(self, thruster: str) -> list[Tank]:
        """The tanks a thruster can draw from: its feed's and its valves' (a share > 0)."""
        feeds = [t.feed for t in self.thruster if t.name == thruster]
        feeds += [v.feed for v in self.valve if v.thruster == thruster]
        names = {name for feed in feeds for name, share in feed.items() if share > 0}
        return [t for t in self.tank if t.name in names]


def _unique_names(s: Scenario) -> list[tuple[Loc, str]]:
    problems = []
    for section in ("tank", "thruster", "pendulum"):
        seen: set[str] = set()
        for index, item in enumerate(getattr(s, section)):
            if item.name in seen:
                problems.append(((section, index, "name"),
                                 f"duplicate {section} name {item.name!r}"))
            seen.add(item.name)
    return problems


def _feeds_name_tanks(s: Scenario) -> list[tuple[Loc, str]]:
    tanks = {t.name for t in s.tank}
    problems = []
    for section in ("thruster", "valve"):
        for index, item in enumerate(getattr(s, section)):
            problems += [((section, index, "feed", name), _unknown("tank", name, tanks))
                         for name in item.feed if name not in tanks]
    return problems


def _leaks_fit(s: Scenario) -> list[tuple[Loc, str]]:
    """A leak names a tank, or a thruster whose line leaks (one propellant: not a mixture
    thruster); its name is unique among thrusters and leaks (it is stored as a nozzle,
    thruster/<name>/...); an orifice needs the pressure and density of every tank it can
    draw from, and a line's tanks one density (the leak's density is the line's)."""
    tanks = {t.name: t for t in s.tank}
    thrusters = {t.name: t for t in s.thruster}
    taken = set(thrusters)
    problems = []
    for index, leak in enumerate(s.leak):
        if leak.name in taken:
            problems.append((("leak", index, "name"), f"{leak.name!r} is taken: leaks and "
                             "thrusters share the names of thruster/<name>/"))
        taken.add(leak.name)
        if leak.line is not None:
            thruster = thrusters.get(leak.line)
            if thruster is None:
                problems.append((("leak", index, "line"),
                                 _unknown("thruster", leak.line, set(thrusters))))
                continue
            if thruster.feed_mode == "mixture":
                problems.append((("leak", index, "line"), f"thruster {leak.line!r} mixes "
                                 "propellants from one line each: give the leak the tank "
                                 "of the line that leaks"))
                continue
            names = [t.name for t in s.feeding_tanks(leak.line)]
        elif leak.tank in tanks:
            names = [leak.tank]
        else:
            problems.append((("leak", index, "tank"), _unknown("tank", leak.tank, set(tanks))))
            continue
        if leak.model != "orifice":
            continue
        for name in names:
            tank = tanks[name]
            if tank.pressure_range()[1] <= 0.0 or tank.propellant_density() is None:
                problems.append((("leak", index, "model"), f"an orifice needs tank "
                                 f"{name!r}'s pressure and propellant density: give "
                                 "[tank.pressurisation] a pressure (and a density)"))
        densities = {name: tanks[name].propellant_density() for name in names}
        known = [d for d in densities.values() if d is not None]
        if known and max(known) - min(known) > 1e-9 * max(known):
            listed = ", ".join(f"{n} {d:g} kg/m^3" for n, d in densities.items())
            problems.append((("leak", index, "line"), f"the line of {leak.line!r} carries "
                             f"one propellant, its tanks' densities differ ({listed}): give "
                             "the leak a tank"))
    return problems


PERFORMANCE_SAMPLES = 201  # feed pressures at which a performance is checked positive


def _performance_fits_feed(s: Scenario) -> list[tuple[Loc, str]]:
    """A pressure-dependent thruster: every tank that can feed it (its feed and its valves')
    states a pressure; its table covers every feed pressure they can reach (the share-
    weighted mean lies between the lowest tank's at empty and the highest's at t = 0)
    unless it extrapolates; thrust and Isp stay positive over that range."""
    problems = []
    for index, th in enumerate(s.thruster):
        perf = th.performance
        if perf.model == "constant":
            continue
        where = ("thruster", index, "performance")
        feeding = s.feeding_tanks(th.name)
        silent = [t.name for t in feeding if t.pressure_range()[1] <= 0.0]
        if silent:
            problems.append((where, "depends on the feed pressure, but tank(s) "
                             f"{', '.join(map(repr, silent))} state none: give "
                             "[tank.pressurisation] a pressure"))
            continue
        if not feeding:
            continue
        low = min(t.pressure_range()[0] for t in feeding)
        high = max(t.pressure_range()[1] for t in feeding)
        if perf.model == "table" and not perf.extrapolate and (
                low < perf.pressure[0] * (1 - FILL_TOLERANCE)
                or high > perf.pressure[-1] * (1 + FILL_TOLERANCE)):
            problems.append((where + ("pressure",), f"the table covers {perf.pressure[0]:.6g}"
                             f" to {perf.pressure[-1]:.6g} Pa, but the feed pressure can range "
                             f"from {low:.6g} to {high:.6g} Pa: extend it or set "
                             "extrapolate = true"))
            continue
        problems += _performance_positive(perf, where, low, high, feeding)
    return problems


def _performance_positive(perf, where: Loc, low: float, high: float,
                          feeding: list) -> list[tuple[Loc, str]]:
    t_low = min(t.temperature_range()[0] for t in feeding)
    t_high = max(t.temperature_range()[1] for t in feeding)
    pressures = np.linspace(low, high, PERFORMANCE_SAMPLES)
    for p in pressures:
        for T in (t_low, t_high):
            if perf.model == "table":
                F, _, I, _ = pf.table_performance(
                    p, perf.pressure, perf.thrust, perf.isp, len(perf.pressure),
                    perf.extrapolate)
            else:
                c, k = perf.coefficients()
                try:  # (float: a negative power of a fractional exponent is complex)
                    F = float(pf.gmat_polynomial(c, p * 1e-3, T - pf.CELSIUS_ZERO,
                                                 perf.reference_temperature_C)[0])
                    I = float(pf.gmat_polynomial(k, p * 1e-3, T - pf.CELSIUS_ZERO,
                                                 perf.reference_temperature_C)[0])
                except (ValueError, ZeroDivisionError, OverflowError, TypeError):
                    F = I = math.nan
            if not (math.isfinite(F) and math.isfinite(I) and F > 0.0 and I > 0.0):
                return [(where, f"thrust {F:.6g} N and Isp {I:.6g} s at {p:.6g} Pa and "
                                f"{T:.6g} K (a feed it can have): both must be positive "
                                "and finite")]
    return []


def _unknown(kind: str, name: str, known: set[str]) -> str:
    listing = ", ".join(sorted(known)) or "none defined"
    return f"no {kind} named {name!r} (known: {listing})"


def _burns_fit(s: Scenario) -> list[tuple[Loc, str]]:
    thrusters = {t.name: t for t in s.thruster}
    problems = []
    for index, burn in enumerate(s.burn):
        if burn.thruster not in thrusters:
            problems.append((("burn", index, "thruster"),
                             _unknown("thruster", burn.thruster, set(thrusters))))
        # a burn may outlast the run (issue 13): the engine cuts it at simulation.duration
        # (or never starts it) and says so in the run's events
    return problems + _overlapping_burns(s, thrusters)


def _overlapping_burns(s: Scenario, thrusters: dict[str, Thruster]) -> list[tuple[Loc, str]]:
    """Two burns of one thruster may touch but not overlap; a ramping thruster's ramp-down
    (ramp_time after the burn's end) belongs to its burn."""
    problems = []
    for name, thruster in thrusters.items():
        tail = thruster.ramp_time or 0.0
        burns = sorted((b.start, i) for i, b in enumerate(s.burn) if b.thruster == name)
        for (_, earlier), (start, later) in zip(burns, burns[1:]):
            if start < (s.burn[earlier].end + tail) * (1 - TIME_TOLERANCE):
                problems.append((("burn", later, "start"),
                                 f"overlaps burn[{earlier}] of thruster {name!r}"))
    return problems


def _valves_fit(s: Scenario) -> list[tuple[Loc, str]]:
    thrusters = {t.name for t in s.thruster}
    problems, seen = [], set()
    for index, valve in enumerate(s.valve):
        if valve.thruster not in thrusters:
            problems.append((("valve", index, "thruster"),
                             _unknown("thruster", valve.thruster, thrusters)))
        if valve.time > s.simulation.duration:
            problems.append((("valve", index, "time"),
                             f"at {valve.time:g} s, after the end of the simulation "
                             f"({s.simulation.duration:g} s)"))
        if (valve.thruster, valve.time) in seen:
            problems.append((("valve", index, "time"),
                             "another valve switches this thruster at the same time"))
        seen.add((valve.thruster, valve.time))
    return problems


def _pendulum_tanks(s: Scenario) -> list[tuple[Loc, str]]:
    tanks = {t.name for t in s.tank}
    return [(("pendulum", index, "tank"), _unknown("tank", p.tank, tanks))
            for index, p in enumerate(s.pendulum) if p.tank is not None and p.tank not in tanks]


def _pendulum_shares(s: Scenario) -> list[tuple[Loc, str]]:
    """A pendulum that drains with a tank carries part of that tank's propellant."""
    problems = []
    for tank_index, tank in enumerate(s.tank):
        carried = sum(p.mass for p in s.pendulum if p.tank == tank.name)
        if carried > tank.mass * (1 + 1e-12):
            problems.append((("tank", tank_index, "mass"),
                             f"its pendulums carry {carried:.6g} kg, more than the tank's "
                             f"{tank.mass:.6g} kg of propellant"))
    return problems


def _rotation_fits(s: Scenario) -> list[tuple[Loc, str]]:
    """An adaptive integrator advances a rotation by at most about a radian per step (far
    less at the tolerances used): a rate whose angle over the run needs more steps than
    MAX_ADAPTIVE_STEPS would never end."""
    if s.simulation.integrator == "rk4":
        return []  # a fixed step: its count is bounded by the step check
    rates = [(("initial", "attitude", "omega_BN_B"), s.initial.attitude.omega_BN_B)]
    rates += [(("pendulum", i, key), (getattr(p, key), 0.0, 0.0))
              for i, p in enumerate(s.pendulum) for key in ("phi_dot", "theta_dot")]
    problems = []
    for loc, rate in rates:
        angle = s.simulation.duration * math.sqrt(sum(c * c for c in rate))
        if angle / RADIANS_PER_STEP > MAX_ADAPTIVE_STEPS:
            problems.append((loc, (
                f"{angle:.3g} rad of rotation over the run (duration x rate): at about "
                f"{RADIANS_PER_STEP:g} rad per step that is more than {MAX_ADAPTIVE_STEPS:.0e} "
                "integration steps and the run would not end (a rate in deg/s typed as "
                "rad/s, or a duration in ms?)")))
    return problems


def _control_thrusters(s: Scenario) -> list[tuple[Loc, str]]:
    if s.control is None:
        return []
    thrusters = {t.name for t in s.thruster}
    problems = []
    ticks = s.simulation.duration / s.control.period
    if ticks > MAX_CONTROL_TICKS:
        problems.append((("control", "period"), f"{ticks:.3g} control ticks (duration / "
                                                f"period) are more than {MAX_CONTROL_TICKS:.0e}: "
                                                "the run would not end"))
    for index, name in enumerate(s.control.thrusters):
        if name not in thrusters:
            problems.append((("control", "thrusters", index),
                             _unknown("thruster", name, thrusters)))
        elif name in s.control.thrusters[:index]:
            problems.append((("control", "thrusters", index), f"{name!r} is listed twice"))
    return problems


def _orbit_fits_environment(s: Scenario) -> list[tuple[Loc, str]]:
    orbit, env = s.initial.orbit, s.environment
    if orbit is None:
        if env.central_body == "none":
            return []
        return [(("initial", "orbit"), f"required with central_body = \"{env.central_body}\" "
                                       "(without it B would start at the body's centre)")]
    if env.central_body == "none":
        if orbit.uses_elements:  # free space: a position and velocity are fine, elements are not
            return [(("initial", "orbit"), "orbital elements need a central body: set "
                                           "[environment] central_body, or give r_BN_N/v_BN_N")]
        return []
    if env.allow_below_surface:
        return []
    if orbit.uses_elements:  # the start, on the conic (a periapsis below ends in an impact)
        start = orbit.a * (1 - orbit.e**2) / (1 + orbit.e * math.cos(math.radians(orbit.nu_deg)))
        where = ("initial", "orbit", "a")
    else:
        start, where = float(np.linalg.norm(orbit.r_BN_N)), ("initial", "orbit", "r_BN_N")
    if start <= env.radius:
        return [(where, f"the orbit starts {start:.6g} m from the centre, inside the body "
                        f"(radius {env.radius:.6g} m); set [environment] allow_below_surface "
                        "= true to start there and pass through it")]
    return []


def _velocity_needs_orbit(s: Scenario) -> list[tuple[Loc, str]]:
    orbit = s.initial.orbit
    radial = orbit is not None and not orbit.uses_elements and any(orbit.v_BN_N) and float(
        np.linalg.norm(np.cross(orbit.r_BN_N, orbit.v_BN_N))) <= PARALLEL_TOLERANCE * float(
        np.linalg.norm(orbit.r_BN_N) * np.linalg.norm(orbit.v_BN_N))
    if orbit is not None and not orbit.uses_elements and (not any(orbit.v_BN_N) or radial):
        reason = ("needs a velocity: initial.orbit.v_BN_N is zero, so the velocity direction "
                  "is undefined at the start") if not radial else (
            "needs an orbit plane: initial.orbit.r_BN_N and v_BN_N are parallel, so the "
            "velocity frame (along v, normal r x v) is undefined")
        problems = [(("burn", i, "attitude"), reason)
                    for i, b in enumerate(s.burn) if b.attitude == "velocity"]
        if s.control is not None and s.control.reference == "velocity":
            problems.append((("control", "reference"), reason))
        return problems
    if orbit is not None:
        return []
    reason = "needs an [initial.orbit] (the velocity and the nadir are undefined otherwise)"
    problems = [(("burn", i, "attitude"), reason)
                for i, b in enumerate(s.burn) if b.attitude == "velocity"]
    if s.control is not None and s.control.reference in ("velocity", "nadir"):
        problems.append((("control", "reference"), reason))
    return problems


def _dispersions_resolve(s: Scenario) -> list[tuple[Loc, str]]:
    if s.montecarlo is None:
        return []
    problems, seen = [], set()
    for index, dispersion in enumerate(s.montecarlo.dispersion):
        where = ("montecarlo", "dispersion", index)
        problems += [(where + rel, reason) for rel, reason in _dispersion_problems(s, dispersion)]
        if dispersion.field in seen:
            problems.append((where + ("field",), f"{dispersion.field!r} is dispersed twice"))
        seen.add(dispersion.field)
    return problems


# Fields whose components cannot be drawn one by one, and why. A unit vector's component may be
# dispersed: a small draw is a tilt within the unit-norm tolerance (UNIT_TOLERANCE), and a run
# whose draw leaves the tolerance fails its validation naming the field.
CONSTRAINED_FIELDS = {
    "dcm_TB": "a rotation matrix (its rows must stay orthonormal)",
    "inertia_Bc_B": "a symmetric matrix (a row or an off-diagonal element drawn alone breaks "
                    "the symmetry; a diagonal element may be dispersed)",
    "damping": "a symmetric matrix (a row or an off-diagonal element drawn alone breaks the "
               "symmetry; a diagonal element may be dispersed)",
    "p1_B": "one axis of an orthonormal frame", "p2_B": "one axis of an orthonormal frame",
    "p3_B": "one axis of an orthonormal frame",
}


SYMMETRIC_FIELDS = ("inertia_Bc_B", "damping")  # a diagonal element may be drawn alone


def _dispersion_problems(s: Scenario, dispersion: Any) -> list[tuple[Loc, str]]:
    try:
        value = field_value(s, dispersion.field)
    except (ValueError, LookupError) as exc:
        return [(("field",), f"{dispersion.field!r} is not a field of this scenario: {exc}")]
    steps = parse_field_path(dispersion.field)
    names = [step for step in steps if isinstance(step, str)]
    indices = steps[len(steps) - next((k for k, step in enumerate(reversed(steps))
                                       if isinstance(step, str)), len(steps)):]
    diagonal = len(indices) == 2 and indices[0] == indices[1]  # keeps a matrix symmetric
    if names and names[-1] in SYMMETRIC_FIELDS and diagonal:
        pass
    elif names and names[-1] in CONSTRAINED_FIELDS:
        return [(("field",), f"{dispersion.field!r} is part of {CONSTRAINED_FIELDS[names[-1]]}; "
                             "every drawn run would be invalid: disperse another field")]
    is_vector = isinstance(value, tuple) and len(value) == 3 and all(
        isinstance(c, float) for c in value)
    if not (isinstance(value, float) or is_vector):
        return [(("field",), f"{dispersion.field!r} is not a number or a 3-vector")]
    parameters = ("sigma",) if dispersion.distribution == "normal" else ("low", "high")
    return [((p,), "the field is a scalar: give a number, not a list")
            for p in parameters if not is_vector and isinstance(getattr(dispersion, p), tuple)]


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file (draft 2020-12), as `propdyn schema` prints it."""
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            **Scenario.model_json_schema()}
