"""Hexapod FMU: 6-DOF pose demand -> six leg demands, limit utilisation and violation flag.

Thin slave: the kinematics are :class:`cueing.hexapod.Hexapod`.

Bad demands are never passed on (``leg_demand_fault_code``, per sample):

* 1, non-finite: a NaN or inf in the pose demand (or leg demands that come out non-finite)
  -> the leg length demands hold their last valid values, leg velocity and acceleration
  demands are zero;
* 2, unreachable: a leg length outside the stroke ``[min_length, max_length]`` -> that leg's
  length demand is clamped to the end of its stroke, its velocity and acceleration demands
  are zero (the leg is held at the end instead of being driven into its end stop).

Velocity and acceleration demands beyond the limits are passed on and flagged only
(``limit_violation``; the servo limits them physically, and the Cueing FMU's safety layer
keeps them inside). The utilisation outputs and ``limit_violation`` describe the demand as
received (a non-finite demand counts as a violation). The first sample with a fault of each
code logs one message and makes that ``doStep`` return fmi2Discard; later ones are counted
in ``leg_demand_fault_count``.
"""

from __future__ import annotations

# isort: off
import fmu_common as _first  # noqa: F401  (first: imports python-control without slycot)

# isort: on

import numpy as np
from fmu_common import (
    Cell,
    CueingSlave,
    ParameterError,
    add_hexapod_parameters,
    demand,
    direct_address,
    dof_units,
    hexapod_parameter_values,
    hold_module_namespace,
    leg,
)
from pythonfmu.default_experiment import DefaultExperiment

import cueing.hexapod as hexapod

hold_module_namespace(globals())  # pythonfmu 0.7 refcount bug, see fmu_common


