"""
`risley soak`: its arithmetic, and a one-minute soak of the sim-motor graph with joiners.

The minute is the suite's short version of the benchmark (docs/results.md has the long ones);
its bounds are a working graph's, with margins over what was measured written beside them.
"""

import json
import subprocess

import numpy as np
import pytest
from risley_tools.soak import gap_figures, processed_fraction, row_text, soak
from suite import CONFIG, record_figure


def test_gaps_run_across_the_minutes_and_rates_count_intervals():
    stamps = np.arange(10.0, 11.0, 0.005)
    rate, gap = gap_figures(stamps, None)
    assert rate == pytest.approx(200.0, rel=1e-6) and gap == pytest.approx(0.005, abs=1e-9)
    # the previous minute's last stamp 0.3 s before: that gap is this minute's
    rate, gap = gap_figures(stamps, 9.7)
    assert gap == pytest.approx(0.3, abs=1e-9)
    assert gap_figures(np.array([]), None)[0] == 0.0


def test_processed_counts_the_frames_whose_stamp_has_an_observation():
    frames = np.array([1.0, 1.1, 1.2, 1.3])
    observed = {round(t * 1e9) for t in (1.0, 1.2, 1.3, 5.0)}
    assert processed_fraction(frames, observed) == pytest.approx(0.75)
    assert np.isnan(processed_fraction(np.array([]), observed))


def test_a_row_prints_every_figure():
    row = {'minute': 3, 'joint_states_per_s': 199.6, 'joint_state_gap_max_s': 0.0123,
           'frames': 1800, 'frames_scored': 1790, 'processed_fraction': 0.9994,
           'command_timeout_stops': 0, 'warn_lines': 1, 'error_lines': 0,
           'rss_mb': {'sim_node': 140.2, 'gone': None}, 'joiners': {'echo': 0.12, 'record': None}}
    text = row_text(row)
    for part in ('3', '199.6', '12.3', '1800', '99.94%', '1/0', 'sim_node 140', 'echo 0.12s',
                 'record -'):
        assert part in text, (part, text)
    assert 'paused' not in text
    assert 'the soak itself paused 8.73 s' in row_text({**row, 'soak_paused_s': 8.729})


def test_bad_options_name_what_is_allowed():
    p = subprocess.run(['risley', 'soak', '--minutes', '0'], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and '[0.05, 1440] min' in p.stderr, p.stderr


@pytest.mark.graph
def test_a_minute_of_the_sim_motor_graph_with_joiners(tmp_path):
    """
    A minute of the serial path with a recorder and an echo joining: nothing stops or stalls.

    Measured in 3 runs of this test on a 2-core VM (2026-12-21): 1707-1800 of 1800 frames, 99.0-
    99.9 % processed, no stop, joint states 183-199 /s, longest gap 35-39 ms, first message of
    the echo 0.26-0.78 s and of the recorder 0.94-1.18 s after their nodes were created (the
    graph's 5 processes keep both cores busy).  The bounds: a working graph's, about twice
    those (the issue's 0.5 s for joiners is not met here: docs/results.md).
    """
    rows = soak(CONFIG, tmp_path, 1.0, 'sim-motor', joiners=True, camera_rate=30.0,
                report=lambda line: None)
    assert len(rows) == 1
    row = rows[0]
    record_figure('soak_sim_motor_1min', **{k: v for k, v in row.items()
                                            if k not in ('rss_mb', 'joiner_participants_s')})
    assert row['frames'] >= 0.9 * 60 * 30, row
    assert row['processed_fraction'] >= 0.98, row
    # A machine that paused the soak's own process as long (a VM snapshot: the kernel logs
    # "virtual machine fork"; one paused every process for 8.7 s in a 30-minute soak) stops
    # the stages rightly: that minute's stop and gap are the machine's.
    paused = row['soak_paused_s'] >= 0.25
    assert row['command_timeout_stops'] == 0 or paused, row
    assert row['joint_state_gap_max_s'] < 0.1 or paused, row
    assert row['error_lines'] == 0, row
    assert set(row['joiners']) == {'echo', 'record'}, row
    assert all(v is not None and v < 2.5 for v in row['joiners'].values()), row
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary[0]['minute'] == 1
