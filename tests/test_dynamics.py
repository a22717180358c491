import numpy as np
import pytest

from nfair_env.dynamics import (
    actions_to_controls, clip_controls, controls_to_actions, flight_path_angle, limit_violations, step_dynamics,
    wrap_angle,
)
from nfair_env.scenarios import AircraftLimits

LIM = AircraftLimits.broadcast(
    4, u_min=-2e-3, u_max=2e-3, u_desired=5e-4, omega_max=0.05, climb_limit=np.deg2rad(15),
    descent_limit=np.deg2rad(-20), radius=0.025,
)


def euler(pos, heading, u, w, omega, dt, n):
    """Fine explicit Euler reference of model (1)."""
    p, h = pos.copy(), heading.copy()
    h_dt = dt / n
    for _ in range(n):  # bounded
        p = p + np.stack([u * np.cos(h), u * np.sin(h), w], -1) * h_dt
        h = h + omega * h_dt
    return p, h


@pytest.mark.parametrize("omega", [0.0, 1e-7, 0.05, -0.3, 2.0])
def test_arc_matches_fine_euler(omega):
    rng = np.random.default_rng(1)
    pos = rng.normal(size=(3, 3))
    heading = rng.uniform(-np.pi, np.pi, 3)
    u = np.array([1.0, -0.5, 2.0])
    w = np.array([0.1, -0.2, 0.0])
    om = np.full(3, omega)
    p1, h1 = step_dynamics(pos, heading, u, w, om, 1.5)
    p2, h2 = euler(pos, heading, u, w, om, 1.5, 20000)
    np.testing.assert_allclose(p1, p2, atol=2e-4 * max(1, abs(omega)))
    np.testing.assert_allclose(wrap_angle(h1 - h2), 0, atol=1e-9)


def test_full_circle_returns_to_start():
    pos = np.zeros((1, 3))
    p, h = step_dynamics(pos, np.zeros(1), np.ones(1), np.zeros(1), np.full(1, 2 * np.pi / 10), 10.0)
    np.testing.assert_allclose(p, 0, atol=1e-12)


def test_straight_line_exact():
    p, h = step_dynamics(np.zeros((1, 3)), np.array([np.pi / 2]), np.array([3.0]), np.array([1.0]), np.zeros(1), 2.0)
    np.testing.assert_allclose(p, [[0, 6, 2]], atol=1e-12)
    assert h[0] == pytest.approx(np.pi / 2)


def test_batch_axis():
    pos = np.zeros((2, 4, 3))
    p, h = step_dynamics(pos, np.zeros((2, 4)), np.ones((2, 4)), np.zeros((2, 4)), np.zeros((2, 4)), 1.0)
    assert p.shape == (2, 4, 3) and h.shape == (2, 4)


def test_action_map_zero_is_cruise_level_straight():
    u, w, om = actions_to_controls(np.zeros((4, 3)), LIM)
    np.testing.assert_allclose(u, 5e-4)
    np.testing.assert_allclose(w, 0)
    np.testing.assert_allclose(om, 0)


def test_action_map_corners_and_inverse():
    a = np.array([[1, 1, 1], [-1, -1, -1], [0.3, -0.4, 0.2], [-0.7, 0.9, -0.5]], dtype=np.float32)
    u, w, om = actions_to_controls(a, LIM)
    assert u[0] == pytest.approx(2e-3) and u[1] == pytest.approx(-2e-3)
    assert flight_path_angle(u[0:1], w[0:1])[0] == pytest.approx(np.deg2rad(15))
    assert flight_path_angle(u[1:2], w[1:2])[0] == pytest.approx(np.deg2rad(-20))
    np.testing.assert_allclose(controls_to_actions(u, w, om, LIM), a, atol=1e-6)


def test_every_action_is_legal():
    rng = np.random.default_rng(0)
    for _ in range(50):  # bounded
        a = rng.uniform(-3, 3, (4, 3))
        u, w, om = actions_to_controls(a, LIM)
        assert not limit_violations(u, w, om, LIM).any()


def test_clip_controls_projects_onto_limits():
    u, w, om = clip_controls(np.array([1.0, -1.0, 0.0, 1e-4]), np.array([1.0, 1.0, 1.0, -1.0]), np.array([1, -1, 0, 0.0]), LIM)
    assert not limit_violations(u, w, om, LIM).any()
    assert w[2] == 0.0  # no vertical speed without horizontal speed
