"""
What one bench's errors cost, each on its own: the shares of an error set, measured in process.

`budget.run_budget` draws benches from tolerances and runs the static test only.  This takes
one bench, an error set such as the experiments' `BENCH_ERRORS`, and splits the pointing
error of the experiment's runs into each source's part, by running every test with that
source alone (the detection noise always in) and with all of them together:

* ``static``: the paper's static test, one adjustment per point (`budget.static_pointing_errors`:
  exact projection, detection noise, the drive trains);
* ``50mm``, ``200mm``: the experiment's dynamic paths (Q1..Q4, trapezoidal moves at 0.5 m/s^2)
  through the in-process loop (`simulation.loop.simulate`: each frame rendered from the true
  bench with its pose, lens and exposure blur, the marker detected, the tracker with the
  given law, the stages through their drive trains), every frame of the path scored.

Each test runs before calibration (the nominal model, or with `known_intrinsics` the nominal
with a camera file's f and principal point) and after one (`budget.calibrated_model`, as
`risley calibrate --sim` makes it, on that bench).  The mean square pointing error [px^2] of
the all-together run is split as

    loop (a perfect bench, no noise: latency, prediction, the servo's lag)
    + noise (a perfect bench with the detection noise, minus the loop's)
    + each source (alone with the noise, minus the perfect bench with the noise)
    + interaction (what the sum leaves of the total: sources acting together).

Each seed's runs draw the same detection noise (common random numbers), so a difference is
the source's, not the draws'; the shares are of the means over the seeds.  A part can come
out slightly negative: that source is below what the seeds resolve.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import numpy as np
from risley_core.calibration import orientations
from risley_core.control.drive import (
    backlash_from_parameters,
    encoder_offsets_from_parameters,
    encoders_from_parameters,
)
from risley_core.control.targets import paper_dynamic_path, TargetPath
from risley_core.control.tracking import TrackerSettings
from risley_core.optics.geometry import perturbed_from_parameters, System
from risley_core.optics.solve import Solver
from risley_core.simulation.loop import LoopSettings, simulate
from risley_core.studies.budget import (
    calibrated_model,
    CALIBRATION_TARGETS,
    Drive,
    NOISE,
    static_pointing_errors,
    tracker_model,
)

__all__ = [
    'TESTS', 'GRAPH_LATENCY', 'LOOP', 'NOISE', 'TOTAL', 'SourceRuns', 'Shares', 'sources_of',
    'run_shares',
]

TESTS = ('static', '50mm', '200mm')
SPEEDS = {'50mm': 0.05, '200mm': 0.2}
LOOP, TOTAL = 'loop', 'total'  # and NOISE: the budget's name of the detection noise
# [s] exposure -> command at the motors in the node graph: the experiments' exposure ->
# observation p50 of 12-16 ms (docs/results.md#the-experiments-through-the-node-graph) and
# about 1 ms for the command to the stages.
GRAPH_LATENCY = 0.015
# Keys that go with another source: drawn, injected and removed together.
COMPANIONS = {'errors.encoder_periodic_deg': ('errors.encoder_periodic_phase_deg',)}


@dataclass
class SourceRuns:
    """
    The runs of one source (or the loop, the noise, all together), before and after.

    Their mean square pointing error [px^2] per test and seed.
    """

    name: str
    errors: dict
    before: dict[str, list[float]] = field(default_factory=dict)
    after: dict[str, list[float]] = field(default_factory=dict)

    def mean_square(self, test: str, calibrated: bool) -> float:
        """Mean over the seeds of the mean square [px^2] (nan if not run)."""
        values = (self.after if calibrated else self.before).get(test, [])
        return float(np.mean(values)) if values else math.nan

    def rms(self, test: str, calibrated: bool) -> float:
        """Root of `mean_square` [px]."""
        return math.sqrt(self.mean_square(test, calibrated))


@dataclass
class Shares:
    """The runs of one error set: the loop, the noise, each source, and all together."""

    rows: list[SourceRuns]
    tests: tuple[str, ...]
    seeds: int
    known_intrinsics: bool
    calibrated: bool  # the runs after calibration were made too

    def row(self, name: str) -> SourceRuns:
        """Return the run called `name`."""
        return next(r for r in self.rows if r.name == name)

    def _parts_by_seed(self, test: str, calibrated: bool) -> dict[str, np.ndarray]:
        # A run without noise is the same in every seed: it ran once, and counts for each.
        def ms(row: SourceRuns) -> np.ndarray:
            values = np.array((row.after if calibrated else row.before).get(test, [math.nan]))
            return values if len(values) == self.seeds else np.full(self.seeds, values[0])

        runs = {r.name: ms(r) for r in self.rows}
        floor = runs.get(NOISE, runs[LOOP])
        out = {LOOP: runs[LOOP]}
        if NOISE in runs:
            out[NOISE] = runs[NOISE] - runs[LOOP]
        for r in self.rows:
            if r.name not in (LOOP, NOISE, TOTAL):
                out[r.name] = runs[r.name] - floor
        out['interaction'] = runs[TOTAL] - sum(out.values())
        return out

    def parts(self, test: str, calibrated: bool) -> dict[str, float]:
        """
        Return each part of the total's mean square [px^2] (module doc), and the interaction.

        Keys: `LOOP`, `NOISE` (if the set has detection noise), every source, 'interaction'.
        """
        return {k: float(np.mean(v)) for k, v in self._parts_by_seed(test, calibrated).items()}

    def part_errors(self, test: str, calibrated: bool) -> dict[str, float]:
        """Return the standard error of each part over the seeds [px^2] (nan for one seed)."""
        n = self.seeds
        return {
            k: (float(np.std(v, ddof=1) / math.sqrt(n)) if n > 1 else math.nan)
            for k, v in self._parts_by_seed(test, calibrated).items()
        }

    def shares(self, test: str, calibrated: bool) -> dict[str, float]:
        """Return `parts` as fractions of the total's mean square."""
        whole = self.row(TOTAL).mean_square(test, calibrated)
        parts = self.parts(test, calibrated)
        return {k: (v / whole if whole > 0 else 0.0) for k, v in parts.items()}


