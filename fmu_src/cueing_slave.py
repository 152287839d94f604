"""Cueing FMU: the car's specific force and angular velocity -> 6-DOF platform pose demand.

The algorithm is chosen by the parameter ``algorithm`` and tuned by the parameters
``<algorithm>.<field>`` of :func:`cueing.algorithms.parameter_table` (string fields, e.g.
``noc.trajectory_file``, as String parameters). The platform geometry and actuator limits
``hexapod.*`` are the same parameters as in the Hexapod and Platform FMUs (one scenario
``[hexapod]`` table sets all three); the ``mpc`` algorithm plans against them.

Every sample the algorithm's demand passes through the leg-space safety layer
(:class:`cueing.safety.SafetyLayer`, built from the same ``hexapod.*`` parameters and the
same hexapod object as the MPC, started at rest at the algorithm's initial pose): the FMU
outputs ``demand = layer.step(algorithm.step(f, w))``, which stays inside the leg stroke,
velocity and acceleration limits and can always stop. The layer cannot be switched off: the
demand drives a platform that carries a person (study an algorithm's raw demand with the
library, :func:`cueing.algorithms.make_algorithm`). Its activity is reported by the
``safety.*`` outputs. Thin slave: the algorithms are in :mod:`cueing.algorithms`, the layer
and the fault mode in :mod:`cueing.safety`.

Fault mode (:class:`cueing.safety.SafeCueing`): a non-finite car input, ``|f|`` above
``fault.max_specific_force`` (20 g) or ``|w|`` above ``fault.max_angular_velocity``
(10 rad/s), or a non-finite algorithm demand, is never passed on. The FMU latches into its
fault mode (``fault.active``, cause in ``fault.code``): the demand returns smoothly to the
neutral pose (triple pole at ``fault.return_bandwidth``) inside the leg limits; one message
is logged and the ``doStep`` in which the fault started returns fmi2Discard (later steps
return fmi2OK and keep returning to, then holding, neutral). Only ``fmi2Reset`` or a new
instance leaves the fault mode.
"""

from __future__ import annotations

# isort: off
import fmu_common as _first  # noqa: F401  (first: imports python-control without slycot)

# isort: on

import math
from typing import ClassVar

import numpy as np
from fmu_common import (
    _PUB_BOOL,
    _PUB_COPY,
    _PUB_INT,
    DOF_NAMES,
    CueingSlave,
    ParameterError,
    add_hexapod_parameters,
    car_angular_velocity,
    car_specific_force,
    demand,
    direct_address,
    dof_units,
    hexapod_parameter_values,
    hold_module_namespace,
)
from pythonfmu import Fmi2Causality
from pythonfmu.default_experiment import DefaultExperiment

import cueing.algorithms as algorithms
import cueing.hexapod as hexapod
import cueing.noc as _noc  # noqa: F401  (imported now, see below)
import cueing.phases as phases
import cueing.platform as motion_system
from cueing.frames import STANDARD_GRAVITY
from cueing.safety import (
    LIMIT_KINDS,
    MAX_ANGULAR_VELOCITY,
    MAX_SPECIFIC_FORCE,
    RETURN_BANDWIDTH,
    SINGULARITY_MARGIN,
    FaultCode,
    SafeCueing,
    SafetyLayer,
    resolve_stroke_margin,
)

# make_algorithm("noc") imports cueing.noc lazily, but the FMU's resources folder is on
# sys.path only while this module loads: it is imported above for that reason.

hold_module_namespace(globals())  # pythonfmu 0.7 refcount bug, see fmu_common

# Never run hinfsyn (slycot) in the FMU: the switched LQG's H-infinity designs come from the
# file build_fmu.py stores with the library (a non-default design is a ParameterError).
algorithms.bumpless.SYNTHESIS_ALLOWED = False

_UNITS_OF_POSE = dof_units("pose")


