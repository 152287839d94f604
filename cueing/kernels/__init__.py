"""Compiled per-sample kernels: the arithmetic every 1 kHz sample runs, in C.

What runs every sample of the chain -- the hexapod's inverse kinematics, Jacobian and
``J_dot q_dot`` (:func:`kinematics`), Newton forward kinematics
(:func:`forward_kinematics`), the Hexapod FMU's leg demands (:func:`leg_demand`), the
platform's servo loops with forward kinematics and cab motion (:func:`platform_step`), the
safety layer's consistency test and tracking reference (:func:`safety_track`), admissible
leg-acceleration intervals (:func:`safety_bounds`), its candidates
(:func:`safety_candidate`), exact checks of a candidate
(:func:`safety_evaluate`) and report of its corrections (:func:`safety_report`), with
:func:`frobenius_distance` for its singular-value bound and :func:`solve6`; its whole
limiting branch, candidates, back-offs and brake (:func:`safety_limit`), and its
singularity-distance constraint (:func:`safety_regular`, with :func:`sigma_min`, a Jacobi
SVD)), and the
discrete state-space updates of the vestibular and classical washout filters
(:func:`ss_step`) and the washout's tilt coordination and Euler-rate integration
(:func:`classical_advance`), the Vehicle's sample of its motion table
(:func:`motion_sample`), and the coupled MPC's per-leg constraint rows along its plan
(:func:`mpc_leg_rows`) and its loop steps between solves (:func:`mpc_advance`) --
is one call into the C extension ``_ckernels`` (``_ckernels.c``)
instead of tens of small numpy operations.

Every kernel has a numpy twin of the same name and signature in :mod:`.reference`, the
readable version of the formulas, and ``tests/test_kernels.py`` checks that the two agree
to 1e-12. :data:`BACKEND` says which one the models run:

* ``"c"``: the extension, built by ``pip install -e .`` (``setup.py``) for the library
  and by ``build_fmu.py`` into every FMU (compiled ahead: nothing is compiled when an FMU
  is loaded, so a host that unpacks the FMU into a fresh folder on every load pays only
  the ``dlopen``);
* ``"numpy"``: the reference, when the extension is not built (a warning says so) or
  when the environment variable ``CUEING_KERNELS=numpy`` asks for it.

Why C and not numba: measured on this project's 2-core VM, numba's import plus the JIT
compilation of one small kernel took 2.5 s at the first call of every new process, and
its on-disk cache is keyed by the source file's path and time stamp, which an FMU
unpacked into a fresh temporary folder never hits; a CPython extension compiled with the
FMU loads in milliseconds and calls at the same cost (about 1 us). See
``docs/kernels.md``.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

from . import reference

__all__ = [
    "BACKEND",
    "all_finite",
    "classical_advance",
    "forward_kinematics",
    "frobenius_distance",
    "kinematics",
    "leg_demand",
    "motion_sample",
    "mpc_advance",
    "mpc_leg_rows",
    "platform_step",
    "reference",
    "safety_bounds",
    "safety_candidate",
    "safety_evaluate",
    "safety_limit",
    "safety_regular",
    "safety_report",
    "safety_track",
    "sigma_min",
    "solve6",
    "ss_step",
]

import importlib

_compiled: Any = None
_import_error = ""
try:
    _compiled = importlib.import_module(f"{__name__}._ckernels")
except ImportError as _exc:  # not built (no C compiler at install time)
    _import_error = str(_exc)

if os.environ.get("CUEING_KERNELS", "").strip().lower() == "numpy":
    _impl: Any = reference
elif _compiled is not None:
    _impl = _compiled
else:
    warnings.warn(
        "cueing.kernels: the compiled kernels are not built (" + _import_error + "); "
        "running the numpy reference, several times slower per sample. Build them with "
        "`pip install -e .` (needs a C compiler).",
        RuntimeWarning,
        stacklevel=2,
    )
    _impl = reference

#: ``"c"`` (compiled extension) or ``"numpy"`` (the reference of :mod:`.reference`).
BACKEND: str = "c" if _impl is _compiled else "numpy"

kinematics = _impl.kinematics
classical_advance = _impl.classical_advance
forward_kinematics = _impl.forward_kinematics
leg_demand = _impl.leg_demand
mpc_leg_rows = _impl.mpc_leg_rows
mpc_advance = _impl.mpc_advance
platform_step = _impl.platform_step
safety_evaluate = _impl.safety_evaluate
safety_track = _impl.safety_track
safety_bounds = _impl.safety_bounds
safety_candidate = _impl.safety_candidate
safety_regular = _impl.safety_regular
safety_limit = _impl.safety_limit
sigma_min = _impl.sigma_min
all_finite = _impl.all_finite
safety_report = _impl.safety_report
frobenius_distance = _impl.frobenius_distance
solve6 = _impl.solve6
ss_step = _impl.ss_step
motion_sample = _impl.motion_sample