def sources_of(errors: dict) -> list[tuple[str, dict]]:
    """
    Return the error set as (source, its keys and values), one source per error.

    The detection noise is no source (it is in every run); a key's companions (the periodic
    error's phase) go with it; a zero source is left out.
    """
    out = []
    for key, value in errors.items():
        if key == NOISE or any(key in c for c in COMPANIONS.values()):
            continue
        if not any(v != 0 for v in np.atleast_1d(value)):
            continue
        subset = {key: value}
        subset.update({c: errors[c] for c in COMPANIONS.get(key, ()) if c in errors})
        out.append((key, subset))
    return out


def _loop_settings(errors: dict, noise: float, seed: int, limits, start, duration: float,
                   latency: float) -> LoopSettings:
    encoders = encoders_from_parameters(errors)
    a1, a2 = (e.periodic_amplitude for e in encoders)
    p1, p2 = (e.periodic_phase for e in encoders)
    b1, b2 = backlash_from_parameters(errors)
    return LoopSettings(
        detection_noise=noise, seed=seed, max_velocity=limits[0], max_acceleration=limits[1],
        start_angles=start, encoder_periodic=(a1, a2), encoder_periodic_phase=(p1, p2),
        backlash=(b1, b2), exposure_time=float(errors.get('sim.exposure_time', 0.0)),
        duration=duration, latency=latency,
    )


def _dynamic_mean_square(model, offsets, true, errors, noise, seed, limits, speed, latency,
                         law: TrackerSettings):
    path = TargetPath('waypoints', paper_dynamic_path(), speed=speed, loop=False,
                      acceleration=0.5)
    x, y, _ = path.at(0.0)
    start = Solver.for_system(model).solve((x, y, model.target_plane_z))
    bench = encoder_offsets_from_parameters(errors)
    # The stages start where the tracker's command puts them: its encoder angles, turned true.
    begin = (start.theta1 - offsets[0] + bench[0], start.theta2 - offsets[1] + bench[1])
    settings = _loop_settings(errors, noise, seed, limits, begin, path.duration, latency)
    records = simulate(
        model, true, path, settings, law, encoder_offsets=bench, model_offsets=offsets,
    )
    errors_px = np.array([r.error_px for r in records])
    return float(np.nanmean(np.square(errors_px)))


