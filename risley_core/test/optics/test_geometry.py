"""Geometry and configuration: the paper's values, and bad values rejected by name."""

from dataclasses import replace
import math

from paper import CONFIG
import pytest
from risley_core.config import ConfigError, load_parameters, system_from_parameters
from risley_core.optics import Camera, GeometryError, PrismPair, System
import yaml


def test_config_holds_the_papers_system(system):
    p, c = system.prisms, system.camera
    assert p.refractive_index == 1.517
    assert math.degrees(p.wedge_angle) == pytest.approx(10.0)
    assert (p.thin_end_thickness, p.clear_aperture, p.plane_separation) == (0.005, 0.080, 0.067)
    assert (c.focal_length, c.sensor_to_prism, system.target_distance) == (0.016, 0.060, 1.0)


def test_camera_field_angle_is_the_papers_23_32_deg(system):
    assert math.degrees(system.camera.field_angle_vertical) == pytest.approx(23.32, abs=0.005)


PAIR = {
    'refractive_index': 1.517,
    'wedge_angle': math.radians(10),
    'thin_end_thickness': 0.005,
    'clear_aperture': 0.08,
    'plane_separation': 0.067,
}


@pytest.mark.parametrize(
    'key, value, words',
    [
        ('refractive_index', 1.0, '> 1'),
        ('refractive_index', float('nan'), 'finite'),
        ('wedge_angle', 0.0, 'in (0,'),
        ('wedge_angle', math.radians(41.0), 'totally internally reflected'),
        ('thin_end_thickness', -0.001, '> 0 m'),
        ('clear_aperture', 0.0, '> 0 m'),
        ('plane_separation', 0.03, 'overlap'),
    ],
)
def test_bad_prism_value_names_parameter_and_range(key, value, words):
    with pytest.raises(GeometryError) as err:
        PrismPair(**{**PAIR, key: value})
    assert f'prism.{key}' in str(err.value)
    assert words in str(err.value)


def test_wedge_limit_is_below_single_surface_tir():
    # 40.78 deg passes, just above fails; the bound is the aligned pair's surface 4.
    wide = {**PAIR, 'clear_aperture': 0.02, 'plane_separation': 0.1}
    PrismPair(**{**wide, 'wedge_angle': math.radians(40.7)})
    with pytest.raises(GeometryError, match=r'in \(0, 40\.78'):
        PrismPair(**{**wide, 'wedge_angle': math.radians(40.9)})


CAM = {
    'focal_length': 0.016,
    'pixel_size': 6.45e-6,
    'width': 1360,
    'height': 1024,
    'principal_point': (679.5, 511.5),
    'sensor_to_prism': 0.06,
}


@pytest.mark.parametrize(
    'key, value, name',
    [
        ('focal_length', 0.0, 'camera.focal_length'),
        ('pixel_size', -1e-6, 'camera.pixel_size'),
        ('width', 0, 'camera.width'),
        ('height', 10.5, 'camera.height'),
        ('principal_point', (2000.0, 10.0), 'camera.principal_point[0]'),
        ('principal_point', (10.0, -3.0), 'camera.principal_point[1]'),
        ('sensor_to_prism', 0.01, 'camera.sensor_to_prism'),
    ],
)
def test_bad_camera_value_names_parameter(key, value, name):
    with pytest.raises(GeometryError, match=name.replace('[', r'\[').replace(']', r'\]')):
        Camera(**{**CAM, key: value})


def test_bad_target_distance_is_rejected(system):
    with pytest.raises(GeometryError, match='target.distance'):
        replace(system, target_distance=0.0)


def test_system_plane_z(system):
    assert isinstance(system, System)
    assert system.target_plane_z == pytest.approx(1.067)


def test_config_missing_key_is_named(tmp_path):
    doc = yaml.safe_load(CONFIG.read_text())
    del doc['/**/*']['ros__parameters']['prism']['plane_separation']
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="'prism.plane_separation' is missing"):
        system_from_parameters(load_parameters(path))


def test_config_wrong_type_and_bad_value_are_named(tmp_path):
    doc = yaml.safe_load(CONFIG.read_text())
    doc['/**/*']['ros__parameters']['camera']['width'] = 'wide'
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="'camera.width'"):
        system_from_parameters(load_parameters(path))
    doc['/**/*']['ros__parameters']['camera']['width'] = 1360
    doc['/**/*']['ros__parameters']['prism']['refractive_index'] = 0.9
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=r'prism.refractive_index = 0.9 .* > 1'):
        system_from_parameters(load_parameters(path))


def test_config_not_a_parameter_file(tmp_path):
    path = tmp_path / 'x.yaml'
    path.write_text('just: [a, list\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_parameters(path)
    path.write_text('other: {}\n')
    with pytest.raises(ConfigError, match="no '/\\*\\*' or '/\\*\\*/\\*' section"):
        load_parameters(path)
    with pytest.raises(ConfigError, match='cannot read'):
        load_parameters(tmp_path / 'missing.yaml')


def test_node_section_overrides_wildcard(tmp_path):
    doc = yaml.safe_load(CONFIG.read_text())
    doc['tracker'] = {'ros__parameters': {'target': {'distance': 2.5}}}
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(doc))
    assert load_parameters(path)['target.distance'] == 1.0
    assert load_parameters(path, 'tracker')['target.distance'] == 2.5


def test_written_overlay_reads_back_as_the_same_parameters(tmp_path):
    from risley_core.config import write_parameters

    params = {
        'target.mode': 'static',
        'target.waypoints': [0.1, 0.2],
        'errors.focal_length': 4.8e-5,
        'sim.start_delay': 2.0,
    }
    path = write_parameters(tmp_path / 'overlay.yaml', params)
    assert load_parameters(path) == params
