"""The refinement NLP: built without a solver, then solved with IPOPT."""

import dataclasses

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from planner.errors import PlanningError
from planner.refinement import (
    N_VARIABLES,
    build_refinement,
    solve_refinement,
    torso_corner_points_base,
)
from planner.schedule import build_schedule
from robots.dimensions import robot_dimensions
from robots.rotations import rpy_to_quaternion_xyzw


@pytest.fixture(scope="module")
def flat_problem(robot, flat_crawl, flat_scenario):
    sequence, settings = flat_crawl
    schedule = build_schedule(sequence, flat_scenario.terrain, settings, robot_dimensions(robot))
    return schedule, build_refinement(robot, flat_scenario, schedule, settings), settings


def test_problem_shapes_and_labels(flat_problem):
    schedule, problem, _ = flat_problem
    assert problem.x0.shape == (N_VARIABLES * schedule.n_knots,)
    assert len(problem.constraint_labels) == problem.lbg.shape[0]
    groups = {group for group, _ in problem.constraint_labels}
    assert {"stance_foot", "swing_box_x", "swing_box_y", "swing_height", "com_support"} <= groups


def test_stance_rows_are_forward_kinematics_minus_footholds(robot, flat_problem):
    schedule, problem, _ = flat_problem
    g = problem.constraint_values(problem.x0)
    knots = problem.x0.reshape(schedule.n_knots, N_VARIABLES)
    rows = [i for i, (group, _) in enumerate(problem.constraint_labels) if group == "stance_foot"]
    k = problem.constraint_labels[rows[0]][1]
    q = robot.configuration(knots[k, :3], rpy_to_quaternion_xyzw(knots[k, 3:6]), knots[k, 6:])
    first_foot = int(np.flatnonzero(schedule.contact[k])[0])
    np.testing.assert_allclose(g[rows[:3]], robot.foot_positions(q)[first_foot], atol=1e-9)
    np.testing.assert_allclose(problem.lbg[rows[:3]], schedule.foot_targets[k, first_foot])


def test_initial_guess_is_nearly_feasible(flat_problem):
    _, problem, _ = flat_problem
    assert problem.violations(problem.x0).max() < 0.02


def test_bounds_pin_the_start_and_goal(flat_problem, flat_scenario):
    schedule, problem, _ = flat_problem
    lbx = problem.lbx.reshape(schedule.n_knots, N_VARIABLES)
    ubx = problem.ubx.reshape(schedule.n_knots, N_VARIABLES)
    start = flat_scenario.start
    np.testing.assert_array_equal(lbx[0, :6], [start.x, start.y, start.z, 0, 0, start.yaw])
    np.testing.assert_array_equal(lbx[0, :6], ubx[0, :6])
    goal = flat_scenario.goal.base
    np.testing.assert_array_equal(lbx[-1, [0, 1, 5]], [goal.x, goal.y, goal.yaw])


def test_gradient_of_the_cost_matches_finite_differences(flat_problem):
    _, problem, _ = flat_problem
    f = ca.Function("f", [problem.nlp["x"]], [problem.nlp["f"]])
    grad = ca.Function("g", [problem.nlp["x"]], [ca.gradient(problem.nlp["f"], problem.nlp["x"])])
    x0 = problem.x0
    analytic = np.array(grad(x0)).ravel()
    rng = np.random.default_rng(0)
    for _ in range(5):
        direction = rng.normal(size=x0.shape)
        eps = 1e-6
        numeric = (float(f(x0 + eps * direction)) - float(f(x0 - eps * direction))) / (2 * eps)
        assert numeric == pytest.approx(analytic @ direction, rel=1e-5, abs=1e-6)


def test_solution_satisfies_every_constraint(flat_problem, robot):
    schedule, problem, settings = flat_problem
    result = solve_refinement(problem, settings)
    x = np.hstack([result.base, result.joints]).ravel()
    assert problem.violations(x).max() <= 1e-5
    assert result.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    for k in range(schedule.n_knots):
        q = robot.configuration(result.base[k, :3], result.base_quaternions()[k], result.joints[k])
        feet = robot.foot_positions(q)
        down = schedule.contact[k]
        np.testing.assert_allclose(feet[down], schedule.foot_targets[k, down], atol=1e-5)


