"""A hopper as its designer describes it, in SI units (`Design`, read from a TOML design file by `load_design`):
the masses, the leg, the motor's datasheet values, the transmission, the hop wanted and the cost functions to
solve. `Design.params()` gives the one parameter object (`HopperParams`, the paper's normalised units) and the SI
scale it is normalised by (`Units`: m0 the total mass, l0 the leg's rest length, g); `Design.from_params` goes
back, so SI -> normalised -> SI is the identity.

A design file, every field in SI with its unit in its name (`examples/` holds two):

    name = "small-leg"                  # names the problems and files: <name>-<actuator>-<cost>

    [robot]
    body_mass_kg = 4.5                  # m1: everything the spring carries (the motor included)
    foot_mass_kg = 0.5                  # m2: everything below the spring
    leg_length_m = 0.5                  # l0: the leg's rest length
    leg_travel_m = [0.25, 0.575]        # the shortest and longest leg (default: 0.5 and 1.15 rest lengths)
    gravity_m_s2 = 9.81                 # (default)

    [spring]
    damping_ratio = 0.2                 # zeta: b = 2 zeta sqrt(k m2)
    stiffness_range_n_per_m = [0.1, 98000]   # where the optimiser may choose k (default: 1e-4 to 1000 m0 g / l0)
    motor_side_travel_m = 0.075         # SEA only: the motor-side slider's travel each way (default 0.15 l0)

    [motor]                             # from its datasheet
    torque_constant_nm_per_a = 0.0302   # k_T; with the terminal resistance it gives K = k_T^2 / R
    terminal_resistance_ohm = 0.386     # (or give motor_constant_nm2_per_w = K directly)
    rotor_inertia_kg_m2 = 3.33e-6
    peak_torque_nm = 0.4                # the torque limit T_mmax
    max_speed_rpm = 15000               # the speed limit (or max_speed_rad_s)
    source = "maker, part number, datasheet date"

    [transmission]
    leg_ratio_rad_per_m = 4.0           # n_l: gearbox-output radians per metre of leg travel (the leg's lever)
    gear_ratio_range = [1, 200]         # where the optimiser may choose the gearbox ratio n_r
    friction = "paper"                  # "none", "paper" (eps_max = n_r^gamma), "efficiency" or "coulomb"
    efficiency_exponent = -0.0952       # "paper": gamma
    efficiency = 0.8                    # "efficiency": eps_max, the same at every ratio
    friction_torque_nm = 0.05           # "coulomb": the Coulomb torque at the gearbox output

    [hop]
    apex_height_m = 0.65                # the body's apex height, at least the leg's rest length
    cost_functions = ["mech", "therm", "el"]

A bad file gets one line naming the file and the field: a missing or unknown field (a unit other than the one in
the name is an unknown field: `leg_length_mm`), a value of the wrong type or out of range, or a motor that
cannot hold the robot up even at the largest gear ratio.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from mjhop.model.params import (
    COST_FUNCTIONS,
    Bounds,
    HopperParams,
    ParameterError,
    Transmission,
    Units,
    friction_torque,
    overall_ratio,
)

FRICTION_LAWS = ("none", "paper", "efficiency", "coulomb")
RPM = 2.0 * math.pi / 60.0  # rad/s per rev/min
_PAPER = HopperParams()
_PAPER_BOUNDS = Bounds()


class DesignError(ParameterError):
    """A design file that cannot describe a hopper: the message names the file and the field."""


@dataclass(frozen=True)
class Design:
    """A hopper in SI units (the fields are the design file's, with the motor's constant K = k_T^2 / R and its
    speed limit in rad/s). See the module docstring for each field's meaning."""

    name: str
    body_mass_kg: float
    foot_mass_kg: float
    leg_length_m: float
    damping_ratio: float
    motor_constant_nm2_per_w: float
    rotor_inertia_kg_m2: float
    peak_torque_nm: float
    max_speed_rad_s: float
    leg_ratio_rad_per_m: float
    gear_ratio_range: tuple[float, float]
    apex_height_m: float
    friction: str = "paper"
    efficiency_exponent: float = _PAPER.gamma
    efficiency: float = 1.0
    friction_torque_nm: float = 0.0
    leg_travel_m: tuple[float, float] | None = None
    stiffness_range_n_per_m: tuple[float, float] | None = None
    motor_side_travel_m: float | None = None
    gravity_m_s2: float = 9.81
    cost_functions: tuple[str, ...] = COST_FUNCTIONS
    motor_source: str = ""

    def __post_init__(self) -> None:
        if not self.name or not all(c.isalnum() or c in "-_=." for c in self.name):
            raise DesignError(f"name = {self.name!r}: use letters, digits and - _ . = (it names files)")
        if self.friction not in FRICTION_LAWS:
            raise DesignError(f"[transmission] friction = {self.friction!r}: use one of {', '.join(FRICTION_LAWS)}")
        unknown = set(self.cost_functions) - set(COST_FUNCTIONS)
        if unknown or not self.cost_functions:
            raise DesignError(f"[hop] cost_functions = {list(self.cost_functions)}: use some of {list(COST_FUNCTIONS)}")
        object.__setattr__(self, "_params", self._normalised())  # every range and the motor's strength, checked here

    @property
    def units(self) -> Units:
        """The SI scale of the normalised units: m0 the total mass, l0 the rest leg length, g."""
        return Units(self.body_mass_kg + self.foot_mass_kg, self.leg_length_m, self.gravity_m_s2)

    def params(self) -> HopperParams:
        """The design in the paper's normalised units (its k and n_r only defaults inside their ranges: the
        optimiser chooses them), converted once, when the design is made."""
        return self._params

    def _normalised(self) -> HopperParams:
        u = self.units
        bounds = self._bounds(u)
        transmission = Transmission(self.name, self.leg_ratio_rad_per_m * u.l0, self.friction != "none")
        law = {
            "none": (_PAPER.gamma, 1.0, 0.0),
            "paper": (self.efficiency_exponent, 1.0, 0.0),
            "efficiency": (0.0, self.efficiency, 0.0),
            "coulomb": (0.0, 1.0, self.friction_torque_nm / u.energy_j),
        }[self.friction]
        try:
            params = HopperParams(
                k=math.sqrt(bounds.k[0] * bounds.k[1]),
                n_r=math.sqrt(bounds.n_r[0] * bounds.n_r[1]),
                transmission=transmission,
                m1=self.body_mass_kg / u.m0,
                m2=self.foot_mass_kg / u.m0,
                zeta=self.damping_ratio,
                K=self.motor_constant_nm2_per_w / u.motor_constant,
                j_rot=self.rotor_inertia_kg_m2 / u.inertia_kg_m2,
                T_mmax=self.peak_torque_nm / u.energy_j,
                omega_mmax=self.max_speed_rad_s * u.time_s,
                gamma=law[0],
                eta0=law[1],
                T_c=law[2],
                apex_height=self.apex_height_m / u.l0,
                bounds=bounds,
            )
        except ParameterError as exc:
            raise DesignError(_in_si(str(exc))) from None
        _check_strength(params)
        return params

    def _bounds(self, u: Units) -> Bounds:
        leg = self.leg_travel_m or tuple(v * u.l0 for v in _PAPER_BOUNDS.l)
        k = self.stiffness_range_n_per_m or tuple(v * u.stiffness_n_per_m for v in _PAPER_BOUNDS.k)
        travel = self.motor_side_travel_m if self.motor_side_travel_m is not None else _PAPER_BOUNDS.u[1] * u.l0
        for label, pair in (
            ("[robot] leg_travel_m", leg),
            ("[spring] stiffness_range_n_per_m", k),
            ("[transmission] gear_ratio_range", self.gear_ratio_range),
        ):
            if not (len(pair) == 2 and all(math.isfinite(v) and v > 0 for v in pair) and pair[0] < pair[1]):
                raise DesignError(f"{label} = {list(pair)}: need [low, high] with 0 < low < high")
        if self.gear_ratio_range[0] < 1:
            raise DesignError(
                f"[transmission] gear_ratio_range = {list(self.gear_ratio_range)}: gearbox ratios are 1 or more"
            )
        if not (math.isfinite(travel) and travel > 0):
            raise DesignError(f"[spring] motor_side_travel_m = {travel!r}: need a travel above 0 m")
        if not leg[0] < self.leg_length_m < leg[1]:
            raise DesignError(
                f"[robot] leg_travel_m = {list(leg)}: the rest length {self.leg_length_m:g} m must lie inside it"
            )
        return Bounds(
            u=(-travel / u.l0, travel / u.l0),
            l=(leg[0] / u.l0, leg[1] / u.l0),
            k=(k[0] / u.stiffness_n_per_m, k[1] / u.stiffness_n_per_m),
            n_r=tuple(float(v) for v in self.gear_ratio_range),
        )

    @classmethod
    def from_params(
        cls, params: HopperParams, units: Units, *, cost_functions: tuple[str, ...] = COST_FUNCTIONS
    ) -> Design:
        """The design whose `params()` are `params` (up to its default k and n_r) at the SI scale `units`; the
        friction law is read back from (gamma, eta0, T_c): 'coulomb' where T_c is set, 'efficiency' where gamma
        is 0 and eta0 below 1, else 'paper' (or 'none' without friction)."""
        u, b, t = units, params.bounds, params.transmission
        friction = "none"
        if t.friction:
            friction = (
                "coulomb" if params.T_c > 0 else "efficiency" if params.gamma == 0 and params.eta0 < 1 else "paper"
            )
        return cls(
            name=t.name,
            body_mass_kg=params.m1 * u.m0,
            foot_mass_kg=params.m2 * u.m0,
            leg_length_m=u.l0,
            damping_ratio=params.zeta,
            motor_constant_nm2_per_w=params.K * u.motor_constant,
            rotor_inertia_kg_m2=params.j_rot * u.inertia_kg_m2,
            peak_torque_nm=params.T_mmax * u.energy_j,
            max_speed_rad_s=params.omega_mmax / u.time_s,
            leg_ratio_rad_per_m=t.n_l / u.l0,
            gear_ratio_range=b.n_r,
            apex_height_m=params.apex_height * u.l0,
            friction=friction,
            efficiency_exponent=params.gamma if friction == "paper" else _PAPER.gamma,
            efficiency=params.eta0 if friction == "efficiency" else 1.0,
            friction_torque_nm=params.T_c * u.energy_j if friction == "coulomb" else 0.0,
            leg_travel_m=(b.l[0] * u.l0, b.l[1] * u.l0),
            stiffness_range_n_per_m=(b.k[0] * u.stiffness_n_per_m, b.k[1] * u.stiffness_n_per_m),
            motor_side_travel_m=b.u[1] * u.l0,
            gravity_m_s2=u.g,
            cost_functions=cost_functions,
        )


