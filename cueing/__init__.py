"""Motion cueing for driving simulators.

The control loop this package implements, one module per box::

    vehicle ──f, ω──▶ algorithms (cueing) ──pose demand──▶ hexapod ──leg demands──▶ platform
       │                                                                          │
       └────────── vestibular (car driver) ── metrics ── vestibular (sim driver) ◀┘

Library layer only: no FMI import anywhere in this package except :mod:`cueing.cosim`
(the fmpy master) and :mod:`cueing.cli`. Modules use relative imports so that
``build_fmu.py`` can vendor the package into each FMU under a unique name.

Conventions (see docs/conventions.md): SI units, angles in radians; vehicle axes per
ISO 8855 (x forward, y left, z up); specific force ``f = a - g`` so a car at rest has
``f_z = +9.81 m/s^2``; platform pose ``[surge, sway, heave, roll, pitch, yaw]`` relative
to the neutral point, in [m] and [rad]; pose rates are time derivatives of those six
numbers (Euler-angle rates, not body rates); time grids are ``t = k*h``.
"""

__version__ = "0.1.0"
