"""Identify the Eq. 5 aerodynamic derivatives of a JSBSim aircraft at a trim point and print them.

Usage: python tools/identify_airframe.py [AIRCRAFT] [SPEED_MPS] [ALTITUDE_M]
(default: c172x 50 300). For a model with book data (uavcosim/aircraft/aerosonde) the book's value is shown
beside the identified one, which validates the method (uavcosim.plants.jsbsim.JSBSimPlant.identify_airframe).
"""

from __future__ import annotations

import sys
from dataclasses import fields

from uavcosim.plants.base import InitialCondition
from uavcosim.plants.jsbsim import JSBSimPlant


def main(argv: list[str]) -> int:
    name = argv[0] if argv else "c172x"
    speed = float(argv[1]) if len(argv) > 1 else 50.0
    alt = float(argv[2]) if len(argv) > 2 else 300.0
    ic = InitialCondition(0.0, 0.0, 0.0, speed, alt)
    with JSBSimPlant(name) as plant:
        plant.reset(ic)
        book = plant.airframe if plant.airframe_source == "model" else None
        ident = plant.identify_airframe(ic) if book is not None else plant.airframe
        print(f"{name} at {speed:g} m/s, {alt:g} m (trim: {plant.trim_mode}, alpha "
              f"{plant.trim_alpha_rad * 57.29578:.2f} deg, throttle {plant.trim_command.throttle:.3f})")
        print(f"{'field':16s} {'identified':>12s}" + (f" {'model':>12s}" if book else ""))
        for f in fields(ident):
            if f.name == "name":
                continue
            row = f"{f.name:16s} {getattr(ident, f.name):12.5g}"
            if book is not None:
                row += f" {getattr(book, f.name):12.5g}"
            print(row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
