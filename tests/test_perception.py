"""Tests for cueing.perception: the six-channel cab stimulus and its linearisation.

Independent references: the platform model's own cab outputs
(:meth:`cueing.platform.MotionSystem._update_cab`, written with numpy matrices of
:mod:`cueing.frames`), the closed-form gravity tilt ``f_x = -g sin(theta)``,
``f_y = g sin(phi) cos(theta)`` (ISO 8855, DESIGN.md), central finite differences of the
numpy map, and the vestibular model run on the nonlinear stimulus.
"""

from __future__ import annotations

import math

import casadi as ca
import control
import numpy as np
import pytest

from cueing.frames import STANDARD_GRAVITY, gravity_specific_force_body
from cueing.hexapod import default_hexapod
from cueing.perception import (
    FREEDOMS,
    TILT_RATE_THRESHOLD,
    cab_stimulus,
    freedom_indices,
    linearise,
    stimulus_jacobians,
)
from cueing.platform import MotionSystem, ServoParameters
from cueing.vestibular import REID_NAHON_1985, otolith_ss, perceived

G = STANDARD_GRAVITY
RNG = np.random.default_rng(11)


def _random_point() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pose = RNG.uniform(-0.3, 0.3, 6)
    rate = RNG.uniform(-0.5, 0.5, 6)
    acc = RNG.uniform(-3.0, 3.0, 6)
    return pose, rate, acc


@pytest.mark.parametrize("head", [None, (0.1, -0.2, 0.9)])
def test_matches_platform_cab_outputs(head: tuple[float, float, float] | None) -> None:
    """The motion system's cab specific force and angular velocity, at random states."""
    servo = ServoParameters(head_offset=np.zeros(3) if head is None else np.array(head))
    motion = MotionSystem(default_hexapod(), 1e-3, servo)
    for _ in range(20):
        pose, rate, acc = _random_point()
        motion.pose, motion.pose_rate, motion.pose_acc = pose, rate, acc
        motion._update_cab()
        f, w = cab_stimulus(pose, rate, acc, head)
        # same quantity by two codes, rounding only (|f| ~ 10 m/s^2)
        np.testing.assert_allclose(f, motion.specific_force, rtol=0, atol=1e-12)
        np.testing.assert_allclose(w, motion.angular_velocity, rtol=0, atol=1e-13)


def test_numpy_batch_and_casadi_agree() -> None:
    poses, rates, accs = (RNG.uniform(-0.3, 0.3, (7, 6)) for _ in range(3))
    head = np.array([0.05, 0.1, 0.8])
    f, w = cab_stimulus(poses, rates, accs, head)
    assert f.shape == (7, 3) and w.shape == (7, 3)
    q, qd, qdd = ca.SX.sym("q", 6), ca.SX.sym("qd", 6), ca.SX.sym("qdd", 6)
    fs, ws = cab_stimulus(q, qd, qdd, head)
    fun = ca.Function("s", [q, qd, qdd], [fs, ws])
    for k in range(7):
        f1, w1 = cab_stimulus(poses[k], rates[k], accs[k], head)
        np.testing.assert_array_equal(f1, f[k])
        np.testing.assert_array_equal(w1, w[k])
        fc, wc = fun(poses[k], rates[k], accs[k])
        np.testing.assert_allclose(np.array(fc).ravel(), f[k], rtol=0, atol=1e-13)
        np.testing.assert_allclose(np.array(wc).ravel(), w[k], rtol=0, atol=1e-14)
    # a DM input gives a DM result
    fd, _ = cab_stimulus(ca.DM(poses[0]), rates[0], accs[0], head)
    np.testing.assert_allclose(np.array(fd).ravel(), f[0], atol=1e-13)


@pytest.mark.parametrize("angle", [0.05, -0.2, math.radians(20.0)])
def test_sustained_tilt_is_gravity_in_the_cab_plane(angle: float) -> None:
    """Held pitch: f_x = -g sin(theta) (nose down = braking sign); held roll: f_y = g sin(phi)."""
    zero = np.zeros(6)
    pitch = np.array([0, 0, 0, 0, angle, 0.0])
    f, w = cab_stimulus(pitch, zero, zero)
    np.testing.assert_allclose(f, [-G * math.sin(angle), 0.0, G * math.cos(angle)], atol=1e-14)
    np.testing.assert_array_equal(w, np.zeros(3))
    roll = np.array([0, 0, 0, angle, 0.1, 0.7])
    f, _ = cab_stimulus(roll, zero, zero)
    np.testing.assert_allclose(f, gravity_specific_force_body(angle, 0.1, 0.7), atol=1e-14)
    assert f[1] == pytest.approx(G * math.sin(angle) * math.cos(0.1), abs=1e-14)


