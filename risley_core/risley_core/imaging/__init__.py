"""
Images: rendering the target plane through the prisms and detecting the marker.

Rendering the target plane through the prisms (`render`), over an exposure window whose
stamp convention is `exposure`, detecting the marker in a frame (`detect`), drawing what
the tracker made of a frame (`annotate`, the debug image), the part of the sensor a frame
shows (`window`) and which part to ask the camera for (`acquisition`).  The public names
are imported from here (``from risley_core.imaging import MarkerDetector``).

May import `risley_core.optics`.
"""

from risley_core.imaging.acquisition import (
    AcquisitionPolicy,
    AcquisitionSettings,
    central_window,
)
from risley_core.imaging.annotate import annotate, COLOURS, Marks
from risley_core.imaging.detect import Detection, DetectorSettings, MarkerDetector
from risley_core.imaging.exposure import exposure_window, STAMP_AT, subframe_times
from risley_core.imaging.render import MAX_SUBFRAMES, Renderer, RenderSettings, SUBFRAME_STEP_PX
from risley_core.imaging.window import SensorWindow

__all__ = [
    'RenderSettings',
    'Renderer',
    'SUBFRAME_STEP_PX',
    'MAX_SUBFRAMES',
    'STAMP_AT',
    'exposure_window',
    'subframe_times',
    'Detection',
    'DetectorSettings',
    'MarkerDetector',
    'COLOURS',
    'Marks',
    'annotate',
    'SensorWindow',
    'AcquisitionPolicy',
    'AcquisitionSettings',
    'central_window',
]
