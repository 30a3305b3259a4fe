"""
The paper's analyses as computations (Sec. 2.3, 3.1, 3.2) and the scoring of its experiments.

`sensitivity`: derivatives of the inverse trace with respect to f and alpha (Sec. 2.3, Fig. 4-6);
`exit_point`: the exit-point offset d_m (Sec. 3.1, Fig. 7); `regions`: speed ratios and tracking
regions (Sec. 3.2, Fig. 11, 12) and the paper's numbers beside ours; `scoring`: the figures of
merit of the experiments (Sec. 4: RMSE after one adjustment, RMSE while the target moves).

Imports only the optics; the report with its figures is `risley_core.apps.analysis`, the
figures of the experiments `risley_tools.figures`.
"""
