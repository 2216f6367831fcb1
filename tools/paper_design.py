"""Write the paper's hopper as an SI design file (`examples/paper-<transmission>.toml`) for a robot of a given total
mass and leg length: the numbers come from `mjhop.model.params.HopperParams` through `Design.from_params`, so the
file converts back to the paper's normalised parameters (`tests/test_design.py` checks it).

    python tools/paper_design.py --transmission knee --mass-kg 5 --leg-m 0.5
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from mjhop.model.design import Design, design_to_toml
from mjhop.model.params import TRANSMISSIONS, HopperParams, Units


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--transmission", choices=sorted(TRANSMISSIONS), default="knee")
    ap.add_argument("--mass-kg", type=float, default=5.0, help="total mass m0 [kg]")
    ap.add_argument("--leg-m", type=float, default=0.5, help="leg rest length l0 [m]")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    if not (args.mass_kg > 0 and args.leg_m > 0):
        ap.error("--mass-kg and --leg-m must be above 0")
    params = HopperParams(transmission=TRANSMISSIONS[args.transmission])
    design = replace(
        Design.from_params(params, Units(args.mass_kg, args.leg_m)), motor_source="the paper's Table 1, in SI units"
    )
    header = (
        f"The paper's hopper (Table 1) with its {args.transmission} transmission, written in SI for a robot of "
        f"{args.mass_kg:g} kg and a leg of {args.leg_m:g} m.\n"
        "Made by `python tools/paper_design.py` from mjhop.model.params.HopperParams: it converts back to the\n"
        "paper's normalised parameters, so `mjhop design` on it solves the problems of models/optima."
    )
    out = args.out or Path("examples") / f"paper-{args.transmission}.toml"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(design_to_toml(design, header))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
