"""The one parameter object of mjhop: the hopper, its motor and its transmission.

Everything is in the paper's normalised units unless a name says otherwise: mass in m0, length in
l0, time in sqrt(l0/g), force in m0 g, energy in m0 g l0, stiffness in m0 g / l0, a transmission ratio
in rad / l0 (motor radians per unit of leg travel), motor torque in m0 g l0 / rad.

The derived quantities (`overall_ratio`, `reflected_inertia`, `damping`, `max_efficiency`,
`friction_torque`) are free functions that accept floats *or* CasADi symbols, so the optimiser (where
k and n_r are decision variables) and the numeric code share one definition.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from enum import StrEnum
from typing import Any

from mjhop.errors import UserInputError


class Actuator(StrEnum):
    """Parallel-elastic (the spring beside the motor, on the leg) or series-elastic (between motor and leg)."""

    PEA = "pea"
    SEA = "sea"


class CostFunction(StrEnum):
    """C_mech (positive motor work), C_therm (copper loss T_m^2 / K), C_el (their sum's positive part)."""

    MECH = "mech"
    THERM = "therm"
    EL = "el"


class TransmissionName(StrEnum):
    """The paper's three transmissions (`TRANSMISSIONS`)."""

    FRICTIONLESS = "frictionless"
    BALLSCREW = "ballscrew"
    KNEE = "knee"


# The names as plain strings, in the paper's order: what files, tables and problem names carry.
ACTUATORS = tuple(a.value for a in Actuator)
COST_FUNCTIONS = tuple(c.value for c in CostFunction)


class ParameterError(UserInputError):
    """A parameter is out of its allowed range or names something unknown."""


# --------------------------------------------------------------------------------------------------
# Derived quantities, written once for floats and CasADi expressions alike.


def overall_ratio(n_r: Any, n_l: Any) -> Any:
    """n = n_r * n_l [rad / l0]."""
    return n_r * n_l


def reflected_inertia(n_r: Any, n_l: Any, j_rot: Any) -> Any:
    """j_o = n^2 j_rot [m0]: rotor inertia seen at the leg (PEA) or motor slider (SEA)."""
    return overall_ratio(n_r, n_l) ** 2 * j_rot


def damping(k: Any, m2: Any, zeta: Any) -> Any:
    """b = 2 zeta sqrt(k m2) [m0 sqrt(g / l0)]."""
    return 2.0 * zeta * (k * m2) ** 0.5


def max_efficiency(n_r: Any, gamma: Any, eta0: Any = 1.0) -> Any:
    """eps_max = eta0 n_r^gamma: gearbox efficiency at the maximum output torque (the paper's law: eta0 = 1; a
    constant efficiency eta: gamma = 0, eta0 = eta)."""
    return eta0 * n_r**gamma


def friction_torque(n_r: Any, T_mmax: Any, gamma: Any, friction: Any, eta0: Any = 1.0, T_c: Any = 0.0) -> Any:
    """Coulomb gear friction at the gearbox output, T_f = T_omax (1 - eps_max) / (n_l eps_max) + T_c
    [m0 g l0 / rad].

    With T_omax = n_r n_l T_mmax the n_l cancels: T_f = n_r T_mmax (1 - eps_max) / eps_max + T_c. T_c is a
    Coulomb torque given outright (a gearbox's no-load friction torque at its output); the paper's law has 0.
    `friction` is 1 for a geared transmission and 0 for the frictionless case.
    """
    eps = max_efficiency(n_r, gamma, eta0)
    return friction * (n_r * T_mmax * (1.0 - eps) / eps + T_c)


def check_choice(field_name: str, value: str, allowed: tuple[str, ...]) -> str:
    """Return `value` if it is one of `allowed`, else raise a ParameterError naming the choices."""
    if value not in allowed:
        raise ParameterError(f"unknown {field_name} {value!r}: use one of {', '.join(allowed)}")
    return value


def _check_positive(name: str, value: float, unit: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} = {value!r} must be a positive finite number [{unit}]")


def _check_range(name: str, value: float, lo: float, hi: float, unit: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
        raise ParameterError(f"{name} = {value!r} is outside its allowed range [{lo:g}, {hi:g}] {unit}")


# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Transmission:
    """A transmission case: a rotary gearbox n_r (free) followed by a frictionless linear stage n_l.

    name: case name; n_l: rotary-to-linear ratio [rad / l0]; friction: whether the gearbox has the
    paper's Coulomb friction (eps_max = n_r^gamma) or is ideal (eps_max = 1).
    """

    name: str
    n_l: float
    friction: bool

    def __post_init__(self) -> None:
        _check_positive("Transmission.n_l", self.n_l, "rad/l0")


TRANSMISSIONS: dict[str, Transmission] = {
    "frictionless": Transmission("frictionless", 1.0, False),
    "ballscrew": Transmission("ballscrew", 200.0, True),
    "knee": Transmission("knee", 2.0, True),
}


def transmission(name_or_n_l: str | float) -> Transmission:
    """A transmission by case name, or a geared one with the given n_l [rad / l0] (for sweeps)."""
    if isinstance(name_or_n_l, str):
        try:
            return TRANSMISSIONS[name_or_n_l]
        except KeyError:
            raise ParameterError(
                f"unknown transmission {name_or_n_l!r}: use one of {', '.join(TRANSMISSIONS)}"
            ) from None
    n_l = float(name_or_n_l)
    return Transmission(f"n_l={n_l:g}", n_l, True)


@dataclass(frozen=True)
class Bounds:
    """Box bounds of the optimal control problem (paper Table 1), normalised units."""

    u: tuple[float, float] = (-0.15, 0.15)  # SEA motor-side travel [l0]
    l: tuple[float, float] = (0.5, 1.15)  # leg length [l0]
    k: tuple[float, float] = (1e-4, 1000.0)  # spring stiffness [m0 g / l0]
    n_r: tuple[float, float] = (1.0, 6285.0)  # gearbox ratio [-]

    def __post_init__(self) -> None:
        for f in fields(self):
            lo, hi = getattr(self, f.name)
            if not lo < hi:
                raise ParameterError(f"Bounds.{f.name} = {(lo, hi)}: the lower bound must be below the upper")


@dataclass(frozen=True)
class HopperParams:
    """Physical parameters of a 1-D hopper (paper Table 1 by default), normalised units.

    m1: main body mass [m0]; m2: foot mass [m0]; zeta: spring damping ratio [-] (b = 2 zeta sqrt(k m2));
    K: motor constant k_T k_b / R, so thermal power = T_m^2 / K [m0 g l0 / (rad^2 sqrt(l0/g))^-1];
    j_rot: rotor inertia [m0 l0^2]; T_mmax: motor torque limit [m0 g l0 / rad];
    omega_mmax: motor speed limit [rad / sqrt(l0/g)]; gamma, eta0: the gearbox's efficiency at its maximum output
    torque, eps_max = eta0 n_r^gamma (the paper: eta0 = 1); T_c: a Coulomb torque at the gearbox output added to
    the one that efficiency implies [m0 g l0 / rad] (the paper: 0);
    k: spring stiffness [m0 g / l0]; n_r: gearbox ratio [-]; apex_height: body apex y [l0];
    l0: rest leg length [l0] (1); g: gravity [g] (1).

    Validated on construction: an out-of-range value raises ParameterError naming the field.
    """

    k: float = 27.5
    n_r: float = 41.0
    transmission: Transmission = field(default_factory=lambda: TRANSMISSIONS["frictionless"])
    m1: float = 0.95
    m2: float = 0.05
    zeta: float = 0.2
    K: float = 2.3e-4
    j_rot: float = 1.48e-5
    T_mmax: float = 0.0157
    omega_mmax: float = 748.0
    gamma: float = -0.0952
    eta0: float = 1.0
    T_c: float = 0.0
    apex_height: float = 1.3
    l0: float = 1.0
    g: float = 1.0
    bounds: Bounds = field(default_factory=Bounds)

    def __post_init__(self) -> None:
        if isinstance(self.transmission, str):
            object.__setattr__(self, "transmission", transmission(self.transmission))
        for name, unit in [
            ("m1", "m0"),
            ("m2", "m0"),
            ("K", "m0 g l0 sqrt(l0/g) / rad^2"),
            ("j_rot", "m0 l0^2"),
            ("T_mmax", "m0 g l0 / rad"),
            ("omega_mmax", "rad / sqrt(l0/g)"),
            ("l0", "l0"),
            ("g", "g"),
        ]:
            _check_positive(f"HopperParams.{name}", getattr(self, name), unit)
        _check_range("HopperParams.zeta", self.zeta, 0.0, 10.0, "(damping ratio)")
        _check_range("HopperParams.gamma", self.gamma, -1.0, 0.0, "(efficiency exponent)")
        _check_range("HopperParams.eta0", self.eta0, 1e-3, 1.0, "(gearbox efficiency at n_r = 1)")
        _check_range("HopperParams.T_c", self.T_c, 0.0, math.inf, "m0 g l0 / rad")
        _check_range("HopperParams.k", self.k, *self.bounds.k, "m0 g / l0")
        _check_range("HopperParams.n_r", self.n_r, *self.bounds.n_r, "(gearbox ratio)")
        # at least the rest leg length: lower, the leg would have to be held compressed through flight
        _check_range("HopperParams.apex_height", self.apex_height, 1.0, 10.0, "l0")

    # derived quantities -------------------------------------------------------------------------
    @property
    def n(self) -> float:
        """Overall transmission ratio n = n_r n_l [rad / l0]."""
        return overall_ratio(self.n_r, self.transmission.n_l)

    @property
    def j_o(self) -> float:
        """Reflected rotor inertia n^2 j_rot [m0]."""
        return reflected_inertia(self.n_r, self.transmission.n_l, self.j_rot)

    @property
    def b(self) -> float:
        """Spring damping coefficient [m0 sqrt(g/l0)]."""
        return damping(self.k, self.m2, self.zeta)

    @property
    def eps_max(self) -> float:
        """Gearbox efficiency at maximum output torque (1 when frictionless)."""
        return max_efficiency(self.n_r, self.gamma, self.eta0) if self.transmission.friction else 1.0

    @property
    def T_f(self) -> float:
        """Coulomb gear friction torque [m0 g l0 / rad]."""
        return friction_torque(
            self.n_r, self.T_mmax, self.gamma, float(self.transmission.friction), self.eta0, self.T_c
        )

    @property
    def T_omax(self) -> float:
        """Maximum output torque of the gearbox n_r n_l T_mmax [m0 g l0 / rad... per l0]."""
        return self.n * self.T_mmax

    @property
    def friction_force(self) -> float:
        """Coulomb friction force at the leg, n_l T_f [m0 g]."""
        return self.transmission.n_l * self.T_f

    def with_design(self, k: float, n_r: float) -> HopperParams:
        """A copy with another spring stiffness and gearbox ratio."""
        return replace(self, k=float(k), n_r=float(n_r))

    def replace(self, **changes: Any) -> HopperParams:
        """A validated copy with some fields changed."""
        return replace(self, **changes)

    def built_with_k(self, k: float) -> HopperParams:
        """A validated copy with spring stiffness `k` [m0 g / l0], the upper bound on k raised to hold it: that
        bound is the optimiser's design space, not a limit of the hopper built (an optimum at the bound, k = 1000,
        is built stiffer in half the draws of a Monte Carlo of its errors). The lower bound stays: it keeps a
        spring a spring."""
        lo, hi = self.bounds.k
        return self.replace(k=k, bounds=replace(self.bounds, k=(lo, max(hi, k))))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the transmission and bounds as nested dicts). The friction law's eta0 and T_c are left
        out where they are the paper's (1 and 0): a hopper on the paper's law then writes, and hashes, the same
        dict as one whose files never had them (`from_dict` reads both)."""
        out = asdict(self)
        for name, paper in _PAPER_FRICTION_LAW.items():
            if out[name] == paper:
                del out[name]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HopperParams:
        """Inverse of `to_dict`; raises ParameterError on unknown or missing fields."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ParameterError(f"unknown HopperParams fields {sorted(unknown)}; known: {sorted(known)}")
        data = dict(data)
        if isinstance(data.get("transmission"), dict):
            data["transmission"] = Transmission(**data["transmission"])
        if isinstance(data.get("bounds"), dict):
            data["bounds"] = Bounds(**{k: tuple(v) for k, v in data["bounds"].items()})
        return cls(**data)


_PAPER_FRICTION_LAW = {"eta0": 1.0, "T_c": 0.0}


# --------------------------------------------------------------------------------------------------
# SI conversion and the paper's motor regressions.

PAPER_M0_KG = 5.0
PAPER_L0_M = 0.4
PAPER_G = 9.81
PAPER_MOTOR_MASS_KG = 0.6


@dataclass(frozen=True)
class Units:
    """The SI scale of the normalised units: total mass m0 [kg], rest leg length l0 [m], gravity g [m/s^2]."""

    m0: float = PAPER_M0_KG
    l0: float = PAPER_L0_M
    g: float = PAPER_G

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_positive(f"Units.{f.name}", getattr(self, f.name), "SI")

    @property
    def time_s(self) -> float:
        """One normalised time unit sqrt(l0/g) in seconds."""
        return math.sqrt(self.l0 / self.g)

    @property
    def force_n(self) -> float:
        """One force unit m0 g in newtons."""
        return self.m0 * self.g

    @property
    def energy_j(self) -> float:
        """One energy unit m0 g l0 in joules (also the torque unit, N m per rad)."""
        return self.m0 * self.g * self.l0

    @property
    def stiffness_n_per_m(self) -> float:
        return self.m0 * self.g / self.l0

    @property
    def inertia_kg_m2(self) -> float:
        return self.m0 * self.l0**2

    @property
    def angular_speed_rad_s(self) -> float:
        return 1.0 / self.time_s

    @property
    def motor_constant(self) -> float:
        """Unit of K (thermal power = T_m^2 / K): torque^2 / power = (N m)^2 / W."""
        return self.energy_j**2 / (self.energy_j / self.time_s)


def to_si(params: HopperParams, units: Units | None = None) -> dict[str, float]:
    """The physical parameters in SI units for a robot of the given scale (default: the paper's 5 kg, 0.4 m)."""
    u = units or Units()
    return {
        "m1_kg": params.m1 * u.m0,
        "m2_kg": params.m2 * u.m0,
        "k_n_per_m": params.k * u.stiffness_n_per_m,
        "b_n_s_per_m": params.b * u.force_n * u.time_s / u.l0,
        "n_rad_per_m": params.n / u.l0,
        "n_r": params.n_r,
        "j_rot_kg_m2": params.j_rot * u.inertia_kg_m2,
        "T_mmax_n_m": params.T_mmax * u.energy_j,
        "omega_mmax_rad_s": params.omega_mmax * u.angular_speed_rad_s,
        "K_n2m2_per_w": params.K * u.motor_constant,
        "T_f_n_m": params.T_f * u.energy_j,
        "apex_height_m": params.apex_height * u.l0,
    }


@dataclass(frozen=True)
class MotorSI:
    """A DC motor in SI units: K [(N m)^2 / W], j_rot [kg m^2], T_mmax [N m], omega_mmax [rad/s]."""

    K: float
    j_rot: float
    T_mmax: float
    omega_mmax: float


def motor_regression(motor_mass_kg: float) -> MotorSI:
    """The paper's regressions over Maxon RE/EC motors for a motor of the given mass [kg].

    K = 0.00567 m^1.80, j_rot = 2.85e-5 m^1.72, T_mmax = 0.570 m^1.20, omega_mmax = 1350 m^-0.182.
    Note: at m_m = 0.6 kg, j_rot and T_mmax reproduce Table 1 after normalisation but K and
    omega_mmax do not (see `regression_mismatch`); the reproduction uses Table 1.
    """
    _check_positive("motor_mass_kg", motor_mass_kg, "kg")
    m = motor_mass_kg
    return MotorSI(K=0.00567 * m**1.80, j_rot=2.85e-5 * m**1.72, T_mmax=0.570 * m**1.20, omega_mmax=1350.0 * m**-0.182)


def motor_params(motor_mass_kg: float, base: HopperParams | None = None, units: Units | None = None) -> HopperParams:
    """HopperParams with the motor sized by the paper's regressions (normalised by `units`)."""
    u = units or Units()
    motor = motor_regression(motor_mass_kg)
    return (base or HopperParams()).replace(
        K=motor.K / u.motor_constant,
        j_rot=motor.j_rot / u.inertia_kg_m2,
        T_mmax=motor.T_mmax / u.energy_j,
        omega_mmax=motor.omega_mmax / u.angular_speed_rad_s,
    )


def regression_mismatch(units: Units | None = None) -> dict[str, dict[str, float]]:
    """Table 1 against the regressions at the paper's 0.6 kg motor: {name: {table, regression, ratio}}."""
    table = HopperParams()
    reg = motor_params(PAPER_MOTOR_MASS_KG, table, units)
    out = {}
    for name in ("K", "j_rot", "T_mmax", "omega_mmax"):
        a, b = getattr(table, name), getattr(reg, name)
        out[name] = {"table": a, "regression": b, "ratio": b / a}
    return out
