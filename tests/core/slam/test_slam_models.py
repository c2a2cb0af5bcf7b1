"""Motion, range-bearing and stereo models against hand values and central finite differences."""

import math

import numpy as np
import pytest

from camsensor.core.slam import range_bearing as rb
from camsensor.core.slam import stereo_camera as sc
from camsensor.core.slam.angles import wrap_angle
from camsensor.core.slam.sensor_adapter import builtin_noise_model
from camsensor.core.slam.vehicle import motion_jacobians, move, steer_toward_waypoint

FD_STEP = 1e-6
FD_TOL = 1e-6   # central differences: truncation O(h^2) ~ 1e-12 plus rounding ~ eps/h ~ 1e-10, x curvature


def central_diff(f, x, h=FD_STEP):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def test_wrap_angle_hand_values():
    # oracle: definition, [-pi, pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2, abs=1e-15)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2, abs=1e-15)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi, abs=1e-15)


def test_move_hand_values():
    # oracle: hand calculation of the bicycle model, V = 3 m/s, dt = 0.025 s, WB = 4 m
    straight = move([1.0, 2.0, 0.0], 3.0, 0.0, 4.0, 0.025)
    np.testing.assert_allclose(straight, [1.075, 2.0, 0.0], atol=1e-15)
    G = math.radians(10)
    out = move([0.0, 0.0, math.pi / 2], 3.0, G, 4.0, 0.025)
    np.testing.assert_allclose(out, [0.075 * math.cos(G + math.pi / 2), 0.075 * math.sin(G + math.pi / 2),
                                     math.pi / 2 + 0.075 * math.sin(G) / 4.0], atol=1e-15)


def test_move_broadcasts_over_particles():
    # oracle: identity, the batched call equals the row-by-row call
    poses = np.array([[0.0, 0.0, 0.1], [1.0, -1.0, 3.0], [5.0, 2.0, -2.0]])
    batched = move(poses, 3.2, 0.05, 4.0, 0.025)
    for p, b in zip(poses, batched):
        np.testing.assert_allclose(move(p, 3.2, 0.05, 4.0, 0.025), b, atol=1e-15)


@pytest.mark.parametrize("pose,V,G", [([1.0, 2.0, 0.3], 3.0, 0.2), ([-4.0, 0.5, -2.9], 2.5, -0.4)])
def test_motion_jacobians_match_finite_differences(pose, V, G):
    G_pose, G_u = motion_jacobians(np.array(pose), V, G, 4.0, 0.025)
    np.testing.assert_allclose(G_pose, central_diff(lambda p: move(p, V, G, 4.0, 0.025), pose), atol=FD_TOL)
    np.testing.assert_allclose(G_u, central_diff(lambda u: move(pose, u[0], u[1], 4.0, 0.025), [V, G]), atol=FD_TOL)


def test_steering_clips_rate_and_angle():
    # oracle: hand values; waypoint straight left needs +90 deg, the rate limit allows 20 deg/s * 0.025 s
    wp = np.array([[0.0, 10.0]])
    G, i = steer_toward_waypoint(np.zeros(3), wp, 0, 0.0, 1.0, math.radians(20), math.radians(30), 0.025)
    assert (G, i) == (pytest.approx(math.radians(0.5)), 0)
    G, _ = steer_toward_waypoint(np.zeros(3), wp, 0, math.radians(29.8), 1.0, math.radians(20), math.radians(30), 0.025)
    assert G == pytest.approx(math.radians(30))
    _, i = steer_toward_waypoint(np.array([0.0, 9.5, 0.0]), wp, 0, 0.0, 1.0, 1.0, 1.0, 0.025)
    assert i == -1   # last waypoint reached within 1 m: the lap is done


def test_range_bearing_hand_values():
    # oracle: 3-4-5 triangle
    z = rb.observe([0.0, 0.0, 0.0], [3.0, 4.0])
    np.testing.assert_allclose(z, [5.0, math.atan2(4, 3)], atol=1e-15)
    z = rb.observe([1.0, 1.0, math.pi / 2], [4.0, 5.0])
    np.testing.assert_allclose(z, [5.0, math.atan2(4, 3) - math.pi / 2], atol=1e-15)
    z = rb.observe([0.0, 0.0, 3.0], [-1.0, -0.1])     # bearing wraps into [-pi, pi)
    assert -math.pi <= z[1] < math.pi


