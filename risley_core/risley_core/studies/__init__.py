"""
The paper's analyses as computations, the scoring of its experiments, and a bench's budget.

One module per study, their public names re-exported here (import them from
`risley_core.studies`):

* `sensitivity`: derivatives of the inverse trace with respect to f and alpha (Sec. 2.3,
  Fig. 4-6);
* `exit_point`: the exit-point offset d_m (Sec. 3.1, Fig. 7);
* `regions`: speed ratios and tracking regions (Sec. 3.2, Fig. 11, 12) and the paper's numbers
  beside ours;
* `bounds`: the lower bound of the pointing error a causal tracker can reach;
* `scoring`: the figures of merit of the experiments (Sec. 4: RMSE after one adjustment, RMSE
  while the target moves);
* `error_sets`: the error sets of a bench the experiments and `risley calibrate --sim` inject
  (`REALISTIC_ERRORS`, `BENCH_ERRORS`);
* `budget`: the error budget of a bench, Monte Carlo over tolerances through the static test,
  before and after calibration;
* `shares`: the shares of one bench's errors, static and dynamic tests through the in-process
  loop.

The labels of one study's rows and tests stay in its module (`shares.TESTS`, `shares.LOOP`,
`shares.TOTAL`; `sensitivity.COMPLEX_STEP`).  The report with the paper's figures is
`risley_core.apps.analysis`, the figures of the experiments `risley_tools.figures`.

May import `risley_core.optics`, `.control`, `.config`, `.calibration` and `.simulation`.
"""

from risley_core.studies.bounds import (
    causal_corner_bound,
    ideal_angles,
    LowerBound,
    pointing_lower_bound,
)
from risley_core.studies.budget import (
    Budget,
    BudgetError,
    calibrated_model,
    CALIBRATION_TARGETS,
    check_tolerances,
    Drive,
    load_tolerances,
    NOISE,
    run_budget,
    SourceResult,
    SOURCES,
    static_pointing_errors,
    tracker_model,
)
from risley_core.studies.error_sets import (
    BENCH_ERRORS,
    error_set,
    error_set_label,
    ERROR_SETS,
    REALISTIC_ERRORS,
)
from risley_core.studies.exit_point import (
    exit_offset_curve,
    exit_offset_extremes,
    exit_offset_map,
    with_prisms,
)
from risley_core.studies.regions import (
    paper_comparison,
    radius_at_pitch,
    Region,
    RPM_PAPER,
    speed_ratios,
    tracking_region,
)
from risley_core.studies.scoring import (
    dynamic_errors,
    frame_counts,
    frame_rows,
    interpolate_angles,
    least_squares_circle,
    path_start_time,
    rmse,
    Row,
    spread,
    static_point_errors,
    static_point_pointing,
)
from risley_core.studies.sensitivity import sensitivities
from risley_core.studies.shares import run_shares, Shares, SourceRuns, sources_of

__all__ = [
    # sensitivity, exit_point, regions
    'sensitivities',
    'with_prisms',
    'exit_offset_curve',
    'exit_offset_map',
    'exit_offset_extremes',
    'RPM_PAPER',
    'Region',
    'speed_ratios',
    'tracking_region',
    'radius_at_pitch',
    'paper_comparison',
    # bounds
    'LowerBound',
    'causal_corner_bound',
    'ideal_angles',
    'pointing_lower_bound',
    # scoring
    'Row',
    'frame_rows',
    'interpolate_angles',
    'frame_counts',
    'spread',
    'rmse',
    'static_point_errors',
    'static_point_pointing',
    'dynamic_errors',
    'least_squares_circle',
    'path_start_time',
    # error_sets
    'REALISTIC_ERRORS',
    'BENCH_ERRORS',
    'ERROR_SETS',
    'error_set',
    'error_set_label',
    # budget
    'SOURCES',
    'NOISE',
    'CALIBRATION_TARGETS',
    'BudgetError',
    'SourceResult',
    'Budget',
    'Drive',
    'load_tolerances',
    'check_tolerances',
    'static_pointing_errors',
    'tracker_model',
    'calibrated_model',
    'run_budget',
    # shares
    'SourceRuns',
    'Shares',
    'sources_of',
    'run_shares',
]
