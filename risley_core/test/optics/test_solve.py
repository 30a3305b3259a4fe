"""
Inverse solutions, exit-point analysis and reachability (Sec. 3.1).

Every solution is scored by an independent forward trace of the returned angles.
"""

import math

import numpy as np
import pytest
from risley_core.optics import (
    choose_solution,
    nearest_equivalent,
    PrismPair,
    Solver,
    trace,
    wrap_to_pi,
)

TOL = 1e-7  # the paper's IRM threshold, 0.1 um


def targets_in_annulus(solver, distance, radii=12, azimuths=9, margin=1e-4):
    a = solver.annulus(distance)
    z = solver.prisms.plane_separation + distance
    out = []
    for r in np.linspace(a.inner_radius + margin, a.outer_radius - margin, radii):
        for phi in np.linspace(-math.pi, math.pi, azimuths, endpoint=False):
            out.append((r * math.cos(phi), r * math.sin(phi), z))
    return out


def miss(prisms, t1, t2, target):
    hit = trace(prisms, t1, t2, target[2] - prisms.plane_separation).target_point
    return math.hypot(hit[0] - target[0], hit[1] - target[1])


@pytest.mark.parametrize('distance', [0.3, 1.0, 4.0])
@pytest.mark.parametrize('method', ['exact', 'irm'])
def test_both_solution_sets_hit_the_target(prisms, solver, distance, method):
    for target in targets_in_annulus(solver, distance):
        s = solver.solve(target, method=method)
        assert s.status == 'ok'
        assert s.residual <= TOL
        assert miss(prisms, s.theta1, s.theta2, target) <= TOL
        assert miss(prisms, *s.alternative, target) <= TOL


def test_irm_needs_fewer_than_nine_iterations_over_the_reachable_region(solver):
    """
    The paper's claim at D2 = 1 m, checked on a dense polar grid of the annulus.

    It holds from 0.1 mm outside the blind-zone edge to the outer edge; closer to
    the blind zone the exit point turns fast with the aim and IRM needs more passes
    (docs/results.md states how many), but still converges.
    """
    a = solver.annulus(1.0)
    counts = [
        solver.solve(t, method='irm').iterations
        for t in targets_in_annulus(solver, 1.0, radii=60, azimuths=12, margin=1e-4)
    ]
    assert max(counts) < 9
    near_edge = [solver.solve((a.inner_radius + 1e-9, 0.0, 1.067), method='irm')]
    assert near_edge[0].status == 'ok' and near_edge[0].residual <= TOL
    assert near_edge[0].iterations <= 20


def test_two_step_misses_by_the_exit_point_offset_and_irm_removes_it(prisms, solver):
    """Fig. 9: the two-step method aims the right direction from the wrong point."""
    d1 = prisms.plane_separation
    errors = []
    # 10 mm inside the outer edge: nearer, the two-step aim exceeds the maximum pitch.
    for target in targets_in_annulus(solver, 1.0, radii=8, azimuths=6, margin=0.01):
        two = solver.solve(target, method='two-step')
        exit_point = trace(prisms, two.theta1, two.theta2, 1.0).exit_point
        # Direction exact from (0, 0, D1): the hit is the target shifted by M4's offset.
        assert exit_point[2] == pytest.approx(d1)
        m = miss(prisms, two.theta1, two.theta2, target)
        assert m == pytest.approx(math.hypot(exit_point[0], exit_point[1]), abs=1e-10)
        errors.append(m)
        irm = solver.solve(target, method='irm')
        assert miss(prisms, irm.theta1, irm.theta2, target) <= TOL
    assert 3.5e-3 < min(errors) and max(errors) < 5.5e-3  # millimetres, as in Fig. 9


def test_first_order_two_step_is_close_but_not_exact(prisms, solver):
    for target in targets_in_annulus(solver, 1.0, radii=5, azimuths=4, margin=0.02):
        s = solver.solve(target, method='first-order')
        assert 1e-3 < miss(prisms, s.theta1, s.theta2, target) < 0.02


