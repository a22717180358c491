"""Scenarios whose aircraft arrive on a fixed step whatever their actions (shared by tests/ and
the client test folders tests_rllib/ and tests_agilerl/; not a test module itself)."""

import numpy as np

from nfair_env.scenarios import AircraftLimits, Scenario, Workspace

#: The env step on which aircraft 0 of :func:`arrive_at_step_six` arrives, whatever it does.
ARRIVAL_STEP = 6


def arrive_at_step_six() -> Scenario:
    """Aircraft 0 arrives on step 6 whatever its actions: it flies 4.9e-4 to 5e-4 per step
    (its speed range), turns at most 1e-4 rad per step, and starts 0.01275 from its goal
    (arrival radius 0.01): 5 steps cover at most 0.0025, 6 at least 0.00294. A valid scenario
    cannot make it arrive on step 1 (the goal must lie beyond arrival radius + one substep).
    Aircraft 1 and 2 are far from their goals, so they fly on (and are truncated, or frozen)."""
    lim = AircraftLimits.broadcast(3, u_min=[4.9e-4, -2e-3, -2e-3], u_max=[5e-4, 2e-3, 2e-3], u_desired=5e-4,
                                   omega_max=[1e-4, 0.05, 0.05], climb_limit=np.deg2rad(15),
                                   descent_limit=np.deg2rad(-20), radius=0.025)
    return Scenario(
        name="arrive_at_step_six",
        start_pos=np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]]),
        start_heading=np.array([0.0, np.pi, -np.pi / 2]),
        goal_pos=np.array([[0.01275, 0.0, 0.0], [-0.6, 0.0, 0.0], [0.0, -0.6, 0.0]]),
        goal_heading=np.array([0.0, np.pi, -np.pi / 2]),
        limits=lim, sep_h=0.05, sep_v=0.05, lookahead=100.0, workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0, max_steps=500, target_radius=0.01, arrival_radius=0.01,
        arrival_heading_tol=np.deg2rad(10), sensing_radius=0.3,
    )


#: Each flight of :func:`two_flights` (a timed scenario: flows) arrives this many steps after it enters.
ARRIVE = 6


def two_flights(second_entry: float, slots: int = 1, max_steps: int = 40) -> Scenario:
    """Flight 0 enters at t = 0 and flight 1 at ``second_entry``; each arrives exactly 6 steps
    after entering whatever its actions (as in :func:`arrive_at_step_six`: speeds 4.9e-4 to 5e-4 per step,
    turns of at most 1e-4 rad per step, 0.01275 from its goal with arrival radius 0.01)."""
    lim = AircraftLimits.broadcast(2, u_min=4.9e-4, u_max=5e-4, u_desired=5e-4, omega_max=1e-4,
                                   climb_limit=np.deg2rad(15), descent_limit=np.deg2rad(-20), radius=0.025)
    return Scenario(
        name="two_flights", start_pos=np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]),
        start_heading=np.array([0.0, np.pi]),
        goal_pos=np.array([[0.01275, 0.0, 0.0], [0.5 - 0.01275, 0.0, 0.0]]), goal_heading=np.array([0.0, np.pi]),
        limits=lim, sep_h=0.05, sep_v=0.05, lookahead=100.0, workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0, max_steps=max_steps, target_radius=0.01, arrival_radius=0.01, arrival_heading_tol=np.deg2rad(10),
        sensing_radius=0.3, start_time=np.array([0.0, float(second_entry)]), slots=slots,
    )