def test_jacobians_match_finite_differences() -> None:
    head = np.array([0.1, -0.05, 0.7])
    pose, rate, acc = _random_point()
    s0, sq, sqd, sqdd = stimulus_jacobians(pose, rate, acc, head)
    f, w = cab_stimulus(pose, rate, acc, head)
    np.testing.assert_allclose(s0, np.concatenate([f, w]), atol=1e-14)
    h = 1e-6
    for j, ref in ((0, sq), (1, sqd), (2, sqdd)):
        fd = np.empty((6, 6))
        for i in range(6):
            args_p = [pose.copy(), rate.copy(), acc.copy()]
            args_m = [pose.copy(), rate.copy(), acc.copy()]
            args_p[j][i] += h
            args_m[j][i] -= h
            sp = np.concatenate(cab_stimulus(*args_p, head))
            sm = np.concatenate(cab_stimulus(*args_m, head))
            fd[:, i] = (sp - sm) / (2 * h)
        # central differences: truncation O(h^2 |s'''|) ~ 1e-11, rounding ~ 1e-16 * 10 / h
        np.testing.assert_allclose(ref, fd, rtol=0, atol=1e-8)


def test_level_jacobians_show_the_tilt_gain() -> None:
    _s0, sq, _sqd, sqdd = stimulus_jacobians(np.zeros(6))
    assert sq[0, 4] == pytest.approx(-G)  # df_x / dpitch
    assert sq[1, 3] == pytest.approx(G)  # df_y / droll
    np.testing.assert_allclose(sqdd[:3, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(sqdd[3:, 3:], 0.0, atol=1e-15)  # canals see rates, not acc


def test_surge_model_is_the_mpc_surge_model() -> None:
    """For surge alone at the level pose: otolith x driven by the surge acceleration."""
    lin = linearise(np.zeros(6), freedoms=("surge",), channels=("f_x",))
    oto = otolith_ss(REID_NAHON_1985.otolith_x)
    assert lin.sys.nstates == oto.nstates + 2
    assert lin.sys.input_labels == ["surge_acc"]
    assert lin.sys.output_labels == ["f_x_perceived"]
    # same transfer function: otolith / 1 (acceleration is the specific force)
    for s in (0.1j, 1.0j, 10.0j):
        assert complex(lin.sys(s)) == pytest.approx(complex(oto(s)), rel=1e-12)


def test_linear_model_tracks_the_nonlinear_tilt() -> None:
    """A slow pitch to 2 deg (below the tilt-rate threshold) and hold: the linear model's
    perceived f_x equals the vestibular model run on the exact stimulus to O(theta^2)."""
    dt = 0.001
    t = np.arange(8000) * dt
    rate = TILT_RATE_THRESHOLD * 0.5
    theta_end = math.radians(2.0)
    t_ramp = theta_end / rate
    t0 = 1.0  # at rest before: the reference filter starts at the rest steady state
    theta = np.clip(rate * (t - t0), 0.0, theta_end)
    zero = np.zeros((t.size, 6))
    pose = zero.copy()
    pose[:, 4] = theta
    prate = zero.copy()
    prate[:, 4] = np.diff(theta, prepend=0.0) / dt  # the rate the ZOH input below gives
    f, w = cab_stimulus(pose, prate, zero)
    fp, wp = perceived(t, f, w)
    lin = linearise(np.zeros(6), freedoms=("pitch",))
    # deviation input: pitch acceleration held over one sample at each end of the ramp
    dsys = control.c2d(lin.sys, dt, method="zoh")
    u = np.zeros(t.size)
    k0, k1 = round(t0 / dt), round((t0 + t_ramp) / dt)
    u[k0 - 1] = rate / dt
    u[k1 - 1] = -rate / dt
    resp = control.forced_response(dsys, T=t, U=u[None, :])
    y = np.asarray(resp.outputs)
    assert lin.channels[0] == "f_x"
    assert lin.sys.output_labels[4] == "omega_y_perceived"
    rest = perceived(t, np.tile(lin.stimulus[:3], (t.size, 1)), np.zeros((t.size, 3)))[0]
    err_fx = np.max(np.abs(y[0] + rest[:, 0] - fp[:, 0]))
    # perceived f_x reaches ~0.4 * g * theta = 0.14 m/s^2; linearisation error
    # 0.4 g theta^3 / 6 ~ 4e-6, plus the timing of the ZOH rate steps (the reference holds
    # the backward-difference rate, the model ramps it within the sample): about one
    # sample of the canal's 0.1 s lag, 0.026 rad/s * 1e-3 / 0.1 = 2.6e-4 rad/s
    assert np.max(np.abs(fp[:, 0])) > 0.1
    assert err_fx < 3e-4
    # canal: the pitch rate is perceived (below threshold since 1.5 deg/s < 3 deg/s)
    assert np.max(np.abs(y[4] - wp[:, 1])) < 5e-4
    assert np.max(np.abs(wp[:, 1])) < TILT_RATE_THRESHOLD


def test_freedoms_validation() -> None:
    assert freedom_indices(None) == tuple(range(6))
    assert freedom_indices(("yaw", "surge")) == (0, 5)
    assert FREEDOMS[3] == "roll"
    with pytest.raises(ValueError, match="freedoms: got 'twist'"):
        freedom_indices(("twist",))
    with pytest.raises(ValueError, match="selected twice"):
        freedom_indices(("roll", 3))
    with pytest.raises(ValueError, match="pose: got"):
        linearise(np.zeros(5))
    with pytest.raises(ValueError, match="head_offset"):
        cab_stimulus(np.zeros(6), np.zeros(6), np.zeros(6), (0.0, 1.0))


def test_tilt_rate_threshold_value() -> None:
    assert math.degrees(TILT_RATE_THRESHOLD) == pytest.approx(3.0)