def test_exit_point_offset_is_about_5_mm_at_full_deflection(prisms):
    m4 = trace(prisms, 0.0, 0.0).exit_point
    d_m = math.hypot(m4[0], m4[1])
    assert d_m == pytest.approx(5e-3, rel=0.1)  # the paper's "about 5 mm" (Sec. 4)


def exit_offset(prisms, delta):
    m4 = trace(prisms, 0.5 * delta, -0.5 * delta).exit_point
    return math.hypot(m4[0], m4[1])


def test_exit_point_offset_depends_on_pitch_only_and_grows_with_it(prisms):
    """Fig. 7(a), 7(b): d_m is the same for every azimuth and rises with pitch."""
    for delta in (0.3, 1.5, 2.7):
        base = exit_offset(prisms, delta)
        for common in (0.4, 2.0, -2.9):
            m4 = trace(prisms, common + 0.5 * delta, common - 0.5 * delta).exit_point
            assert math.hypot(m4[0], m4[1]) == pytest.approx(base, abs=1e-15)
    offsets = [exit_offset(prisms, d) for d in np.linspace(math.pi, 0.0, 30)]  # pitch rising
    assert np.all(np.diff(offsets) > 0)


def test_exit_point_offset_trends_with_d1_alpha_and_d0():
    """Fig. 7(b)-(d): d_m grows with D1 and alpha and shrinks as d0 grows."""

    def extremes(**kw):
        p = PrismPair(
            **{
                'refractive_index': 1.517,
                'wedge_angle': math.radians(10),
                'thin_end_thickness': 0.005,
                'clear_aperture': 0.08,
                'plane_separation': 0.067,
                **kw,
            }
        )
        return exit_offset(p, 0.0), exit_offset(p, math.pi)  # d_m,max, d_m,min

    for key, values, sign in [
        ('plane_separation', [0.06, 0.067, 0.09], 1),
        ('wedge_angle', [math.radians(a) for a in (6, 8, 10)], 1),
        ('thin_end_thickness', [0.003, 0.005, 0.008], -1),
    ]:
        hi = [extremes(**{key: v})[0] for v in values]
        lo = [extremes(**{key: v})[1] for v in values]
        assert np.all(sign * np.diff(hi) > 0), key
        assert np.all(sign * np.diff(lo) > 0), key


def test_blind_zone_is_the_parallel_plate_shift(prisms, solver):
    """
    Check that the blind zone is the parallel-plate shift.

    At Delta = pi surfaces 2 and 3 are parallel: the on-axis ray is displaced by
    h sin(theta_out - alpha) / cos(theta_out), h the gap normal to the faces.
    """
    n, alpha = prisms.refractive_index, prisms.wedge_angle
    h = (prisms.surface3_axial_z - prisms.surface2_axial_z) * math.cos(alpha)
    theta_out = math.asin(n * math.sin(alpha))
    shift = h * math.sin(theta_out - alpha) / math.cos(theta_out)
    for distance in (0.2, 1.0, 10.0):
        a = solver.annulus(distance)
        assert a.inner_radius == pytest.approx(shift, rel=1e-12)
        assert a.inner_u == 0.0
    assert shift == pytest.approx(4.02e-3, abs=0.01e-3)


def test_outer_edge_is_the_aligned_boresight(prisms, solver):
    a = solver.annulus(1.0)
    hit = trace(prisms, 0.0, 0.0, 1.0).target_point
    assert a.outer_radius == pytest.approx(math.hypot(hit[0], hit[1]), rel=1e-14)
    assert math.degrees(a.max_pitch) == pytest.approx(10.48, abs=0.005)


@pytest.mark.parametrize('method', ['exact', 'irm', 'two-step', 'first-order'])
def test_unreachable_targets_get_the_closest_pointing_and_a_status(prisms, solver, method):
    a = solver.annulus(1.0)
    cases = [
        ((0.0, 0.0, 1.067), 'blind_zone'),
        ((0.002, -0.001, 1.067), 'blind_zone'),
        ((0.25, 0.1, 1.067), 'out_of_range'),
        ((-3.0, 4.0, 1.067), 'out_of_range'),
    ]
    for target, status in cases:
        s = solver.solve(target, method=method)
        assert s.status == status
        assert all(math.isfinite(v) for v in (s.theta1, s.theta2, s.residual))
        if method in ('exact', 'irm'):
            r = math.hypot(target[0], target[1])
            edge = a.inner_radius if status == 'blind_zone' else a.outer_radius
            assert s.residual == pytest.approx(abs(edge - r), abs=1e-12)
            assert miss(prisms, s.theta1, s.theta2, target) == pytest.approx(s.residual, abs=1e-9)


