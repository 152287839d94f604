"""Platform FMU (stand-in motion system): leg servos, forward kinematics, cab motion and
the simulator driver's perception. Thin slave: the model is :class:`cueing.platform.MotionSystem`.
"""

from __future__ import annotations

# isort: off
import fmu_common as _first  # noqa: F401  (first: imports python-control without slycot)

# isort: on

import numpy as np
from fmu_common import (
    AXES,
    DOF_NAMES,
    CueingSlave,
    ParameterError,
    add_hexapod_parameters,
    direct_address,
    dof_units,
    hexapod_parameter_values,
    hold_module_namespace,
    leg,
)
from pythonfmu.default_experiment import DefaultExperiment

import cueing.hexapod as hexapod
import cueing.platform as platform

hold_module_namespace(globals())  # pythonfmu 0.7 refcount bug, see fmu_common


class Platform(CueingSlave):
    description = (
        "Stand-in motion system: actuator servos, forward kinematics, cab motion, perception"
    )
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)
    # every sample in one compiled call (cueing/kernels/_ckernels.c, direct_platform)
    _DIRECT_STEP = "platform"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        add_hexapod_parameters(self, hexapod.default_parameters())
        servo = platform.ServoParameters()
        self.add_parameter(
            "servo.bandwidth", "Hz", "Actuator position-loop natural frequency", servo.bandwidth
        )
        self.add_parameter(
            "servo.damping", "1", "Actuator position-loop damping ratio", servo.damping
        )
        self.add_parameter(
            "servo.feedforward",
            "1",
            "Velocity and acceleration feed-forward gain (0..1)",
            servo.feedforward,
        )
        for i, a in enumerate(AXES):
            self.add_parameter(
                f"head_offset.{a}",
                "m",
                "Driver's head relative to the pose reference point, platform frame",
                float(servo.head_offset[i]),
            )
        hx = hexapod.default_hexapod()
        self.length_d = hx.neutral_leg_lengths.copy()
        self._length_start = self.length_d.copy()  # the inputs' start values (default platform)
        self.velocity_d = np.zeros(6)
        self.acceleration_d = np.zeros(6)
        self.model = platform.MotionSystem(hx, self.dt, servo)
        self.add_vector_inputs(leg("length_demand"), self.length_d, "m", "Leg length demand")
        self.add_vector_inputs(
            leg("velocity_demand"), self.velocity_d, "m/s", "Leg velocity demand"
        )
        self.add_vector_inputs(
            leg("acceleration_demand"), self.acceleration_d, "m/s2", "Leg acceleration demand"
        )
        self.add_vector_outputs(
            [f"platform.pose.{d}" for d in DOF_NAMES],
            "model.pose",
            dof_units("pose"),
            "Achieved pose",
        )
        self.add_vector_outputs(
            [f"platform.velocity.{d}" for d in DOF_NAMES],
            "model.pose_rate",
            dof_units("velocity"),
            "Achieved pose rate",
        )
        self.add_vector_outputs(
            [f"platform.acceleration.{d}" for d in DOF_NAMES],
            "model.pose_acc",
            dof_units("acceleration"),
            "Achieved pose acceleration",
        )
        self.add_vector_outputs(
            [f"platform.leg_length[{i}]" for i in range(1, 7)],
            "model.length",
            "m",
            "Achieved leg length",
        )
        self.add_vector_outputs(
            [f"platform.leg_velocity[{i}]" for i in range(1, 7)],
            "model.velocity",
            "m/s",
            "Achieved leg velocity",
        )
        self.add_vector_outputs(
            [f"platform.leg_acceleration[{i}]" for i in range(1, 7)],
            "model.acceleration",
            "m/s2",
            "Achieved leg acceleration",
        )
        self.add_vector_outputs(
            [f"cab.specific_force.{a}" for a in AXES],
            "model.specific_force",
            "m/s2",
            "Specific force at the driver's head, cab axes (gravity tilt included)",
        )
        self.add_vector_outputs(
            [f"cab.angular_velocity.{a}" for a in AXES],
            "model.angular_velocity",
            "rad/s",
            "Angular velocity of the cab, cab axes",
        )
        self.add_vector_outputs(
            [f"sim.perceived_specific_force.{a}" for a in AXES],
            "model.perceived",
            "m/s2",
            "Specific force perceived by the simulator driver (otolith model)",
            index=slice(0, 3),
        )
        self.add_vector_outputs(
            [f"sim.perceived_angular_velocity.{a}" for a in AXES],
            "model.perceived",
            "rad/s",
            "Angular velocity perceived by the simulator driver (canal model)",
            index=slice(3, 6),
        )
        self.add_int_output(
            "platform.end_stop_hits",
            "Leg-samples that hit an end stop so far",
            ("model._hits", 0),
        )
        self.add_bool_output(
            "platform.saturated",
            "True while any actuator saturates (acceleration, velocity or stroke)",
            ("model.saturated", "any"),
        )

    def initialise(self) -> None:
        try:
            hx = hexapod.hexapod_from_parameters(hexapod_parameter_values(self))
        except ValueError as exc:
            raise ParameterError(f"parameter hexapod.{exc}") from exc
        for a in AXES:
            value = self.params[f"head_offset.{a}"]
            self.require(f"head_offset.{a}", bool(np.isfinite(value)), "a finite value [m]")
        try:
            servo = platform.ServoParameters(
                bandwidth=self.params["servo.bandwidth"],
                damping=self.params["servo.damping"],
                feedforward=self.params["servo.feedforward"],
                head_offset=np.array([self.params[f"head_offset.{a}"] for a in AXES]),
            )
        except ValueError as exc:
            raise ParameterError(f"parameter servo.{exc}") from exc
        lengths = self.length_d.copy()
        if np.array_equal(lengths, self._length_start):
            # Inputs not set before initialisation (e.g. SSP readers, which leave connected
            # inputs at their start values, the default platform's neutral legs): start at
            # this platform's own neutral pose, not the default geometry's.
            lengths = hx.neutral_leg_lengths.copy()
        lim = hx.limits
        if np.any(lengths < lim.min_length) or np.any(lengths > lim.max_length):
            raise ParameterError(
                f"initial leg length demand {lengths.round(4).tolist()} m outside the stroke "
                f"[{lim.min_length}, {lim.max_length}] m"
            )
        self.model = platform.MotionSystem(hx, self.dt, servo)
        self.model.reset(lengths)

    def sample(self) -> None:
        self.model.step(self.length_d, self.velocity_d, self.acceleration_d)

    def _direct_addresses(self) -> list[int | None]:
        """Context of the direct step (cueing/kernels/_ckernels.c, direct_platform): one
        :meth:`cueing.platform.MotionSystem.step` (a sample whose forward kinematics fails
        is left to the Python path)."""
        m, hx, vest = self.model, self.model.hexapod, self.model.vestibular
        ns = vest.state.size
        return [
            direct_address(self.length_d, 6),
            direct_address(self.velocity_d, 6),
            direct_address(self.acceleration_d, 6),
            direct_address(m.length, 6, writable=True),
            direct_address(m.velocity, 6, writable=True),
            direct_address(m.pose, 6, writable=True),
            direct_address(m._kernel_params, 12),
            direct_address(hx._b, 18),
            direct_address(hx._h_minus_a, 18),
            direct_address(m.acceleration, 6, writable=True),
            direct_address(m.pose_rate, 6, writable=True),
            direct_address(m.pose_acc, 6, writable=True),
            direct_address(m.specific_force, 3, writable=True),
            direct_address(m.angular_velocity, 3, writable=True),
            direct_address(m.saturated, 6, np.bool_, writable=True),
            direct_address(m._hits, 1, np.int64, writable=True),
            direct_address(vest._M, (ns + 6) * (ns + 6)),
            ns if ns <= 256 and vest.n_channels == 6 else None,
            direct_address(vest.state, ns, writable=True),
            direct_address(m.perceived, 6, writable=True),
        ]
