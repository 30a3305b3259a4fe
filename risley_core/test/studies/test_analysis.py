"""
`risley analyze`, checked against independent computations.

The numbers are checked against independent computations (finite differences, closed forms), not
against the code's own earlier output.
"""

import math

import numpy as np
import pytest
from risley_core.apps.analysis import write_report
from risley_core.optics import locate, trace
from risley_core.studies.regions import RPM_PAPER, speed_ratios, tracking_region
from risley_core.studies.sensitivity import sensitivities

D135 = math.radians(135.0)


def central_difference(system, wrt, step):
    """d(A4, M4) / d param of pixel (c + 100, c + 100) by a central difference of locate."""
    from dataclasses import replace

    cx, cy = system.camera.principal_point
    out = []
    for sign in (+1, -1):
        cam, pr = system.camera, system.prisms
        if wrt == 'f':
            s = replace(system, camera=replace(cam, focal_length=cam.focal_length + sign * step))
        else:
            s = replace(system, prisms=replace(pr, wedge_angle=pr.wedge_angle + sign * step))
        r = locate(s, (cx + 100, cy + 100), D135, D135)
        out.append(np.array([r.direction[0], r.direction[1], r.exit_point[0], r.exit_point[1]]))
    return (out[0] - out[1]) / (2 * step)


@pytest.mark.parametrize('wrt, step', [('f', 1e-6), ('alpha', 1e-6)])
def test_complex_step_derivatives_match_finite_differences(system, wrt, step):
    exact = np.array(sensitivities(system, D135, D135, 100, 100, wrt), float)
    assert exact == pytest.approx(central_difference(system, wrt, step), rel=1e-5, abs=1e-9)


def test_sensitivity_statements_of_sec_2_3(system):
    # (135, 135) deg: the ray lies in the principal section, x and y parts equal in size.
    d = sensitivities(system, D135, D135, 100, 100, 'f')
    assert abs(d[0]) == pytest.approx(abs(d[1]), rel=1e-9)
    assert abs(d[2]) == pytest.approx(abs(d[3]), rel=1e-9)
    # All four fall as f grows (Fig. 4).
    fs = np.linspace(0.008, 0.05, 30)
    for series in sensitivities(system, D135, D135, 100, 100, 'f', f=fs):
        assert np.all(np.diff(np.abs(series)) < 0)
    # (90, 90) deg: eta_alpha_ax vanishes; eta_alpha_ay is near its largest value.
    g = np.radians(np.arange(0.0, 360.0, 3.0))
    t1, t2 = np.meshgrid(g, g, indexing='ij')
    ax_, ay_, _, _ = sensitivities(system, t1, t2, 100, 100, 'alpha')
    at90 = sensitivities(system, math.pi / 2, math.pi / 2, 100, 100, 'alpha')
    assert abs(at90[0]) < 1e-12
    assert abs(at90[1]) > 0.98 * np.abs(ay_).max()


def test_radial_ratio_is_the_inverse_slope_of_the_hit_radius(system):
    deltas = np.array([0.4, 1.2, 2.0, 2.8])
    _, r, radial, tangential = speed_ratios(system, 1.0, deltas)
    h = 1e-6
    for delta, ratio in zip(deltas, radial):
        plus = trace(system.prisms, 0.5 * (delta + h), -0.5 * (delta + h), 1.0).target_point
        minus = trace(system.prisms, 0.5 * (delta - h), -0.5 * (delta - h), 1.0).target_point
        slope = (math.hypot(*plus[:2]) - math.hypot(*minus[:2])) / (2 * h)
        assert ratio == pytest.approx(1 / abs(slope), rel=1e-6)
    assert tangential == pytest.approx(1 / r)


@pytest.mark.parametrize('distance', [0.5, 1.0, 2.5])
def test_far_field_inner_limit_has_a_closed_form(system, distance):
    """Far field: omega R = v with R = D2 tan(rho), so rho_i = atan(v / (omega D2))."""
    w, v = 50 * RPM_PAPER, 0.2
    region = tracking_region(system, distance, w, v, far_field=True)
    assert region.rho_inner == pytest.approx(math.atan(v / (w * distance)), abs=2e-5)
    assert region.blind_radius == pytest.approx(
        0.0, abs=1e-6
    )  # no exit offset (grid ends 1e-6 short of pi)
    exact = tracking_region(system, distance, w, v)
    assert exact.blind_radius == pytest.approx(4.0245e-3, rel=1e-4)  # the parallel-plate shift


def test_papers_case_example_is_the_far_field_model(system):
    """
    Check that the paper's case example is the far-field model.

    The paper's Sec. 3.2 values: D2 = 500 mm reproduced; its '1000' and '1500' mm values are
    those of 1500 and 2500 mm (see the report).
    """
    w, v = 50 * RPM_PAPER, 0.2
    r500 = tracking_region(system, 0.5, w, v, far_field=True)
    assert math.degrees(r500.rho_outer) == pytest.approx(9.57, abs=0.005)
    assert math.degrees(r500.rho_inner) == pytest.approx(4.371, abs=0.0005)
    r1500 = tracking_region(system, 1.5, w, v, far_field=True)
    assert math.degrees(r1500.rho_outer) == pytest.approx(10.38, abs=0.005)
    assert math.degrees(r1500.rho_inner) == pytest.approx(1.461, abs=0.005)
    r2500 = tracking_region(system, 2.5, w, v, far_field=True)
    assert math.degrees(r2500.rho_outer) == pytest.approx(10.44, abs=0.01)
    assert math.degrees(r2500.rho_inner) == pytest.approx(0.88, abs=0.005)
    # At the stated 1000 mm the model does not give the paper's 1.461 deg.
    r1000 = tracking_region(system, 1.0, w, v, far_field=True)
    assert abs(math.degrees(r1000.rho_inner) - 1.461) > 0.5


@pytest.mark.slow
def test_report_is_written_with_every_figure(system, tmp_path):
    report = write_report(system, tmp_path, progress=lambda m: None)
    text = report.read_text()
    for name in (
        'fig4_sensitivity_f.png',
        'fig5_sensitivity_alpha.png',
        'fig6_sensitivity_maps.png',
        'fig7_exit_offset.png',
        'fig9_spiral.png',
        'fig11_speed_ratios.png',
        'fig12_tracking_region.png',
        'sec32_paper_comparison.csv',
        'fig9_spiral.csv',
    ):
        assert (tmp_path / name).stat().st_size > 1000, name
    assert '| rho_o, D2 = 500 mm [deg] | 9.57 |' in text
    assert 'fewer than nine' in text