def lifting_force(params: HopperParams) -> tuple[float, float]:
    """(the largest force [m0 g] the motor can push the leg with while lifting, the gear ratio that gives it):
    n T_mmax - n_l T_f over the gear ratio range (the friction opposes the motion; with the paper's law it grows
    with n_r, so the best ratio can lie inside the range)."""
    ratios = np.geomspace(*params.bounds.n_r, 400)
    t, friction = params.transmission, float(params.transmission.friction)
    T_f = friction_torque(ratios, params.T_mmax, params.gamma, friction, params.eta0, params.T_c)
    forces = overall_ratio(ratios, t.n_l) * params.T_mmax - t.n_l * T_f
    best = int(np.argmax(forces))
    return float(forces[best]), float(ratios[best])


def _check_strength(params: HopperParams) -> None:
    """A motor that cannot lift the robot's weight at any gear ratio in the range cannot make it hop: in stance the
    leg must push the body up against its weight, and nothing else restores the energy the damper and the
    touchdown take."""
    force, n_r = lifting_force(params)
    if force < params.m1 + params.m2:  # in m0 g: the weight is 1
        raise DesignError(
            f"[motor] peak_torque_nm: the motor cannot lift the robot: its strongest push on the leg (at gear "
            f"ratio {n_r:.3g}) is {force:.3g} of the robot's weight; give a stronger motor, another "
            "gear_ratio_range or a larger leg_ratio_rad_per_m"
        )


