"""Camera calibration files (risley_core.calibration.camera_file): ROS ost.yaml and OpenCV YAML."""

from dataclasses import replace

import numpy as np
import pytest
from risley_core.calibration.camera_file import (
    ASPECT_TOLERANCE,
    CameraFileError,
    load_camera_file,
    read_camera_file,
    ros_camera_file_text,
    write_ros_camera_file,
)

PLUMB = (-0.12, 0.05, 4e-4, -3e-4, 0.01)
RATIONAL = (-0.12, 0.05, 4e-4, -3e-4, 0.01, 0.02, -0.01, 0.005)

ROS_TEXT = """\
image_width: 1360
image_height: 1024
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [2480.1, 0.0, 681.4, 0.0, 2481.3, 509.9, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.12, 0.05, 0.0004, -0.0003, 0.01]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [2480.1, 0.0, 681.4, 0.0, 0.0, 2481.3, 509.9, 0.0, 0.0, 0.0, 1.0, 0.0]
"""

OPENCV_TEXT = """\
%YAML:1.0
---
image_width: 1360
image_height: 1024
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 2.4806e+03, 0., 6.8e+02, 0., 2.4806e+03, 5.1e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -1.2e-01, 5.0e-02, 4.0e-04, -3.0e-04, 1.0e-02 ]
"""


def test_reads_a_ros_camera_calibration_file(tmp_path, system):
    path = tmp_path / 'ost.yaml'
    path.write_text(ROS_TEXT)
    c = load_camera_file(path)
    assert (c.fx, c.fy, c.cx, c.cy) == (2480.1, 2481.3, 681.4, 509.9)
    assert c.distortion_model == 'plumb_bob' and c.distortion == PLUMB
    assert (c.width, c.height, c.camera_name) == (1360, 1024, 'narrow_stereo')
    assert c.file_format == 'ros'
    # Square pixels: the mean focal length in pixels, times the configured pixel size.
    cam = c.camera(system.camera)
    assert cam.focal_length == pytest.approx(2480.7 * system.camera.pixel_size, rel=1e-12)
    assert cam.pixel_size == system.camera.pixel_size
    assert cam.principal_point == (681.4, 509.9) and cam.distortion == PLUMB
    assert cam.sensor_to_prism == system.camera.sensor_to_prism
    assert c.aspect_error == pytest.approx(-1.2 / 2480.7)


def test_reads_the_opencv_file_format(system):
    c = read_camera_file(OPENCV_TEXT, 'calib.yml')
    assert c.file_format == 'opencv' and c.distortion_model == 'plumb_bob'
    assert c.distortion == pytest.approx(PLUMB) and (c.fx, c.cx, c.cy) == (2480.6, 680.0, 510.0)
    four = OPENCV_TEXT.replace('rows: 5', 'rows: 4').replace(', 1.0e-02 ]', ' ]')
    assert read_camera_file(four).distortion == pytest.approx(PLUMB[:4] + (0.0,))


@pytest.mark.parametrize('d, model', [(PLUMB, 'plumb_bob'), (RATIONAL, 'rational_polynomial')])
def test_a_file_written_from_a_camera_reads_back_equal(tmp_path, system, d, model):
    cam = replace(system.camera, principal_point=(681.25, 509.75), focal_length=0.01603,
                  distortion_model=model, distortion=d)
    path = write_ros_camera_file(cam, tmp_path / 'cam' / 'ost.yaml')
    back = load_camera_file(path)
    assert back.camera(system.camera) == cam
    assert back.fx == back.fy == pytest.approx(cam.fx, rel=1e-15)


