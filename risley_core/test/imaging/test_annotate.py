"""The debug image (risley_core.imaging.annotate): each mark where it belongs, in its colour."""

import numpy as np
import pytest
from risley_core.imaging import annotate, COLOURS, Marks

ROWS, COLS = 480, 640


def has(out, colour, rows, cols) -> bool:
    """Return True if some pixel of out[rows, cols] has exactly `colour`."""
    patch = out[rows, cols].reshape(-1, 3)
    return bool(np.any(np.all(patch == np.array(colour, np.uint8), axis=1)))


def frame(value=40, dtype=np.uint8):
    return np.full((ROWS, COLS), value, dtype)


def test_every_mark_is_drawn_where_it_belongs():
    marks = Marks(centre=(320.0, 240.0), marker=(420.0, 300.0), marker_radius=12.0,
                  window=(410.0, 290.0), window_half_size=50.0, status='ok', error_px=116.6)
    out = annotate(frame(), marks)
    assert out.shape == (ROWS, COLS, 3) and out.dtype == np.uint8
    # Cross-hair arms 20 px either side of the centre, nothing of it 30 px off.
    assert has(out, COLOURS['centre'], slice(239, 242), slice(336, 341))
    assert has(out, COLOURS['centre'], slice(256, 261), slice(319, 322))
    assert not has(out, COLOURS['centre'], slice(0, ROWS), slice(345, COLS))
    # The marker: circle of radius 12 around (420, 300), its centroid filled.
    assert has(out, COLOURS['marker'], slice(299, 302), slice(431, 434))
    assert has(out, COLOURS['marker'], slice(287, 290), slice(419, 422))
    assert tuple(out[300, 420]) == COLOURS['marker']
    assert not has(out, COLOURS['marker'], slice(0, ROWS), slice(0, 400))
    # The search window: a 100 px square around (410, 290); its corner and its edges.
    assert has(out, COLOURS['window'], slice(239, 242), slice(359, 362))
    assert has(out, COLOURS['window'], slice(290, 292), slice(459, 462))
    assert tuple(out[290, 410]) != COLOURS['window']  # an outline, not a filled box
    # The error line from the centre to the marker, through its midpoint (370, 270).
    assert has(out, COLOURS['error'], slice(268, 273), slice(368, 373))
    # The status text at the top left, white on black.
    assert has(out, COLOURS['text'], slice(0, 30), slice(0, 200))
    assert has(out, (0, 0, 0), slice(0, 30), slice(0, 200))
    # Elsewhere the frame itself, grey.
    assert tuple(out[450, 50]) == (40, 40, 40)


def test_no_marker_means_no_circle_and_no_error_line():
    out = annotate(frame(), Marks(centre=(320.0, 240.0), status='lost'))
    assert not has(out, COLOURS['marker'], slice(0, ROWS), slice(0, COLS))
    assert not has(out, COLOURS['error'], slice(0, ROWS), slice(0, COLS))
    assert not has(out, COLOURS['window'], slice(0, ROWS), slice(0, COLS))
    assert has(out, COLOURS['centre'], slice(238, 243), slice(300, 341))


def test_the_status_text_changes_with_the_status():
    base = Marks(centre=(320.0, 240.0))
    a = annotate(frame(), Marks(**{**base.__dict__, 'status': 'ok', 'error_px': 1.0}))
    b = annotate(frame(), Marks(**{**base.__dict__, 'status': 'blind_zone', 'error_px': 1.0}))
    assert not np.array_equal(a[:40], b[:40])
    assert np.array_equal(a[40:], b[40:])


def test_the_input_is_not_modified():
    f = (np.arange(ROWS * COLS) % 251).astype(np.uint8).reshape(ROWS, COLS)
    before = f.copy()
    out = annotate(f, Marks(centre=(320.0, 240.0), marker=(100.0, 100.0),
                            window=(100.0, 100.0)))
    assert np.array_equal(f, before)
    assert not np.shares_memory(out, f)


def test_mono16_is_scaled_to_its_brightest_pixel():
    f = frame(1000, np.uint16)
    f[400, 600] = 4000  # a 12-bit camera's peak
    out = annotate(f, Marks(centre=(320.0, 240.0)))
    assert out.dtype == np.uint8
    assert tuple(out[400, 600]) == (255, 255, 255)
    assert tuple(out[450, 50]) == (63, 63, 63)  # 1000 * 255 / 4000


def test_marks_off_the_frame_are_clipped_not_an_error():
    out = annotate(frame(), Marks(centre=(320.0, 240.0), marker=(1e12, -1e12),
                                  window=(-5e9, 3e9)))
    assert has(out, COLOURS['error'], slice(0, 240), slice(320, COLS))


@pytest.mark.parametrize(
    ('image', 'message'),
    [
        (np.zeros((4, 4, 3), np.uint8), r'2-D \(mono\).*\(4, 4, 3\)'),
        (np.zeros((0, 5), np.uint8), r'non-empty'),
        (np.zeros((4, 4), np.float32), r'uint8 \(mono8\) or uint16 \(mono16\), got float32'),
        ([[0, 1], [2, 3]], r'numpy array, got list'),
    ],
)
def test_a_bad_frame_raises_naming_what_is_wrong(image, message):
    with pytest.raises(ValueError, match=message):
        annotate(image, Marks(centre=(1.0, 1.0)))


def test_a_non_finite_mark_raises_naming_it():
    with pytest.raises(ValueError, match=r'marker must be finite pixel coordinates'):
        annotate(frame(), Marks(centre=(320.0, 240.0), marker=(float('nan'), 3.0)))
    with pytest.raises(ValueError, match=r'centre must be finite'):
        annotate(frame(), Marks(centre=(float('inf'), 240.0)))
