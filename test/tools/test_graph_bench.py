"""`risley bench --graph`: its arithmetic, and one case through the graph (no timing judged)."""

import json
import subprocess

import numpy as np
import pytest
from risley_tools.graph_bench import (
    central_roi,
    joint_state_figures,
    processed_gap_max,
    repeats,
    table,
)
from suite import CONFIG


def test_the_central_roi_is_centred_and_clipped_to_the_sensor():
    assert central_roi(256, 1360, 1024) == [552, 384, 256, 256]
    assert central_roi(2000, 1360, 1024) == [0, 0, 1360, 1024]
    x, y, w, h = central_roi(255, 1360, 1024)
    assert (x + w / 2, y + h / 2) == pytest.approx((680, 512), abs=0.5)


def test_joint_state_figures_count_inside_the_window_and_find_the_longest_gap():
    stamps = np.concatenate([np.arange(0.0, 1.0, 0.005), np.arange(1.3, 2.0, 0.005)])
    figures = joint_state_figures(stamps, 0.5, 1.8)
    inside = stamps[(stamps >= 0.5) & (stamps <= 1.8)]
    assert figures['joint_states_per_s'] == pytest.approx((len(inside) - 1) / (1.8 - 0.5),
                                                          rel=0.01)
    assert figures['joint_state_gap_max_s'] == pytest.approx(0.305, abs=1e-9)
    assert joint_state_figures(stamps, 5.0, 6.0)['joint_states_per_s'] == 0.0


def test_the_longest_gap_between_processed_frames_is_found_inside_the_window():
    stamps = [0.0, 0.1, 0.105, 0.4, 0.41, 0.9]
    assert processed_gap_max(stamps, 0.05, 0.5) == pytest.approx(0.295)
    assert processed_gap_max(stamps, 0.0, 1.0) == pytest.approx(0.49)
    assert np.isnan(processed_gap_max(stamps, 0.95, 2.0))


def test_repeats_give_each_cases_median_and_range():
    def row(rate, processed, rmse):
        return {'graph': 'sim', 'rate_hz': rate, 'window': '256', 'load': 0,
                'processed_fraction': processed, 'latency_p50_s': 0.01,
                'latency_p95_s': 0.02, 'pointing_rmse_px': rmse, 'processed_gap_max_s': 0.05}

    rows = [row(200, 0.8, 0.3), row(200, 0.9, 1.1), row(200, 0.85, 0.2), row(30, 1.0, 0.4)]
    lines = repeats(rows).splitlines()
    assert len(lines) == 3
    assert ' 3 ' in lines[1] and '85.0 [80.0-90.0]' in lines[1]
    assert '0.300 [0.200-1.100]' in lines[1]
    assert ' 1 ' in lines[2] and '100.0 [100.0-100.0]' in lines[2]


def test_bad_options_name_what_is_allowed():
    for option, value, allowed in (('--rates', '0', '[1, 1000] Hz'),
                                   ('--repeat', '0', '[1, 100] runs'),
                                   ('--windows', '8', '[16, 100000] px'),
                                   ('--loads', '-1', '[0, 64] busy processes')):
        p = subprocess.run(['risley', 'bench', '--graph', option, value], capture_output=True,
                           text=True, timeout=60)
        assert p.returncode == 2 and allowed in p.stderr, (option, p.stderr)


@pytest.mark.graph
def test_one_case_through_the_graph_is_scored_from_its_bag(tmp_path):
    """60 Hz through a 256 px ROI: frames at the rate, scored from the bag (no timing judged)."""
    out = tmp_path / 'bench'
    p = subprocess.run(
        ['risley', 'bench', '--config', str(CONFIG), '--graph', '--rates', '60', '--windows',
         '256', '--loads', '0', '--output', str(out)],
        capture_output=True, text=True, timeout=180,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    (row,) = json.loads((out / 'summary.json').read_text())
    assert (row['graph'], row['rate_hz'], row['window'], row['load']) == ('sim', 60, '256', 0)
    # scored from the bag: the sim's truth of every frame, the tracker's observations; the
    # run lasts 9.5 s (measured: 59.7 frames/s, 98 % processed, 0.33 px)
    assert row['frames_produced'] > 400 and 40 < row['frames_per_s'] < 61, row
    assert row['processed_fraction'] > 0.5 and row['frames_processed'] <= row['frames_produced']
    assert row['joint_states_per_s'] > 100 and row['pointing_rmse_px'] < 2.0, row
    assert row['processed_gap_max_s'] >= 1 / 60 - 1e-3 and 0.0 <= row['steal_fraction'] < 1.0
    assert table([row]).splitlines()[-1] in p.stdout