class Cueing(CueingSlave):
    description = "Motion cueing: car specific force and angular velocity -> platform pose demand"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)
    # The direct doStep (cueing/kernels/_ckernels.c, direct_cueing): the classical washout's
    # and the LQG's usual sample, see _direct_addresses.
    _DIRECT_STEP = "cueing"
    _NOT_STATE: ClassVar[frozenset[str]] = CueingSlave._NOT_STATE | {
        "_mirror_i",
        "_mirror_f",
        "_direct_checks",
        "_mirror_mpc_i",
        "_mirror_mpc_f",
        "_mpc_ctx",
        "_k_active",
        "_k_fault",
        "_k_active_count",
        "_k_singularity_count",
        "_k_mlc",
    }

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # The Python scalars a direct step changes, in arrays it writes (see _clock_in)
        self._mirror_i = np.zeros(10, dtype=np.int64)
        self._mirror_f = np.zeros(3)
        self._direct_checks = np.zeros(7)
        # the MPC's (MPCCueing._k and lap_distance) and its part of the context
        self._mirror_mpc_i = np.zeros(1, dtype=np.int64)
        self._mirror_mpc_f = np.zeros(1)
        self._mpc_ctx = np.zeros(11, dtype=np.uint64)
        self.add_string_parameter(
            "algorithm", f"Cueing algorithm: one of {sorted(algorithms.ALGORITHMS)}", "classical"
        )
        for name in algorithms.ALGORITHMS:
            for p in algorithms.parameter_table(name):
                full = f"{name}.{p.name}"
                text = f"{name}: {p.description or p.name.replace('_', ' ')}"
                if p.type is bool:
                    self.add_bool_parameter(full, text, p.default)
                elif p.type is str:
                    self.add_string_parameter(full, text, p.default)
                elif p.type is int:
                    self.add_int_parameter(full, text, p.default)
                else:
                    self.add_parameter(full, p.unit, text, p.default)
        for i, d in enumerate(DOF_NAMES):
            self.add_parameter(
                f"initial_pose.{d}",
                _UNITS_OF_POSE[i],
                "Pose the demand starts from and washes out to (prepositioning)",
                0.0,
            )
        add_hexapod_parameters(self, hexapod.default_parameters())
        self.add_parameter(
            "safety.margin",
            "1",
            "Safety layer: fraction of hexapod.max_acceleration in (0, 0.5] not relied on "
            "for stopping (braking headroom)",
            0.1,
        )
        self.add_parameter(
            "safety.singularity_margin",
            "1",
            "Safety layer: smallest singular value of the leg Jacobian kept, as a fraction "
            "in [0, 1) of neutral's (0: off)",
            SINGULARITY_MARGIN,
        )
        self.add_parameter(
            "safety.stroke_margin",
            "m",
            "Safety layer: stroke kept free at both ends of every leg (>= 0, < a quarter of "
            "the stroke) for the motion system's tracking error; negative (the default): "
            "derived from servo.bandwidth, servo.damping and hexapod.max_velocity "
            "(cueing.platform.servo_tracking_margin, 7.4 mm for the defaults)",
            -1.0,
        )
        servo = motion_system.ServoParameters()
        self.add_parameter(
            "servo.bandwidth",
            "Hz",
            "The motion system's actuator position-loop natural frequency (the Platform "
            "FMU's servo.bandwidth): sets the default safety.stroke_margin",
            servo.bandwidth,
        )
        self.add_parameter(
            "servo.damping",
            "1",
            "The motion system's actuator position-loop damping ratio (the Platform FMU's "
            "servo.damping): sets the default safety.stroke_margin",
            servo.damping,
        )
        self.add_string_parameter(
            "phase.rule",
            "Miscue-reduction phase switching (cueing.phases): one of "
            f"{list(phases.PHASE_RULES)}; 'none' is the baseline algorithm",
            "none",
        )
        self.add_string_parameter(
            "phase.switch_times",
            "Rule 'time': switch times [s], comma-separated, alternately onset->miscue->onset",
            "",
        )
        self.add_string_parameter(
            "phase.switch_distances",
            "Rule 'distance': lap distances [m] of the switches, comma-separated (restart "
            "on every lap)",
            "",
        )
        defaults = phases.PhaseSchedule()
        for name, unit, text in (
            ("velocity_fraction", "1", "Rule 'velocity': leg-speed fraction that ends the onset"),
            ("rest_fraction", "1", "Rule 'velocity': leg-speed fraction counted as at rest"),
            ("onset_threshold", "m/s2", "Rule 'velocity': car specific force counted as a cue"),
            ("min_dwell", "s", "Rule 'velocity': shortest time in a phase"),
        ):
            self.add_parameter(f"phase.{name}", unit, text, getattr(defaults, name))
        self.lap_distance = np.zeros(1)  # an input store: read as self.lap_distance[0]
        self.add_scalar_input(
            "car.lap_distance",
            self.lap_distance,
            "m",
            "Lap distance (for phase.rule = 'distance' and mpc.preview = 'lap')",
        )
        self.phase = 0
        self.add_int_output(
            "phase",
            "Cueing phase of this sample: 0 onset, 1 miscue (cueing.algorithms.base.Phase)",
            lambda: self.phase,
        )
        self.add_int_output(
            "phase.switch_count",
            "Phase switches so far",
            lambda: 0 if self.switcher is None else len(self.switcher.switches),
        )
        self.switcher: phases.PhaseSwitcher | None = None
        self.add_parameter(
            "fault.max_specific_force",
            "m/s2",
            "Fault mode: a car specific force magnitude above this (> 1 g) is implausible",
            MAX_SPECIFIC_FORCE,
        )
        self.add_parameter(
            "fault.max_angular_velocity",
            "rad/s",
            "Fault mode: a car angular velocity magnitude above this (> 0) is implausible",
            MAX_ANGULAR_VELOCITY,
        )
        self.add_parameter(
            "fault.return_bandwidth",
            "Hz",
            "Fault mode: bandwidth (> 0) of the smooth return to the neutral pose",
            RETURN_BANDWIDTH,
        )
        self.chain: SafeCueing | None = None
        self.f = np.array([0.0, 0.0, 9.80665])
        self.w = np.zeros(3)
        self.algorithm = None
        self.layer: SafetyLayer | None = None
        self.out = algorithms.PlatformDemand()
        self.add_vector_inputs(
            car_specific_force(), self.f, "m/s2", "Car specific force at the driver's head"
        )
        self.add_vector_inputs(car_angular_velocity(), self.w, "rad/s", "Car angular velocity")
        self.add_vector_outputs(demand("pose"), "out.pose", dof_units("pose"), "Pose demand")
        self.add_vector_outputs(
            demand("velocity"), "out.velocity", dof_units("velocity"), "Pose rate demand"
        )
        self.add_vector_outputs(
            demand("acceleration"),
            "out.acceleration",
            dof_units("acceleration"),
            "Pose acceleration demand",
        )
        self.add_bool_output(
            "safety.active",
            "The safety layer changed the algorithm's demand at this sample (limit or fault)",
            lambda: self.layer is not None and self.layer.active,
        )
        self._k_active = self._n_yi - 1  # its entry of the Integer/Boolean output buffer
        self.add_bool_output(
            "safety.fault",
            "The safety layer braked at this sample because its kinematics failed (a non-finite "
            "demand never reaches it: see fault.active)",
            lambda: self.layer is not None and self.layer.fault,
        )
        self._k_fault = self._n_yi - 1
        self.add_int_output(
            "safety.active_count",
            "Samples so far (initialisation sample included) with safety.active",
            lambda: 0 if self.layer is None else self.layer.n_active_steps,
        )
        self._k_active_count = self._n_yi - 1
        self.add_int_output(
            "safety.fault_count",
            "Samples so far (initialisation sample included) with safety.fault",
            lambda: 0 if self.layer is None else self.layer.n_fault_steps,
        )
        self.add_int_output(
            "safety.singularity_count",
            "Samples so far at which the layer kept the pose away from a singular pose "
            "(safety.singularity_margin; also counted in safety.active_count)",
            lambda: 0 if self.layer is None else self.layer.n_singularity_steps,
        )
        self._k_singularity_count = self._n_yi - 1
        self.add_bool_output(
            "fault.active",
            "Fault mode (latched until reset): the input or the algorithm failed, the "
            "platform returns smoothly to the neutral pose within the leg limits",
            lambda: self.chain is not None and self.chain.fault != FaultCode.NONE,
        )
        self.add_int_output(
            "fault.code",
            "Cause of the fault mode: 0 none, 1 non-finite input, 2 specific force magnitude "
            "too large, 3 angular velocity magnitude too large, 4 non-finite algorithm demand, "
            "5 safety-layer kinematics failure",
            lambda: 0 if self.chain is None else int(self.chain.fault),
        )
        self.add_real(
            "safety.max_leg_correction",
            Fmi2Causality.output,
            "m/s2",
            "Largest change of a leg acceleration by the safety layer so far (emitted minus "
            "the algorithm's reference; 0 while it never limited)",
            getter=lambda: 0.0 if self.layer is None else self.layer.max_leg_correction,
        )
        self._k_mlc = self._n_y - 1  # its entry of the Real output buffer

    def initialise(self) -> None:
        name = self.params["algorithm"]
        self.require_choice("algorithm", sorted(algorithms.ALGORITHMS))
        # Every algorithm's tuning is range-checked, not only the selected one's (a bad
        # value must not wait for the day its algorithm is selected).
        for other in algorithms.ALGORITHMS:
            values = {
                p.name: self.params[f"{other}.{p.name}"] for p in algorithms.parameter_table(other)
            }
            try:
                algorithms.ALGORITHMS[other][1](**values)
            except ValueError as exc:
                raise ParameterError(f"parameter {other}.{exc}") from exc
        tuning = {p.name: self.params[f"{name}.{p.name}"] for p in algorithms.parameter_table(name)}
        for d in DOF_NAMES:
            value = self.params[f"initial_pose.{d}"]
            self.require(f"initial_pose.{d}", math.isfinite(value), "a finite value")
        pose0 = np.array([self.params[f"initial_pose.{d}"] for d in DOF_NAMES])
        margin = self.params["safety.margin"]
        self.require("safety.margin", 0.0 < margin <= 0.5, "a fraction in (0, 0.5]")
        sing = self.params["safety.singularity_margin"]
        self.require("safety.singularity_margin", 0.0 <= sing < 1.0, "a fraction in [0, 1)")
        for limit in ("max_velocity", "max_acceleration"):
            value = self.params[f"hexapod.{limit}"]
            self.require(
                f"hexapod.{limit}",
                math.isfinite(value) and value > 0.0,
                "a finite value > 0 (the safety layer brakes within it)",
            )
        # One platform for the MPC's plan and the safety layer: the plan stays inside the
        # layer's stroke envelope (its stroke_margin; planning to the full stroke made the
        # layer cut the six-DOF MPC's demand on 549 of 3000 braking samples).
        try:
            platform = hexapod.hexapod_from_parameters(hexapod_parameter_values(self))
        except ValueError as exc:
            raise ParameterError(f"parameter hexapod.{exc}") from exc
        stroke_margin = self._stroke_margin(platform)
        try:
            self.algorithm = algorithms.make_algorithm(
                name,
                self.dt,
                tuning,
                initial_pose=pose0,
                hexapod=platform.with_stroke_margin(stroke_margin),
            )
        except ValueError as exc:
            raise ParameterError(f"parameter {name}.{exc}") from exc
        self.switcher = self._phase_switcher(name, platform)
        start = np.asarray(getattr(self.algorithm, "initial_pose", pose0), dtype=float)
        try:
            self.layer = SafetyLayer(
                platform,
                self.dt,
                margin=margin,
                initial_pose=start,
                singularity_margin=sing,
                stroke_margin=stroke_margin,
            )
        except ValueError as exc:
            moved = [f"initial_pose.{d}" for d, q in zip(DOF_NAMES, pose0, strict=True) if q]
            source = (
                "noc.trajectory_file" if name == "noc" else ", ".join(moved or ["initial_pose"])
            )
            raise ParameterError(
                f"parameter {source}: {exc}; expected a start pose inside the leg stroke, "
                "away from singular poses"
            ) from exc
        fault_args = {
            name: self.params[f"fault.{name}"]
            for name in ("max_specific_force", "max_angular_velocity", "return_bandwidth")
        }
        try:
            self.chain = SafeCueing(
                self.algorithm, self.layer, switcher=self.switcher, **fault_args
            )
        except ValueError as exc:
            raise ParameterError(f"parameter fault.{exc}") from exc
        self.sample()
        self._mirror_out()  # the new objects are the truth

    def _stroke_margin(self, platform: hexapod.Hexapod) -> float:
        """safety.stroke_margin, or the servo's tracking margin if it is negative."""
        try:  # checked whatever the margin: a bad value is refused, never ignored
            servo = motion_system.ServoParameters(
                bandwidth=self.params["servo.bandwidth"], damping=self.params["servo.damping"]
            )
        except ValueError as exc:
            raise ParameterError(f"parameter servo.{exc}") from exc
        try:
            return resolve_stroke_margin(self.params["safety.stroke_margin"], platform, servo)
        except ValueError as exc:
            raise ParameterError(f"parameter safety.{exc}") from exc

    def _phase_switcher(self, name: str, platform: hexapod.Hexapod) -> phases.PhaseSwitcher:
        rule = self.params["phase.rule"]
        self.require_choice("phase.rule", list(phases.PHASE_RULES))
        try:
            schedule = phases.PhaseSchedule(
                rule=rule,
                switch_times=phases.parse_points(self.params["phase.switch_times"], "switch_times"),
                switch_distances=phases.parse_points(
                    self.params["phase.switch_distances"], "switch_distances"
                ),
                **{
                    k: self.params[f"phase.{k}"]
                    for k in ("velocity_fraction", "rest_fraction", "onset_threshold", "min_dwell")
                },
            )
        except ValueError as exc:
            raise ParameterError(f"parameter phase.{exc}") from exc
        assert self.algorithm is not None
        if rule != "none" and algorithms.Phase.MISCUE not in self.algorithm.phases:
            raise ParameterError(
                f"parameter phase.rule: got {rule!r}, but the {name} algorithm has no miscue "
                "phase (expected 'none'"
                + (", the NOC's switch is in its trajectory file's cost)" if name == "noc" else ")")
            )
        return phases.PhaseSwitcher(schedule, platform)

    def sample(self) -> None:
        # the library composition (cueing.safety.SafeCueing with its phase switcher)
        distance = float(self.lap_distance[0])
        set_lap_distance = getattr(self.algorithm, "set_lap_distance", None)
        if set_lap_distance is not None:  # the MPC's lap preview (mpc.preview = "lap")
            set_lap_distance(distance)
        self.out = self.chain.step(self.f, self.w, self.time, distance)
        self.phase = int(self.chain.phase)
        if self.chain.fault_entered:
            self.report_fault(self.chain.fault_message)

    # ------------------------------------------------------------------ direct doStep
    # While the direct step is on, the scalars it changes (the layer's and the chain's
    # sample counts, the layer's flags and counters, last_scale, max_leg_correction and
    # the singular-value reference _sig_ref; the MPC's sample count _k and lap_distance in
    # _mirror_mpc_i/_mirror_mpc_f) are kept in _mirror_i/_mirror_f
    # like the clock in _clock_n/_clock_t: the arrays are the truth between calls, read
    # into the objects whenever Python runs (do_step, fmi2GetFMUstate) and written back
    # after Python changed them (do_step, initialisation, fmi2SetFMUstate). The arrays
    # the step changes (the washout's and the layer's state, the demand) are the objects'
    # own numpy arrays, written in place.
    def _clock_in(self) -> None:
        super()._clock_in()
        self._mirror_in()

    def _clock_out(self) -> None:
        super()._clock_out()
        self._mirror_out()

    def _mirror_in(self) -> None:
        layer, chain = self.layer, self.chain
        if layer is None or chain is None:
            return
        mi = self._mirror_i.tolist()
        layer.n_steps, chain.n_steps = mi[0], mi[1]
        layer.active, layer.fault = bool(mi[2]), bool(mi[3])
        layer.consistent, layer._sing_hit = bool(mi[4]), bool(mi[5])
        layer.n_inconsistent_steps = mi[6]
        layer.n_active_steps, layer.n_singularity_steps, layer.n_backoffs = mi[7:10]
        layer.last_scale, layer.max_leg_correction, layer._sig_ref = self._mirror_f.tolist()
        alg = self.algorithm
        if type(alg) is algorithms.MPCCueing:
            alg._k = int(self._mirror_mpc_i[0])
            alg.lap_distance = float(self._mirror_mpc_f[0])

    def _mirror_out(self) -> None:
        layer, chain = self.layer, self.chain
        if layer is None or chain is None:
            return
        self._mirror_i[:] = (
            layer.n_steps, chain.n_steps, layer.active, layer.fault, layer.consistent,
            layer._sing_hit, layer.n_inconsistent_steps, layer.n_active_steps,
            layer.n_singularity_steps, layer.n_backoffs,
        )  # fmt: skip
        self._mirror_f[:] = (layer.last_scale, layer.max_leg_correction, layer._sig_ref)
        alg = self.algorithm
        if type(alg) is algorithms.MPCCueing:
            self._mirror_mpc_i[0] = alg._k
            self._mirror_mpc_f[0] = alg.lap_distance

    def _direct_addresses(self) -> list[int | None] | None:
        """Context of the direct step (cueing/kernels/_ckernels.c, direct_cueing): only
        the classical washout, the unswitched LQG without its tilt limiter or the MPC (the
        samples between its solves; a solve sample is left to Python), outside the
        fault mode, phase rule "none" (no switch can come), the layer not latched, every
        array the step writes distinct from every other it uses; the step itself leaves
        to the Python path only the samples that enter the fault mode (a bad input or
        demand, a singular Jacobian) or breach the layer's guarantee (no candidate and no
        brake verified): it passes, tracks and limits (candidates, back-offs, brake, SVD,
        stop-pose checks) like SafetyLayer.step."""
        alg, layer, chain, sw = self.algorithm, self.layer, self.chain, self.switcher
        if type(alg) is algorithms.ClassicalWashout:
            kind, n_out = 0, 17  # its state[10] and parameters[14]
            own = [(alg._state, 10, True), (alg._advance_params, 14, False)]
        elif type(alg) is algorithms.LQGCueing and not alg._switched and not alg._tilts:
            kind, n_out = 1, 18  # its reference gain and initial pose
            own = [(alg._reference_gain, 6, False), (alg.initial_pose, 6, False)]
        elif type(alg) is algorithms.MPCCueing:
            kind, n_out = 2, 0  # M_car1 is (nx, nx + 7); its context and [f; w; 1]
            own = self._mpc_own(alg)
            if own is None:
                return None
        else:
            return None
        if (
            layer is None
            or chain is None
            or chain.algorithm is not alg
            or chain.layer is not layer
            or chain.switcher is not sw
            or chain.fault != FaultCode.NONE
            or layer._latched
            or sw is None
            or sw.schedule.rule != "none"
            or sw.phase != alg.phase
            or chain.phase != alg.phase
        ):
            return None
        c = self._direct_checks
        c[:] = (
            float(layer.sigma_min > 0.0), layer._sig_ref, layer.sigma_check_stop,
            float(layer._check_stop), chain.max_specific_force, chain.max_angular_velocity,
            STANDARD_GRAVITY,
        )  # fmt: skip
        out = self.out
        M, z = (alg._M_car1, alg._x_car) if kind == 2 else (alg._M, alg._z)
        nz = z.shape[0]
        w = True  # written by the step
        arrays = [
            (self.f, 3, False), (self.w, 3, False),
            (M, None, False), (z, nz, w), *own,
            (layer._q, 6, w), (layer._qd, 6, w), (layer._qdd, 6, w), (layer._l, 6, w),
            (layer._v, 6, w), (layer._w, 6, w), (layer._J, 36, w), (layer._c, 6, w),
            (layer._b, 18, False), (layer._h_minus_a, 18, False),
            (layer._track_params, 4, False), (layer._evaluate_params, 6, False),
            (layer._sig_ref_J, 36, w), (layer.last_correction, 6, w),
            (layer.last_leg_correction, 6, w), (layer.last_deviation, 6, w),
            (out.pose, 6, w), (out.velocity, 6, w), (out.acceleration, 6, w),
            (layer.max_correction, 6, w), (layer.max_deviation, 6, w),
            (layer._bounds_params, 8, False), (self._mirror_i, 10, w), (self._mirror_f, 3, w),
            (c, 7, False), *((layer.limit_counts[k], 6, w) for k in LIMIT_KINDS),
            (layer._regular_params, 7, False),
        ]  # fmt: skip
        if kind == 2:  # the arrays the MPC's context points to (q and qd are written)
            arrays += [
                (alg._q, None, w), (alg._qd, None, w), (alg._u, None, False),
                (alg._free, None, False), (alg.initial_pose, 6, False),
                (self._mirror_mpc_i, 1, w), (self.lap_distance, 1, False),
                (self._mirror_mpc_f, 1, w),
            ]  # fmt: skip
        shape = (nz, nz + 7) if kind == 2 else (nz + n_out, nz + 6)
        if M.shape != shape or not _disjoint_written(arrays):
            return None
        words: list[int | None] = [
            direct_address(a, size, a.dtype if a is self._mpc_ctx else None, writable=writable)
            for a, size, writable in arrays[:25]
        ]
        words[3:3] = [nz]
        words += [
            direct_address(c, 7),
            direct_address(self._mirror_i, 10, np.int64, writable=True),
            direct_address(self._mirror_f, 3, writable=True),
            direct_address(layer.max_correction, 6, writable=True),
            direct_address(layer.max_deviation, 6, writable=True),
            direct_address(layer._bounds_params, 8),
            kind,
            *(
                direct_address(layer.limit_counts[k], 6, np.int64, writable=True)
                for k in LIMIT_KINDS
            ),
            direct_address(layer._regular_params, 7),
        ]
        return words

    def _mpc_own(self, alg: algorithms.MPCCueing) -> list[tuple[np.ndarray, int, bool]] | None:
        """The MPC's part of the direct step's context (words 13 and 14): _mpc_ctx filled
        with the addresses of its plan state (q, qd, u, free, initial pose), dt, the solve
        period and the mirrors; None if an array is not in the expected form."""
        nf = alg._q.size
        words = [
            direct_address(alg._q, nf, writable=True),
            direct_address(alg._qd, nf, writable=True),
            direct_address(alg._u, nf),
            nf,
            direct_address(alg._free, nf, np.int64),
            direct_address(alg.initial_pose, 6),
            int(np.array(alg.dt, dtype=np.float64).view(np.uint64)),
            int(alg.n_substeps),
            direct_address(self._mirror_mpc_i, 1, np.int64, writable=True),
            direct_address(self.lap_distance, 1),
            direct_address(self._mirror_mpc_f, 1, writable=True),
        ]
        if None in words or not 1 <= nf <= 6 or alg.n_substeps < 1:
            return None
        self._mpc_ctx[:] = words
        return [(self._mpc_ctx, 11, False), (alg._fw1, 7, True)]

    def _direct_publish_program(self) -> np.ndarray | None:
        """The outputs a direct step changes: the demand (out.*), safety.active,
        safety.fault (0 after it), safety.max_leg_correction, safety.active_count and
        safety.singularity_count; every other output keeps its value in a direct step (no
        fault, no phase switch), so it stays as last published."""
        rows = self._direct_publish_rows()
        if rows is None:
            return None
        yi0, mi = self._yi.ctypes.data, self._mirror_i.ctypes.data
        rows.append((_PUB_BOOL, yi0 + 4 * self._k_active, mi + 8 * 2, 1))
        rows.append((_PUB_BOOL, yi0 + 4 * self._k_fault, mi + 8 * 3, 1))
        y0, mf = self._y.ctypes.data, self._mirror_f.ctypes.data
        rows.append((_PUB_COPY, y0 + 8 * self._k_mlc, mf + 8, 1))
        rows.append((_PUB_INT, yi0 + 4 * self._k_active_count, mi + 8 * 7, 1))
        rows.append((_PUB_INT, yi0 + 4 * self._k_singularity_count, mi + 8 * 8, 1))
        return np.array(rows, dtype=np.uint64).reshape(-1, 4)


def _disjoint_written(arrays: list[tuple[np.ndarray, int | None, bool]]) -> bool:
    """No array the direct step writes overlaps another array of its context."""
    spans = sorted(
        (a.ctypes.data, a.ctypes.data + a.nbytes, writable)
        for a, _, writable in arrays
        if isinstance(a, np.ndarray)
    )
    end, written = 0, False  # furthest end so far, and whether that span's array is written
    for start, stop, writable in spans:
        if start < end and (writable or written):
            return False
        if stop > end:
            end, written = stop, writable
    return True