def _run(row: SourceRuns, nominal: System, noise: float, seeds: int, seed: int, tests, limits,
         latency: float, known: bool, plan, calibrate: bool, law: TrackerSettings) -> None:
    true = perturbed_from_parameters(nominal, row.errors)
    true_offsets = encoder_offsets_from_parameters(row.errors)
    model = tracker_model(nominal, true, known)
    for s in range(seeds if noise > 0 else 1):  # without noise every seed is alike
        models = {False: (model, (0.0, 0.0))}
        if calibrate:  # one calibration per seed, its noise drawn as every run's of the seed
            models[True] = calibrated_model(
                model, true, row.errors, noise, plan, np.random.default_rng([seed, s, 0]),
                known_intrinsics=known,
            )
        for calibrated, (m, offsets) in models.items():
            into = row.after if calibrated else row.before
            for test in tests:
                if test == 'static':
                    px = static_pointing_errors(
                        m, offsets, true, true_offsets, noise,
                        np.random.default_rng([seed, s, 1]), drive=Drive.of(row.errors),
                    )
                    value = float(np.nanmean(np.square(px)))
                else:
                    value = _dynamic_mean_square(m, offsets, true, row.errors, noise,
                                                 seed * 1000 + s, limits, SPEEDS[test], latency,
                                                 law)
                into.setdefault(test, []).append(value)


def run_shares(
    nominal: System,
    errors: dict,
    tests=TESTS,
    seeds: int = 3,
    seed: int = 0,
    calibrate: bool = True,
    known_intrinsics: bool = False,
    limits=None,
    latency: float = GRAPH_LATENCY,
    progress=None,
    tracker_settings: TrackerSettings | None = None,
) -> Shares:
    """
    Run the loop, the noise, every source of `errors` alone, and all together (module doc).

    Parameters
    ----------
    nominal : System
        the bench as designed (the tracker's model before calibration).
    errors : dict
        the error set: the sim node's `errors.*` values and `sim.exposure_time`
        (`error_sets.ERROR_SETS`).
    tests
        some of `TESTS`.
    seeds : int
        runs of each test, each with its own detection noise draws.
    seed : int
        of every draw: the same seed gives the same shares.
    calibrate : bool
        also calibrate each bench and run after.
    known_intrinsics : bool
        the tracker has the bench's f and principal point (a camera file).
    limits
        the stages' (max velocity [rad/s], max acceleration [rad/s^2]); None: the
        `LoopSettings` defaults (the paper's motors, as config/risley.yaml).
    latency : float
        [s] from an exposure to its command at the motors, in the dynamic tests (default:
        what the node graph measures, `GRAPH_LATENCY`).
    progress
        called with a line of text after each run, if given.
    tracker_settings : TrackerSettings | None
        the tracking law of the dynamic tests (its mode made continuous, as the experiment's
        dynamic runs have it; `tracking.settings_from_parameters` of a config); None: the
        defaults with `limits`.

    Raises
    ------
    ValueError
        seeds < 1 or an unknown test.

    """
    if seeds < 1:
        raise ValueError(f'seeds = {seeds!r} must be >= 1')
    tests = tuple(dict.fromkeys(tests))  # each once, in the order given
    unknown = [t for t in tests if t not in TESTS]
    if unknown or not tests:
        raise ValueError(f'tests {list(tests)!r}: each must be one of {", ".join(TESTS)}')
    if limits is None:
        limits = (LoopSettings.max_velocity, LoopSettings.max_acceleration)
    law = tracker_settings or TrackerSettings(max_velocity=limits[0], max_acceleration=limits[1])
    law = replace(law, mode='continuous')
    noise = float(errors.get(NOISE, 0.0))
    plan = orientations(nominal, CALIBRATION_TARGETS) if calibrate else None
    rows = [SourceRuns(LOOP, {})]
    if noise > 0:
        rows.append(SourceRuns(NOISE, {NOISE: noise}))
    rows += [SourceRuns(name, {**subset, NOISE: noise}) for name, subset in sources_of(errors)]
    rows.append(SourceRuns(TOTAL, dict(errors)))
    for row in rows:
        row_noise = float(row.errors.get(NOISE, 0.0))
        _run(row, nominal, row_noise, seeds, seed, tests, limits, latency, known_intrinsics,
             plan, calibrate, law)
        if progress is not None:
            progress(f'{row.name}: ' + ', '.join(
                f'{t} {row.rms(t, False):.3f}'
                + (f' -> {row.rms(t, True):.3f}' if calibrate else '') + ' px'
                for t in tests
            ))
    return Shares(rows, tests, seeds, known_intrinsics, calibrate)
