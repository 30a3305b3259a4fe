"""
The status of a target for a posed camera and a tilted pair: the true reachable region.

The true region is found here apart from the solver: the forward trace (`trace_batch`) scanned
densely over the relative angle near each fold of the map (Delta = 0: the outer edge, pi: the
blind zone), the common angle set by a 1-D Newton on the hit's azimuth, gives the true edge
radius on each azimuth; the closest miss of a target outside is a zooming grid search of the
forward trace over (theta_r1, theta_r2).
"""

from dataclasses import replace
import math

import numpy as np
import pytest
from risley_core.optics import boresight, CameraPose, locate, Solver, trace_batch

DEG = math.pi / 180.0
TOL = 1e-7  # the solver's default tolerance [m]
AZIMUTHS = np.linspace(-math.pi, math.pi, 6, endpoint=False) + 0.3


@pytest.fixture(scope='module')
def bench(system):
    """Return the system with a bench's errors: camera tilted 0.1 deg, 0.5 mm off; tilts 0.02."""
    return replace(
        system,
        camera_pose=CameraPose((0.1 * DEG, -0.06 * DEG, 0.2 * DEG), (0.5e-3, -0.3e-3)),
        prisms=replace(
            system.prisms,
            axis_tilt=tuple(a * DEG for a in (0.02, -0.02, 0.015, 0.02)),
            face_tilt=tuple(a * DEG for a in (-0.02, 0.02, 0.02, -0.015)),
        ),
    )


def hit_map(system):
    """Return (theta1, theta2) arrays -> the boresight's hit (x, y) on the system's plane."""
    ray = boresight(system)
    kwargs = {} if ray is None else {'directions': ray[0], 'starts': ray[1]}

    def hit(t1, t2):
        p = trace_batch(system.prisms, t1, t2, system.target_distance, **kwargs).target_point
        return p[..., 0], p[..., 1]

    return hit


def on_azimuth(hit, phi, deltas):
    """Return the common angle putting each relative angle's hit on azimuth phi, and radius."""
    c = np.full(np.shape(deltas), phi - math.pi)  # a thin pair deviates towards c + pi
    for _ in range(40):
        x, y = hit(c + deltas / 2, c - deltas / 2)
        err = np.angle(np.exp(1j * (np.arctan2(y, x) - phi)))
        if np.abs(err).max() < 1e-15:
            break
        x2, y2 = hit(c + 1e-7 + deltas / 2, c + 1e-7 - deltas / 2)
        c = c - err * 1e-7 / np.angle(np.exp(1j * (np.arctan2(y2, x2) - np.arctan2(y, x))))
    x, y = hit(c + deltas / 2, c - deltas / 2)
    return c, np.hypot(x, y)


def true_edge(hit, phi, outer):
    """Return the true edge radius [m] on azimuth phi: max (outer) or min (inner) over Delta."""
    pick = np.argmax if outer else np.argmin
    deltas = np.linspace(-0.02, 0.02, 401) + (0.0 if outer else math.pi)
    for _ in range(3):
        _, r = on_azimuth(hit, phi, deltas)
        i = int(pick(r))
        deltas = np.linspace(deltas[max(i - 2, 0)], deltas[min(i + 2, len(deltas) - 1)], 401)
    r = on_azimuth(hit, phi, deltas)[1]
    return float(r[pick(r)])


def closest_miss(hit, target, outer, window=0.05):
    """
    Return the least |hit - target| [m] near the fold, by zooming grids.

    For each relative angle of a grid the common angle is searched by a zooming 1-D grid
    (a narrow valley: it moves the hit along the edge), then the relative angle is zoomed.
    """
    phi = math.atan2(target[1], target[0])
    fold = 0.0 if outer else math.pi
    c0 = float(on_azimuth(hit, phi, np.array([fold]))[0][0])
    d = np.linspace(fold - 0.02, fold + 0.02, 41)
    for _ in range(7):
        c = np.linspace(c0 - window, c0 + window, 101)[None, :] + 0.0 * d[:, None]
        for _ in range(9):
            x, y = hit(c + d[:, None] / 2, c - d[:, None] / 2)
            m = np.hypot(x - target[0], y - target[1])
            i = np.argmin(m, axis=1)
            rows = np.arange(len(d))
            best_c, step = c[rows, i], c[:, 1] - c[:, 0]
            c = best_c[:, None] + step[:, None] * np.linspace(-2.0, 2.0, 41)[None, :]
        j = int(np.argmin(m[rows, i]))
        best, c0 = float(m[j, i[j]]), float(best_c[j])
        window = 0.5 * window
        d = np.linspace(d[max(j - 2, 0)], d[min(j + 2, len(d) - 1)], 41)
    return best


def camera_miss(system, angles, target):
    hit = locate(system, system.camera.principal_point, *angles).target_point
    return math.dist(hit[:2], target[:2])


