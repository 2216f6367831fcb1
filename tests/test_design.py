"""A hopper in SI units: the design file converts to the paper's normalised parameters and back (the identity),
the paper's hopper written in SI is the paper's hopper, and a bad file gets one line naming the field."""

import math
from dataclasses import fields, replace

import pytest

from mjhop.model.design import Design, DesignError, design_from_dict, design_to_dict, design_to_toml, load_design
from mjhop.model.params import TRANSMISSIONS, HopperParams, Units
from tests.conftest import EXAMPLES


def _close(a, b, rel=1e-12):
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_close(x, y, rel) for x, y in zip(a, b, strict=True))
    if isinstance(a, float | int) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=rel, abs_tol=0.0)
    return a == b


def _same_params(a: HopperParams, b: HopperParams) -> list[str]:
    """The fields (but k and n_r, which a design leaves to the optimiser) where two parameter sets differ."""
    out = []
    for f in fields(HopperParams):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name in ("k", "n_r"):
            continue
        if f.name == "bounds":
            if not all(_close(getattr(x, g.name), getattr(y, g.name)) for g in fields(x)):
                out.append("bounds")
        elif f.name == "transmission":
            if not (x.name == y.name and x.friction == y.friction and _close(x.n_l, y.n_l)):
                out.append("transmission")
        elif not _close(x, y):
            out.append(f.name)
    return out


def test_the_papers_hopper_written_in_si_is_the_papers_hopper():
    """examples/paper-knee.toml (5 kg, 0.5 m, made by tools/paper_design.py) converts to Table 1 with the knee
    transmission to 1e-12 in every parameter: its problems are those of models/optima."""
    design = load_design(EXAMPLES / "paper-knee.toml")
    assert _same_params(design.params(), HopperParams(transmission=TRANSMISSIONS["knee"])) == []
    assert design.units == Units(5.0, 0.5, 9.81)


@pytest.mark.parametrize("name", ["frictionless", "ballscrew", "knee"])
def test_si_to_normalised_to_si_is_the_identity(name):
    """Design -> HopperParams -> Design gives every SI field back (to rounding), for each friction law; and the
    other way round, HopperParams -> Design -> HopperParams."""
    params = HopperParams(transmission=TRANSMISSIONS[name])
    for units in (Units(5.0, 0.5, 9.81), Units(2.2, 0.3, 9.81), Units(40.0, 0.9, 3.71)):
        design = Design.from_params(params, units)
        assert _same_params(design.params(), params) == []
        for law in (
            {},
            {"friction": "efficiency", "efficiency": 0.81},
            {"friction": "coulomb", "friction_torque_nm": 0.02},
        ):
            if not params.transmission.friction and law:
                continue
            d = replace(design, **law)
            back = Design.from_params(d.params(), d.units)
            assert all(_close(getattr(back, f.name), getattr(d, f.name)) for f in fields(Design)), law


def test_a_design_file_reads_back_what_it_writes(tmp_path):
    design = load_design(EXAMPLES / "small-leg.toml")
    path = tmp_path / "again.toml"
    path.write_text(design_to_toml(design, "a copy"))
    assert load_design(path) == design
    assert design_from_dict(design_to_dict(design)) == design


def test_a_datasheet_motor_becomes_the_motor_constant_and_speed_in_si():
    """K = k_T^2 / R (copper loss I^2 R = T^2 R / k_T^2) and rpm -> rad/s, from the small leg's datasheet lines."""
    design = load_design(EXAMPLES / "small-leg.toml")
    assert design.motor_constant_nm2_per_w == pytest.approx(0.0404**2 / 0.573)
    assert design.max_speed_rad_s == pytest.approx(10000 * 2 * math.pi / 60)
    p, u = design.params(), design.units
    assert p.K * u.motor_constant == pytest.approx(0.0404**2 / 0.573)
    assert p.T_mmax * u.energy_j == pytest.approx(0.40)
    assert p.transmission.n_l == pytest.approx(10.0 * 0.3)  # rad/m x l0


def _paper_tables() -> dict:
    return design_to_dict(load_design(EXAMPLES / "paper-knee.toml"))


def _edit(change):
    tables = _paper_tables()
    change(tables)
    return tables


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda t: t["robot"].pop("body_mass_kg"), "[robot] body_mass_kg is missing"),
        (
            lambda t: t["robot"].update(leg_length_mm=500),
            "[robot] leg_length_mm: unknown field; did you mean leg_length_m",
        ),
        (lambda t: t["robot"].update(foot_mass_kg=-0.2), "[robot] foot_mass_kg = -0.2: need a number above 0"),
        (lambda t: t["robot"].update(body_mass_kg="heavy"), "[robot] body_mass_kg = 'heavy': need a number"),
        (lambda t: t["motor"].update(peak_torque_nm=1e-4), "the motor cannot lift the robot"),
        (lambda t: t["motor"].update(torque_constant_nm_per_a=0.03), "give either torque_constant_nm_per_a"),
        (lambda t: t["motor"].update(max_speed_rpm=3000), "give the speed limit once"),
        (lambda t: t["transmission"].update(friction="magic"), "friction = 'magic': use one of"),
        (
            lambda t: t["transmission"].update(gear_ratio_range=[30, 10]),
            "gear_ratio_range = [30.0, 10.0]: need [low, high]",
        ),
        (lambda t: t["robot"].update(leg_travel_m=[0.6, 0.7]), "the rest length 0.5 m must lie inside it"),
        (lambda t: t["hop"].update(apex_height_m=0.4), "[hop] apex_height_m (in leg rest lengths)"),
        (lambda t: t["hop"].update(cost_functions=["speed"]), "cost_functions = ['speed']"),
        (lambda t: t["spring"].update(damping_ratio=-0.1), "[spring] damping_ratio"),
        (lambda t: t.update(colour="red"), "unknown top-level entries ['colour']"),
    ],
)
def test_a_bad_design_names_the_field(change, message):
    with pytest.raises(DesignError) as info:
        design_from_dict(_edit(change))
    assert message in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_a_bad_file_names_the_file(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text("name = \n")
    with pytest.raises(DesignError, match=r"broken\.toml: not a TOML file"):
        load_design(broken)
    with pytest.raises(DesignError, match=r"nowhere\.toml: no such design file"):
        load_design(tmp_path / "nowhere.toml")
    weak = tmp_path / "weak.toml"
    weak.write_text(
        design_to_toml(design_from_dict(_paper_tables())).replace("peak_torque_nm = 0.3850425", "peak_torque_nm = 1e-5")
    )
    with pytest.raises(DesignError, match=r"weak\.toml: \[motor\] peak_torque_nm"):
        load_design(weak)