class Hexapod(CueingSlave):
    description = (
        "Hexapod inverse kinematics: pose demand -> leg length, rate, acceleration demands"
    )
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)
    # the usual sample in one compiled call (cueing/kernels/_ckernels.c, direct_hexapod)
    _DIRECT_STEP = "hexapod"
    # the flags and counters live in the int64 array _hx (the direct step updates them)
    violation = Cell("_hx", 0, bool)
    violation_count = Cell("_hx", 1, int)
    fault_code = Cell("_hx", 2, int)
    fault_count = Cell("_hx", 3, int)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        add_hexapod_parameters(self, hexapod.default_parameters())
        self._hx = np.zeros(4, dtype=np.int64)
        self.pose = np.zeros(6)
        self.pose_rate = np.zeros(6)
        self.pose_acc = np.zeros(6)
        self.model = hexapod.default_hexapod()
        self.length = self.model.neutral_leg_lengths.copy()
        self.velocity = np.zeros(6)
        self.acceleration = np.zeros(6)
        self.utilisation = np.zeros((3, 6))
        self.violation = False
        self.violation_count = 0
        self.fault_code = 0
        self.fault_count = 0
        self.fault_logged: set[int] = set()
        self.add_vector_inputs(demand("pose"), self.pose, dof_units("pose"), "Pose demand")
        self.add_vector_inputs(
            demand("velocity"), self.pose_rate, dof_units("velocity"), "Pose rate demand"
        )
        self.add_vector_inputs(
            demand("acceleration"),
            self.pose_acc,
            dof_units("acceleration"),
            "Pose acceleration demand",
        )
        self.add_vector_outputs(leg("length_demand"), "length", "m", "Leg length demand")
        self.add_vector_outputs(leg("velocity_demand"), "velocity", "m/s", "Leg velocity demand")
        self.add_vector_outputs(
            leg("acceleration_demand"), "acceleration", "m/s2", "Leg acceleration demand"
        )
        for k, what in enumerate(("stroke", "velocity", "acceleration")):
            self.add_vector_outputs(
                leg(f"{what}_utilisation"),
                "utilisation",
                "1",
                f"Fraction of the leg {what} limit used by the demand (>1: violation)",
                index=k,
            )
        self.add_bool_output(
            "limit_violation",
            "True while the demand as received exceeds a leg limit (or is not finite)",
            ("_hx", 0),
        )
        self.add_bool_output(
            "leg_demand_fault",
            "The pose demand was not finite or not reachable: leg demands held or clamped "
            "to the stroke (see leg_demand_fault_code)",
            ("_hx", 2),
        )
        self.add_int_output(
            "leg_demand_fault_code",
            "0 none, 1 non-finite demand (leg demands held), 2 a leg outside the stroke "
            "(clamped to it, that leg's rate and acceleration demands zero)",
            ("_hx", 2),
        )
        self.add_int_output(
            "leg_demand_fault_count",
            "Samples so far with leg_demand_fault",
            ("_hx", 3),
        )
        self.add_int_output(
            "limit_violation_count",
            "Samples so far with a limit violation",
            ("_hx", 1),
        )

    def initialise(self) -> None:
        try:
            self.model = hexapod.hexapod_from_parameters(hexapod_parameter_values(self))
        except ValueError as exc:
            raise ParameterError(f"parameter hexapod.{exc}") from exc
        self.length[:] = self.model.neutral_leg_lengths
        self._evaluate()
        self.violation_count = int(self.violation)
        self.fault_count = int(self.fault_code != 0)

    def _evaluate(self) -> None:
        m = self.model
        lim = m.limits
        code, message = 0, ""
        # one compiled kernel; a non-finite input gives non-finite outputs (flag 1 clear)
        length, velocity, acceleration, utilisation, flags = m.leg_demand(
            self.pose, self.pose_rate, self.pose_acc
        )
        finite = bool(flags & 1)
        # (the state arrays are written in place: the direct step works on them)
        if finite and not flags & 4:  # the usual sample: nothing to hold or clamp
            self.utilisation[...] = utilisation
            self.violation = bool(flags & 2)
            self.length[:], self.velocity[:], self.acceleration[:] = length, velocity, acceleration
            self.fault_code = 0
            return
        if not finite:
            code = 1
            message = (
                f"fault 1: non-finite pose demand {self.pose.tolist()!r} (rate "
                f"{self.pose_rate.tolist()!r}, acceleration {self.pose_acc.tolist()!r}): leg "
                "length demands held, leg rate and acceleration demands zero"
            )
            length, velocity, acceleration = self.length, np.zeros(6), np.zeros(6)
            self.violation = True
        else:
            self.utilisation[...] = utilisation
            self.violation = bool(flags & 2)
            outside = (length < lim.min_length) | (length > lim.max_length)
            if outside.any():
                code = 2
                legs = (np.flatnonzero(outside) + 1).tolist()
                message = (
                    f"fault 2: pose demand {self.pose.tolist()!r} outside the workspace: leg(s) "
                    f"{legs} length {length[outside].round(6).tolist()} m outside the stroke "
                    f"[{lim.min_length!r}, {lim.max_length!r}] m; clamped to the stroke, "
                    "their rate and acceleration demands zero"
                )
                length = np.clip(length, lim.min_length, lim.max_length)
                velocity = np.where(outside, 0.0, velocity)
                acceleration = np.where(outside, 0.0, acceleration)
        self.length[:], self.velocity[:], self.acceleration[:] = length, velocity, acceleration
        if not finite:
            u = m.limit_utilisation(length, velocity, acceleration)
            self.utilisation[...] = np.vstack([u.stroke, u.velocity, u.acceleration])
        self.fault_code = code
        if code and code not in self.fault_logged:
            self.fault_logged.add(code)
            self.report_fault(message + " (logged once per code; see leg_demand_fault_count)")

    def sample(self) -> None:
        self._evaluate()
        self.violation_count += int(self.violation)
        self.fault_count += int(self.fault_code != 0)

    def _direct_addresses(self) -> list[int | None]:
        """Context of the direct step (cueing/kernels/_ckernels.c, direct_hexapod): the
        usual sample of :meth:`_evaluate` (every leg finite and inside its stroke; any
        other sample is left to the Python path, which holds or clamps and logs)."""
        m = self.model
        return [
            direct_address(self.pose, 6),
            direct_address(self.pose_rate, 6),
            direct_address(self.pose_acc, 6),
            direct_address(m._b, 18),
            direct_address(m._h_minus_a, 18),
            direct_address(m._limits_array, 4),
            direct_address(self.length, 6, writable=True),
            direct_address(self.velocity, 6, writable=True),
            direct_address(self.acceleration, 6, writable=True),
            direct_address(self.utilisation, 18, writable=True),
            direct_address(self._hx, 4, np.int64, writable=True),
        ]