def edge_targets(system, solver):
    """Targets just inside and outside each true edge, and between it and the design's."""
    hit, z = hit_map(system), system.target_plane_z
    design = solver.annulus(system.target_distance)
    cases = []  # (target, status, outer edge?)
    disagree = 0
    for phi in AZIMUTHS:
        for outer in (True, False):
            edge = true_edge(hit, phi, outer)
            ideal = design.outer_radius if outer else design.inner_radius
            radii = [edge + dr for dr in (-3e-5, -2e-6, 2e-6, 3e-5)] + [0.5 * (edge + ideal)]
            for r in radii:
                reached = r < edge if outer else r > edge
                status = 'ok' if reached else 'out_of_range' if outer else 'blind_zone'
                if reached != (design.inner_radius < r < design.outer_radius):
                    disagree += 1
                cases.append(((r * math.cos(phi), r * math.sin(phi), z), status, outer))
    return cases, disagree


@pytest.mark.slow
def test_the_status_is_the_true_regions_and_an_outside_miss_the_true_closest(bench):
    solver = Solver.for_system(bench)
    assert solver.refines
    hit = hit_map(bench)
    cases, disagree = edge_targets(bench, solver)
    assert disagree >= 10  # the design's annulus would have got these wrong
    # Deep in the blind zone and far outside: the closest point may lie at another azimuth.
    z = bench.target_plane_z
    cases += [((3e-4, -2e-4, z), 'blind_zone', False), ((0.2, 0.15, z), 'out_of_range', True)]
    for n, (target, status, outer) in enumerate(cases):
        brute = None if status == 'ok' else closest_miss(hit, target, outer,
                                                         0.05 if n < len(cases) - 2 else 3.2)
        for method in ('exact', 'irm', 'two-step'):
            sol = solver.solve(target, current=(0.3, -0.2), method=method)
            assert sol.status == status, (target, method, sol)
            sets = ((sol.theta1, sol.theta2), sol.alternative)
            if status == 'ok':
                assert sol.residual <= TOL
                for angles in sets:
                    assert camera_miss(bench, angles, target) <= TOL
                # Two distinct solution sets, on either side of the fold.
                if n % 5 == 4 and status == 'ok':
                    apart = (sets[0][0] - sets[0][1]) - (sets[1][0] - sets[1][1])
                    assert abs(math.remainder(apart, 2.0 * math.pi)) > 1e-2
            else:
                assert sol.residual == pytest.approx(brute, abs=1e-11), (target, method)
                for angles in sets:
                    assert camera_miss(bench, angles, target) == pytest.approx(sol.residual,
                                                                               abs=1e-12)
    # solve_batch gives what solve gives.
    targets = [c[0] for c in cases]
    batch = solver.solve_batch(targets)
    for i, target in enumerate(targets):
        sol = solver.solve(target)
        assert batch.status[i] == sol.status
        assert batch.residual[i] == pytest.approx(sol.residual, abs=1e-15)
        assert batch.theta1[i, 0] == pytest.approx(sol.theta1, abs=1e-15)


@pytest.mark.slow
def test_the_margin_bounds_the_true_edges(bench):
    solver = Solver.for_system(bench)
    design = solver.annulus(bench.target_distance)
    margin = solver.margin(bench.target_distance)
    hit = hit_map(bench)
    shifts = [
        abs(true_edge(hit, phi, outer) - (design.outer_radius if outer else design.inner_radius))
        for phi in np.linspace(-math.pi, math.pi, 12, endpoint=False)
        for outer in (True, False)
    ]
    # Tight (within twice the largest shift) and never exceeded.
    assert max(shifts) < margin < 2.0 * max(shifts)
    # Well inside the annulus the refinement is Newton's on the hit, as before: a few passes.
    z = bench.target_plane_z
    for r in (design.inner_radius + 1.5 * margin, 0.1, design.outer_radius - 1.5 * margin):
        sol = solver.solve((r * math.cos(0.4), r * math.sin(0.4), z))
        assert sol.status == 'ok' and sol.iterations <= 12


def test_the_ideal_systems_statuses_are_its_annulus(system):
    solver = Solver(system.prisms)
    assert not solver.refines and solver.margin(system.target_distance) == 0.0
    design = solver.annulus(system.target_distance)
    hit = hit_map(system)
    z = system.target_plane_z
    for phi in AZIMUTHS:
        for outer in (True, False):
            edge = design.outer_radius if outer else design.inner_radius
            assert true_edge(hit, phi, outer) == pytest.approx(edge, abs=1e-11)
            for dr in (-2e-6, 2e-6):
                r = edge + dr
                target = (r * math.cos(phi), r * math.sin(phi), z)
                reached = r < edge if outer else r > edge
                status = 'ok' if reached else 'out_of_range' if outer else 'blind_zone'
                for method in ('exact', 'irm', 'two-step', 'first-order'):
                    assert solver.solve(target, method=method).status == status
                assert solver.solve_batch([target]).status[0] == status
                if not reached:
                    sol = solver.solve(target)
                    assert sol.residual == pytest.approx(abs(dr), abs=1e-12)