@pytest.mark.parametrize('d', [PLUMB, RATIONAL])
def test_opencv_filestorage_writes_a_file_that_reads_back_equal(tmp_path, system, d):
    """Check against an independent writer, OpenCV's own cv::FileStorage."""
    cv2 = pytest.importorskip('cv2')
    cam = replace(system.camera, principal_point=(678.5, 512.0), focal_length=0.0161,
                  distortion_model='plumb_bob' if len(d) == 5 else 'rational_polynomial',
                  distortion=d)
    k = np.array([[cam.fx, 0.0, 678.5], [0.0, cam.fx, 512.0], [0.0, 0.0, 1.0]])
    path = tmp_path / 'opencv.yml'
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write('image_width', cam.width)
    fs.write('image_height', cam.height)
    fs.write('camera_matrix', k)
    fs.write('distortion_coefficients', np.array(d, float).reshape(-1, 1))
    fs.release()
    assert path.read_text().startswith(('%YAML:1.0', '%YAML 1.2'))  # OpenCV 4, 5
    back = load_camera_file(path)
    assert back.file_format == 'opencv'
    assert back.camera(system.camera) == cam
    # And the ROS file this project writes of the same camera reads back the same.
    ros = tmp_path / 'ost.yaml'
    ros.write_text(ros_camera_file_text(cam))
    assert load_camera_file(ros).camera(system.camera) == cam


def _ros(**change):
    import yaml

    doc = yaml.safe_load(ROS_TEXT)
    for key, value in change.items():
        if value is None:
            del doc[key]
        else:
            doc[key] = value
    return yaml.safe_dump(doc)


@pytest.mark.parametrize(
    'text, words',
    [
        (_ros(camera_matrix=None), ["no 'camera_matrix'"]),
        (_ros(image_width=None), ["no 'image_width'"]),
        (_ros(camera_matrix={'rows': 2, 'cols': 3, 'data': [1, 0, 2, 0, 1, 3]}),
         ["'camera_matrix' is 2 x 3", '3 x 3']),
        (_ros(camera_matrix={'rows': 3, 'cols': 3, 'data': [1, 0, 2]}),
         ["'camera_matrix' data", '9 numbers', 'found 3']),
        (_ros(distortion_coefficients={'rows': 1, 'cols': 8, 'data': list(RATIONAL)}),
         ['8 numbers', "'plumb_bob' takes 5"]),
        (_ros(distortion_model='equidistant'), ["'equidistant'", 'plumb_bob']),
        (_ros(camera_matrix={'rows': 3, 'cols': 3,
                             'data': [2480.0, 0, 680, 0, 2500.0, 510, 0, 0, 1]}),
         ['f_x = 2480', 'f_y = 2500', 'square pixels', f'{100 * ASPECT_TOLERANCE:g} %']),
        (_ros(camera_matrix={'rows': 3, 'cols': 3,
                             'data': [2480.0, 3.0, 680, 0, 2480.0, 510, 0, 0, 1]}),
         ['skew 3']),
        (_ros(projection_matrix={'rows': 3, 'cols': 3, 'data': [0] * 9}),
         ["'projection_matrix' is 3 x 3", '3 x 4']),
        (_ros(image_height=-4), ["'image_height' = -4"]),
        ('camera_matrix: [1, 2\n', ['not YAML']),
        ('- a list\n', ['must be a mapping']),
        (OPENCV_TEXT.replace('rows: 5', 'rows: 6').replace(', 1.0e-02 ]', ', 1.0e-02, 0.1 ]'),
         ['is 6 x 1']),
    ],
)
def test_a_hostile_file_is_refused_saying_what_is_wrong(text, words):
    with pytest.raises(CameraFileError) as err:
        read_camera_file(text, 'bad.yaml')
    message = str(err.value)
    assert message.startswith('bad.yaml: ')
    for w in words:
        assert w in message, message


def test_a_size_or_a_principal_point_the_camera_refuses_is_named(tmp_path, system):
    half = read_camera_file(ROS_TEXT.replace('1360', '680'), 'half.yaml')
    with pytest.raises(CameraFileError, match='680 x 1024 px does not match .* 1360 x 1024'):
        half.camera(system.camera)
    off = read_camera_file(ROS_TEXT.replace('681.4', '1500.0'), 'off.yaml')
    with pytest.raises(CameraFileError, match=r'off.yaml: camera.principal_point\[0\]'):
        off.camera(system.camera)
    with pytest.raises(CameraFileError, match='cannot read camera file'):
        load_camera_file(tmp_path / 'missing.yaml')