def test_an_infeasible_problem_fails_in_the_refinement_stage(flat_problem):
    _, problem, settings = flat_problem
    lbg = problem.lbg.copy()
    ubg = problem.ubg.copy()
    rows = [i for i, (group, _) in enumerate(problem.constraint_labels) if group == "stance_foot"]
    lbg[rows[2]] = ubg[rows[2]] = -1.0  # a stance foot one metre below the ground: out of reach
    broken = dataclasses.replace(problem, lbg=lbg, ubg=ubg)
    with pytest.raises(PlanningError, match="refinement") as error:
        solve_refinement(broken, dataclasses.replace(settings, nlp_max_iterations=50))
    assert error.value.stage == "refinement" and "stance_foot" in str(error.value)


def test_torso_corner_points_enclose_the_torso(robot):
    points = torso_corner_points_base(robot)
    assert points.shape == (8 * len(robot.torso_shapes), 3)
    assert points[:, 2].max() > 0.15 and points[:, 0].max() > 0.45


def test_upper_leg_clearance_holds_the_upper_legs_under_a_bar(robot, flat_crawl, flat_scenario):
    from planner.leg_corners import upper_leg_corners_function
    from scenarios.terrain import Box

    sequence, settings = flat_crawl
    schedule = build_schedule(sequence, flat_scenario.terrain, settings, robot_dimensions(robot))
    plain = build_refinement(robot, flat_scenario, schedule, settings, upper_leg_clearance=0.01)
    assert "upper_leg_clearance" not in {group for group, _ in plain.constraint_labels}  # no box overhead
    corners = upper_leg_corners_function(robot)
    knots = plain.x0.reshape(-1, N_VARIABLES)
    highest = max(float(np.max(np.array(corners(k[:3], k[3:6], k[6:]))[2])) for k in knots)
    torso = torso_corner_points_base(robot)
    torso_top = max(float(np.max(k[2] + torso @ pin.rpy.rpyToMatrix(k[3:6]).T[:, 2])) for k in knots)
    # A wide bar over the walk, above the torso; the legs held 2 cm lower than the guess has them.
    bottom = max(highest, torso_top) + 0.05
    clearance = bottom - highest + 0.02
    bar = Box(center=(1.3, 0.0, bottom + 0.05), size=(1.5, 2.0, 0.1), yaw=0.0, steppable=False)
    terrain = dataclasses.replace(flat_scenario.terrain, boxes=(*flat_scenario.terrain.boxes, bar))
    scenario = dataclasses.replace(flat_scenario, terrain=terrain)
    problem = build_refinement(robot, scenario, schedule, settings, upper_leg_clearance=clearance)
    rows = [k for group, k in problem.constraint_labels if group == "upper_leg_clearance"]
    assert len(rows) > 0
    without = build_refinement(robot, scenario, schedule, settings)
    assert "upper_leg_clearance" not in {group for group, _ in without.constraint_labels}
    result = solve_refinement(problem, settings)
    x = np.hstack([result.base, result.joints]).ravel()
    labels = np.array([group == "upper_leg_clearance" for group, _ in problem.constraint_labels])
    # Each row is the bar's bottom less a corner's height: at least the clearance at the solution, and the
    # guess broke at least one row by nearly the 2 cm asked.
    assert problem.constraint_values(x)[labels].min() >= clearance - 1e-6
    assert problem.constraint_values(problem.x0)[labels].min() < clearance - 0.015


@pytest.mark.parametrize("clearance", [float("nan"), -0.01, float("inf")])
def test_a_bad_upper_leg_clearance_is_refused(robot, flat_crawl, flat_scenario, clearance):
    sequence, settings = flat_crawl
    schedule = build_schedule(sequence, flat_scenario.terrain, settings, robot_dimensions(robot))
    with pytest.raises(PlanningError, match="upper_leg_clearance: expected a finite distance >= 0 m"):
        build_refinement(robot, flat_scenario, schedule, settings, upper_leg_clearance=clearance)