@pytest.mark.parametrize("pose,lm", [([0.5, -1.0, 0.4], [7.0, 3.0]), ([10.0, 2.0, -3.0], [-4.0, 1.0])])
def test_range_bearing_jacobians_match_finite_differences(pose, lm):
    pose, lm = np.array(pose), np.array(lm)
    z, H_pose, H_lm = rb.observe_with_jacobians(pose, lm)
    np.testing.assert_allclose(z, rb.observe(pose, lm), atol=1e-15)
    np.testing.assert_allclose(H_pose, central_diff(lambda p: rb.observe(p, lm), pose), atol=FD_TOL)
    np.testing.assert_allclose(H_lm, central_diff(lambda q: rb.observe(pose, q), lm), atol=FD_TOL)


def test_landmark_initialisation_inverts_observation_and_jacobians():
    pose, lm = np.array([2.0, -3.0, 1.1]), np.array([-5.0, 8.0])
    z = rb.observe(pose, lm)
    est, G_pose, G_z = rb.landmark_from_observation(pose, z)
    np.testing.assert_allclose(est, lm, atol=1e-12)                    # oracle: identity h^-1(h(x)) = x
    np.testing.assert_allclose(G_pose, central_diff(lambda p: rb.landmark_from_observation(p, z)[0], pose), atol=FD_TOL)
    np.testing.assert_allclose(G_z, central_diff(lambda q: rb.landmark_from_observation(pose, q)[0], z), atol=FD_TOL)


def test_visibility_is_forward_half_plane_within_range():
    # oracle: SLAM.md rule dx cos(phi) + dy sin(phi) > 0 and range < MAX_RANGE
    lms = np.array([[10.0, 0.0], [-10.0, 0.0], [0.0, 10.0], [29.9, 0.0], [30.1, 0.0], [1.0, 20.0]])
    np.testing.assert_array_equal(rb.visible_mask(np.zeros(3), lms, 30.0), [True, False, False, True, False, True])


CAM = builtin_noise_model("paper-bands")


def test_stereo_projection_hand_values():
    # oracle: pinhole by hand; vehicle at origin facing +x, landmark 2 m ahead, 0.5 m left, 0.1 m up
    z, _, _, r = sc.observe_with_jacobians(np.zeros(3), np.array([2.0, 0.5, 0.1]), CAM, 0.05)
    np.testing.assert_allclose(z, [500 * -0.5 / 2 + 319.5, 500 * -0.1 / 2 + 239.5, 500 * -0.55 / 2 + 319.5], atol=1e-12)
    assert r == pytest.approx(math.sqrt(4 + 0.25 + 0.01))


@pytest.mark.parametrize("pose,lm", [([0.3, -0.2, 0.7], [1.5, 1.0, 0.2]), ([-1.0, 2.0, -2.5], [-2.2, 1.1, -0.3])])
def test_stereo_jacobians_and_triangulation(pose, lm):
    pose, lm = np.array(pose), np.array(lm)
    b = 0.05
    def h(p, q):
        return sc.observe_with_jacobians(p, q, CAM, b)[0]
    z, H_pose, H_lm, _ = sc.observe_with_jacobians(pose, lm, CAM, b)
    np.testing.assert_allclose(H_pose, central_diff(lambda p: h(p, lm), pose), rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(H_lm, central_diff(lambda q: h(pose, q), lm), rtol=1e-6, atol=1e-4)
    est, G_pose, G_z = sc.landmark_from_stereo(pose, z, CAM, b)
    np.testing.assert_allclose(est, lm, atol=1e-12)                    # oracle: identity
    def g(p, q):
        return sc.landmark_from_stereo(p, q, CAM, b)[0]
    np.testing.assert_allclose(G_pose, central_diff(lambda p: g(p, z), pose), atol=FD_TOL)
    np.testing.assert_allclose(G_z, central_diff(lambda q: g(pose, q), z, h=1e-5), atol=1e-7)