def _in_si(message: str) -> str:
    """A HopperParams error said in the design file's words (its fields are normalised)."""
    names = {
        "HopperParams.m1": "[robot] body_mass_kg",
        "HopperParams.m2": "[robot] foot_mass_kg",
        "HopperParams.zeta": "[spring] damping_ratio",
        "HopperParams.K": "[motor] motor_constant (k_T^2 / R)",
        "HopperParams.j_rot": "[motor] rotor_inertia_kg_m2",
        "HopperParams.T_mmax": "[motor] peak_torque_nm",
        "HopperParams.omega_mmax": "[motor] max_speed",
        "HopperParams.gamma": "[transmission] efficiency_exponent",
        "HopperParams.eta0": "[transmission] efficiency",
        "HopperParams.T_c": "[transmission] friction_torque_nm",
        "HopperParams.apex_height": "[hop] apex_height_m (in leg rest lengths)",
        "Transmission.n_l": "[transmission] leg_ratio_rad_per_m (times the leg length)",
    }
    for normalised, si in names.items():
        message = message.replace(normalised, si)
    return message


# --- the file ------------------------------------------------------------------------------------------------

_SECTIONS: dict[str, dict[str, str]] = {
    # section: {file key: what it is, for the error of a missing one ("" : optional)}
    "robot": {
        "body_mass_kg": "the mass the spring carries [kg]",
        "foot_mass_kg": "the mass below the spring [kg]",
        "leg_length_m": "the leg's rest length [m]",
        "leg_travel_m": "",
        "gravity_m_s2": "",
    },
    "spring": {
        "damping_ratio": "the spring's damping ratio zeta [-]",
        "stiffness_range_n_per_m": "",
        "motor_side_travel_m": "",
    },
    "motor": {
        "torque_constant_nm_per_a": "",
        "terminal_resistance_ohm": "",
        "motor_constant_nm2_per_w": "",
        "rotor_inertia_kg_m2": "the rotor's inertia [kg m^2]",
        "peak_torque_nm": "the motor's torque limit [N m]",
        "max_speed_rpm": "",
        "max_speed_rad_s": "",
        "source": "",
    },
    "transmission": {
        "leg_ratio_rad_per_m": "gearbox-output radians per metre of leg travel [rad/m]",
        "gear_ratio_range": "the gearbox ratios the optimiser may choose from, [low, high]",
        "friction": "",
        "efficiency_exponent": "",
        "efficiency": "",
        "friction_torque_nm": "",
    },
    "hop": {"apex_height_m": "the body's apex height [m]", "cost_functions": ""},
}