def test_bad_targets_raise_clear_errors(solver):
    with pytest.raises(ValueError, match='beyond surface 4'):
        solver.solve((0.1, 0.0, 0.05))
    with pytest.raises(ValueError, match='finite'):
        solver.solve((float('nan'), 0.0, 1.0))
    with pytest.raises(ValueError, match='three numbers'):
        solver.solve((0.1, 0.0))
    with pytest.raises(ValueError, match='method'):
        solver.solve((0.1, 0.0, 1.0), method='newton')


def test_tiny_pitch_is_solved_without_nan(prisms, solver):
    a = solver.annulus(1.0)
    for target in [
        (a.inner_radius * (1 + 1e-12), 0.0, 1.067),
        (0.0, a.outer_radius * (1 - 1e-12), 1.067),
    ]:
        s = solver.solve(target)
        assert s.status == 'ok' and math.isfinite(s.theta1) and s.residual <= TOL


def test_wrap_breaks_the_180_degree_tie_one_way():
    assert wrap_to_pi(math.pi) == pytest.approx(-math.pi)
    assert wrap_to_pi(-math.pi) == pytest.approx(-math.pi)
    assert wrap_to_pi(3 * math.pi) == pytest.approx(-math.pi)
    assert nearest_equivalent(-math.pi + 0.01, math.pi - 0.01) == pytest.approx(math.pi + 0.01)


def test_choice_is_the_nearest_set_and_never_turns_a_full_circle(prisms, solver):
    target = (0.08, -0.05, 1.067)
    s = solver.solve(target)
    set1, set2 = (s.theta1, s.theta2), s.alternative
    near2 = (set2[0] + 0.01 + 6 * math.pi, set2[1] - 0.02 - 4 * math.pi)  # many turns away
    chosen = solver.solve(target, current=near2)
    assert chosen.branch == 2
    assert abs(chosen.theta1 - near2[0]) < 0.02 and abs(chosen.theta2 - near2[1]) < 0.03
    assert miss(prisms, chosen.theta1, chosen.theta2, target) <= TOL
    # Across the +-pi seam: a move of 0.02 rad, not 2 pi - 0.02.
    seam = choose_solution((-math.pi + 0.01, 0.5), (1.0, 2.0), current=(math.pi - 0.01, 0.5))
    assert seam == pytest.approx((math.pi + 0.01, 0.5, 1))
    # Equal cost: set 1 always.
    assert choose_solution((0.1, 0.0), (-0.1, 0.0), current=(0.0, 0.0))[2] == 1
    assert set1 != set2


def test_batch_solve_equals_single_solves(solver):
    rng = np.random.default_rng(7)
    r = rng.uniform(0.0, 0.25, 300)
    phi = rng.uniform(-math.pi, math.pi, 300)
    z = rng.choice([0.567, 1.067, 2.067], 300)
    targets = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    b = solver.solve_batch(targets)
    for i, t in enumerate(targets):
        s = solver.solve(t)
        assert b.status[i] == s.status
        assert b.theta1[i, 0] == pytest.approx(s.theta1, abs=1e-9)
        assert b.theta2[i, 0] == pytest.approx(s.theta2, abs=1e-9)
        assert b.theta1[i, 1] == pytest.approx(s.alternative[0], abs=1e-9)
        assert b.residual[i] == pytest.approx(s.residual, abs=1e-9)
    irm = solver.solve_batch(targets[:20], method='irm')
    assert irm.theta1.shape == (20, 2)


def test_solver_rejects_bad_settings(prisms):
    with pytest.raises(ValueError, match='tolerance'):
        Solver(prisms, tolerance=0.0)
    with pytest.raises(ValueError, match='max_iterations'):
        Solver(prisms, max_iterations=0)
