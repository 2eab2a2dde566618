"""A new obstacle kind is one module and one registration (issue 23): a sphere (tests/sphere_kind.py), registered
here, is in the schema, both cost kernels' results, the certificate, the lower bound, the plots and the geofence."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.patches import Circle

from sphere_kind import Sphere, SphereKind
from thetaplan.certificate import certify
from thetaplan.corridors import find_corridors
from thetaplan.cost import PathCost
from thetaplan.errors import InputError
from thetaplan.export.base import ExportOptions
from thetaplan.export.qgcplan import geofence
from thetaplan.kernels.policy import numba_available
from thetaplan.mission import uav_missions
from thetaplan.planner import PlannerSettings, build_problem
from thetaplan.plans import make_plan
from thetaplan.plots import top_view
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.kinds import KINDS, kind_of, register_kind, unregister_kind
from thetaplan.site.load import parse_scenario
from thetaplan.site.validity import clearances, obstacles_containing

FAR = {"center": [50, 90, 0], "radius": 4, "height": 20}  # a cylinder out of the way: the sphere is obstacles[1]
BALL = {"sphere": [50, 50, 20], "radius": 8}
AS_CYLINDER = {"center": [50, 50, 12], "radius": 8, "height": 28}  # the ball's circumscribed cylinder


def site(*obstacles):
    return parse_scenario({
        "name": "ball", "origin": {"lat": 47.0, "lon": 8.0},
        "bounds": {"x": [0, 100], "y": [0, 100], "z": [0, 50]},
        "start": [10, 50, 20], "target": [90, 50, 20], "altitude": {"min": 10, "max": 30},
        "obstacles": list(obstacles), "formation": {"offsets": [[1, 0, 0], [-1, 0, 0]], "uav_radius": 0.5},
    }, source="ball.yaml")


@pytest.fixture
def sphere():
    register_kind(SphereKind())
    yield site(FAR, BALL)
    unregister_kind("sphere")


def one_uav(p0, p1):
    return np.array([[p0, p1]], dtype=float)


def test_the_schema_takes_the_registered_kind_and_forgets_it_after(sphere):
    assert isinstance(sphere.obstacles[1], Sphere) and kind_of(sphere.obstacles[1]).tag == "sphere"
    with pytest.raises(InputError, match=r"obstacles\[1\].radius"):
        site(FAR, {"sphere": [50, 50, 20], "radius": -1})
    assert "sphere" in KINDS


def test_without_the_registration_a_sphere_is_no_obstacle():
    assert "sphere" not in KINDS
    with pytest.raises(InputError, match=r"obstacles\[1\]: expected a cylinder"):
        site(FAR, BALL)


@pytest.mark.parametrize("kernel", ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba is not installed"))])
def test_both_kernels_see_the_ball_as_its_circumscribed_cylinder(sphere, kernel):
    straight = np.array([[[10, 50, 20], [50, 50, 20], [90, 50, 20]]], dtype=float)
    for violation in ("paper", "exact"):
        ball = PathCost(sphere, violation=violation, kernel=kernel).terms(straight)
        cylinder = PathCost(site(FAR, AS_CYLINDER), violation=violation, kernel=kernel).terms(straight)
        far_only = PathCost(site(FAR), violation=violation, kernel=kernel).terms(straight)
        assert ball.violation[0] > 0 and far_only.violation[0] == 0
        assert ball.violation[0] == pytest.approx(cylinder.violation[0], rel=1e-12, abs=0)


def test_the_certificate_uses_the_balls_exact_geometry(sphere):
    through = certify(one_uav([10, 50, 20], [90, 50, 20]), sphere)
    assert not through.feasible and [c.obstacle for c in through.conflicts] == [1]
    assert through.conflicts[0].clearance == pytest.approx(-8.0)  # through the centre: 0 − radius
    # z = 27, x = 56: inside the circumscribed cylinder (6 m from its axis) but √(6² + 7²) = 9.22 m from the centre
    corner = one_uav([56, 40, 27], [56, 60, 27])
    assert clearances(corner, sphere)[0, 0, 1] == pytest.approx(np.sqrt(85.0) - 8.0)
    assert certify(corner, sphere).feasible
    assert list(obstacles_containing(sphere, np.array([50.0, 50.0, 27.0]))) == [1]
    assert list(obstacles_containing(sphere, np.array([56.0, 50.0, 27.0]))) == []


def test_the_lower_bound_goes_around_the_ball(sphere):
    settings = PlannerSettings.resolve(sphere)
    ball = find_corridors(build_problem(sphere, settings)).bound
    cylinder = find_corridors(build_problem(site(FAR, AS_CYLINDER), settings)).bound
    free = find_corridors(build_problem(site(FAR), settings)).bound
    assert free.length == pytest.approx(80.0) and ball.length > 80.0
    assert ball.length == pytest.approx(cylinder.length, rel=1e-12)


def detour(scenario):
    centroid = np.array([[10, 50, 20], [50, 20, 20], [90, 50, 20]], dtype=float)
    return make_plan(scenario, PlannerSettings(), centroid, np.zeros(1), 0, 0.0, "hand-made")


def test_the_top_view_draws_the_ball_as_a_circle(sphere):
    ax = top_view(detour(sphere)).axes[0]
    discs = [(tuple(p.center), p.radius) for p in ax.patches if isinstance(p, Circle)]
    assert ((50.0, 50.0), 8.0) in discs  # NEU: east = y, north = x


def test_the_geofence_fences_the_ball(sphere):
    plan = detour(sphere)
    options = ExportOptions()
    flown = uav_missions(plan.names, plan.paths, options, sphere.ground_height)[0]
    frame = LocalFrame.of(sphere)
    fence = geofence(plan, frame, flown, inflate=0.5)
    centre = frame.to_geodetic(np.array([50.0, 50.0, 12.0]))[:2]
    assert any(np.allclose(c["circle"]["center"], centre) and c["circle"]["radius"] == 8.5 for c in fence["circles"])