def load_design(path: str | Path) -> Design:
    """The design in a TOML file; DesignError (one line: the file and the field) for a file that is not one."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise DesignError(f"{path}: no such design file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DesignError(f"{path}: not a TOML file ({exc})") from None
    try:
        return design_from_dict(data)
    except DesignError as exc:
        raise DesignError(f"{path}: {exc}") from None


def design_from_dict(data: dict[str, Any]) -> Design:
    """The design a parsed design file describes (see the module docstring)."""
    unknown = set(data) - {"name", *_SECTIONS}
    if unknown:
        raise DesignError(f"unknown top-level entries {sorted(unknown)}: use name and [{'], ['.join(_SECTIONS)}]")
    sections = {}
    for section, keys in _SECTIONS.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise DesignError(f"[{section}] must be a table of fields")
        for key in set(table) - set(keys):
            hint = _near(key, keys)
            raise DesignError(f"[{section}] {key}: unknown field{hint}")
        for key, what in keys.items():
            if what and key not in table:
                raise DesignError(f"[{section}] {key} is missing: {what}")
        sections[section] = table
    robot, spring, motor, trans, hop = (sections[s] for s in _SECTIONS)
    if not isinstance(data.get("name"), str):
        raise DesignError('name is missing: a name for the design\'s problems and files, e.g. name = "my-leg"')
    values = {
        "name": data["name"],
        "body_mass_kg": _number(robot, "robot", "body_mass_kg"),
        "foot_mass_kg": _number(robot, "robot", "foot_mass_kg"),
        "leg_length_m": _number(robot, "robot", "leg_length_m"),
        "damping_ratio": _number(spring, "spring", "damping_ratio", positive=False),
        "motor_constant_nm2_per_w": _motor_constant(motor),
        "rotor_inertia_kg_m2": _number(motor, "motor", "rotor_inertia_kg_m2"),
        "peak_torque_nm": _number(motor, "motor", "peak_torque_nm"),
        "max_speed_rad_s": _max_speed(motor),
        "leg_ratio_rad_per_m": _number(trans, "transmission", "leg_ratio_rad_per_m"),
        "gear_ratio_range": _pair(trans, "transmission", "gear_ratio_range"),
        "apex_height_m": _number(hop, "hop", "apex_height_m"),
        "friction": _text(trans, "transmission", "friction", "paper"),
        "motor_source": _text(motor, "motor", "source", ""),
    }
    optional = {
        "gravity_m_s2": (robot, "robot", _number),
        "leg_travel_m": (robot, "robot", _pair),
        "stiffness_range_n_per_m": (spring, "spring", _pair),
        "motor_side_travel_m": (spring, "spring", _number),
        "efficiency_exponent": (trans, "transmission", _any_sign),
        "efficiency": (trans, "transmission", _number),
        "friction_torque_nm": (trans, "transmission", _any_sign),
    }
    for key, (table, section, read) in optional.items():
        if key in table:
            values[key] = read(table, section, key)
    law_needs = {"paper": "efficiency_exponent", "efficiency": "efficiency", "coulomb": "friction_torque_nm"}
    need = law_needs.get(values["friction"])
    if need and need not in trans:
        raise DesignError(f"[transmission] {need} is missing: friction = {values['friction']!r} needs it")
    if "cost_functions" in hop:
        costs = hop["cost_functions"]
        if not (isinstance(costs, list) and all(isinstance(c, str) for c in costs)):
            raise DesignError(f"[hop] cost_functions = {costs!r}: a list of names, some of {list(COST_FUNCTIONS)}")
        values["cost_functions"] = tuple(costs)
    return Design(**values)


def design_to_dict(design: Design) -> dict[str, Any]:
    """The design file's tables (the motor by its constant K and its speed in rad/s): `design_from_dict` of it
    gives the same design."""
    d = {f.name: getattr(design, f.name) for f in fields(design)}
    out: dict[str, Any] = {"name": d["name"]}
    out["robot"] = {k: d[k] for k in ("body_mass_kg", "foot_mass_kg", "leg_length_m", "leg_travel_m", "gravity_m_s2")}
    out["spring"] = {k: d[k] for k in ("damping_ratio", "stiffness_range_n_per_m", "motor_side_travel_m")}
    out["motor"] = {
        "motor_constant_nm2_per_w": d["motor_constant_nm2_per_w"],
        "rotor_inertia_kg_m2": d["rotor_inertia_kg_m2"],
        "peak_torque_nm": d["peak_torque_nm"],
        "max_speed_rad_s": d["max_speed_rad_s"],
        "source": d["motor_source"],
    }
    law = ("friction", "efficiency_exponent", "efficiency", "friction_torque_nm")
    out["transmission"] = {k: d[k] for k in ("leg_ratio_rad_per_m", "gear_ratio_range", *law)}
    out["hop"] = {"apex_height_m": d["apex_height_m"], "cost_functions": list(d["cost_functions"])}
    for table in out.values():
        if isinstance(table, dict):
            for key in [k for k, v in table.items() if v is None]:
                del table[key]
            for key, v in table.items():
                if isinstance(v, tuple):
                    table[key] = list(v)
    return out


def _number(table: dict, section: str, key: str, *, positive: bool = True) -> float:
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DesignError(f"[{section}] {key} = {value!r}: need a number")
    if positive and not value > 0:
        raise DesignError(f"[{section}] {key} = {value!r}: need a number above 0")
    return float(value)


def _any_sign(table: dict, section: str, key: str) -> float:
    """A number of either sign (its range is checked where it becomes a parameter)."""
    return _number(table, section, key, positive=False)


def _pair(table: dict, section: str, key: str) -> tuple[float, float]:
    value = table[key]
    if not (isinstance(value, list) and len(value) == 2):
        raise DesignError(f"[{section}] {key} = {value!r}: need [low, high]")
    return (_number({key: value[0]}, section, key), _number({key: value[1]}, section, key))


def _text(table: dict, section: str, key: str, default: str) -> str:
    value = table.get(key, default)
    if not isinstance(value, str):
        raise DesignError(f"[{section}] {key} = {value!r}: need a text")
    return value


def _motor_constant(motor: dict) -> float:
    """K = k_T^2 / R [(N m)^2 / W] (copper loss T^2 / K), from the torque constant and the terminal resistance or
    given directly."""
    given = "motor_constant_nm2_per_w" in motor
    pair = {"torque_constant_nm_per_a", "terminal_resistance_ohm"} & set(motor)
    if given == bool(pair) or (pair and len(pair) < 2):
        raise DesignError(
            "[motor] give either torque_constant_nm_per_a and terminal_resistance_ohm (K = k_T^2 / R) or "
            "motor_constant_nm2_per_w, not both or neither"
        )
    if given:
        return _number(motor, "motor", "motor_constant_nm2_per_w")
    k_t = _number(motor, "motor", "torque_constant_nm_per_a")
    return k_t**2 / _number(motor, "motor", "terminal_resistance_ohm")


def _max_speed(motor: dict) -> float:
    if ("max_speed_rpm" in motor) == ("max_speed_rad_s" in motor):
        raise DesignError("[motor] give the speed limit once: max_speed_rpm or max_speed_rad_s")
    if "max_speed_rpm" in motor:
        return _number(motor, "motor", "max_speed_rpm") * RPM
    return _number(motor, "motor", "max_speed_rad_s")


def _near(key: str, keys: dict[str, str]) -> str:
    """'; did you mean X?' for a key that shares its stem with a known one (another unit, a typo's prefix)."""
    stem = key.rsplit("_", 1)[0]
    close = [k for k in keys if k.startswith(stem) or key.startswith(k.rsplit("_", 1)[0])]
    return f"; did you mean {close[0]}? (units are SI, in the name)" if close else f"; known: {', '.join(keys)}"


def design_to_toml(design: Design, header: str = "") -> str:
    """The design as a design file (`design_to_dict`; floats written so they read back exactly), below the
    comment lines of `header`."""
    import json

    def value(v: Any) -> str:
        if isinstance(v, str):
            return json.dumps(v)  # a TOML basic string
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v))

    tables = design_to_dict(design)
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines.append(f"name = {value(tables.pop('name'))}")
    for section, table in tables.items():
        lines += ["", f"[{section}]", *(f"{key} = {value(v)}" for key, v in table.items())]
    return "\n".join(lines) + "\n"
