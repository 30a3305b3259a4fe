"""
Error budget of a bench: which tolerance costs how much pointing, before and after calibration.

A tolerance analysis as optics engineers make one for an instrument, by Monte Carlo
through the exact trace and solver.  Each source is one of the simulator's model errors
(`SOURCES`, the `errors.*` names of the sim node, so a bench's tolerances and its
simulation share one vocabulary), given a 1-sigma tolerance; a sample draws each
element from a normal distribution of that sigma and makes the true bench
(`geometry.perturbed_from_parameters`; encoder zeros as the sim applies them).

Measure: the paper's static test (Sec. 4.1).  For each of the 35 points of
`targets.paper_static_points`, in azimuth order, the prisms rest where the tracker
commanded them for the previous point; the tracker sees the target (the true projection,
plus detection noise), locates it through its model, solves its model and commands once;
the pointing error is the distance [px] from where the true camera then images the target
to its true principal point (the experiment's "pointing" measure).  A point not in view
from the previous one is started from the model's own solution for it (where the search
would hand over).  One sample's figure is the RMS over the 35 points.

Before calibration the tracker's model is the nominal one.  After, it is what
`calibration.fit` finds from observations of the same true bench (exact projections through
its drive trains, the plan of `calibration.orientations` for `CALIBRATION_TARGETS`, noise =
the detection noise), so a
source the calibration models is mostly removed and one it does not model (the prism
tilts) stays; the camera's tilt and offset the images cannot tell from a principal-point
shift, so the fit moves the principal point instead (`calibration.identifiability`).  With
`known_intrinsics` the tracker has f and the principal point of a camera calibration
(`risley calibrate --camera-file`): the fit holds them and fits the pose.  Each source is
run alone (the others zero, the detection noise always in) and all together;
`Budget.shares` gives each source's part of the mean square after calibration, beyond the
noise's own.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from pathlib import Path

import numpy as np
from risley_core.calibration import (
    CAMERA_FILE_FREE_POSE,
    DEFAULT_FREE_POSE,
    fit,
    INTRINSICS,
    orientations,
    Sighting,
    SIM_TARGETS,
)
from risley_core.config.rcl_yaml import load_rcl_yaml
from risley_core.control.drive import (
    Backlash,
    backlash_from_parameters,
    Encoder,
    encoder_offsets_from_parameters,
    encoders_from_parameters,
)
from risley_core.control.targets import paper_static_points
from risley_core.optics.geometry import GeometryError, perturbed_from_parameters, System
from risley_core.optics.solve import Solver
from risley_core.optics.trace import locate, project
import yaml

__all__ = [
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
]

# errors.* name -> (number of elements, unit as the tolerance is written).
SOURCES = {
    'errors.focal_length': (1, 'm'),
    'errors.principal_point': (2, 'px'),
    'errors.wedge_angle_deg': (1, 'deg'),
    'errors.refractive_index': (1, ''),
    'errors.plane_separation': (1, 'm'),
    'errors.sensor_to_prism': (1, 'm'),
    'errors.target_distance': (1, 'm'),
    'errors.camera_rotation_deg': (3, 'deg'),
    'errors.camera_offset': (2, 'm'),
    'errors.distortion': (5, ''),  # plumb_bob D (k1, k2, p1, p2, k3) of normalized coordinates
    'errors.axis_tilt_deg': (4, 'deg'),
    'errors.face_tilt_deg': (4, 'deg'),
    'errors.encoder_offset_deg': (2, 'deg'),
    'errors.encoder_periodic_deg': (2, 'deg'),  # amplitude; each sample's phase is uniform
    'errors.backlash_deg': (2, 'deg'),  # each sample's play is |normal|
    'errors.detection_noise': (1, 'px'),  # not drawn: the noise of every detection
}
CALIBRATION_TARGETS = SIM_TARGETS  # those of `risley calibrate --sim`
NOISE = 'errors.detection_noise'


class BudgetError(ValueError):
    """A tolerance file that cannot be used; the message names the key and what is allowed."""


@dataclass
class SourceResult:
    """The pointing RMS [px] of every sample of one source (or of all), before and after."""

    name: str
    tolerance: list[float]
    before: list[float] = field(default_factory=list)
    after: list[float] = field(default_factory=list)

    def summary(self) -> dict:
        """Median and 95th percentile of each, in px."""
        out: dict[str, object] = {'source': self.name, 'tolerance': self.tolerance}
        for key in ('before', 'after'):
            values = getattr(self, key)
            if values:
                out[f'{key}_median_px'] = float(np.median(values))
                out[f'{key}_p95_px'] = float(np.percentile(values, 95))
                out[f'{key}_rms_px'] = float(math.sqrt(np.mean(np.square(values))))
        return out


@dataclass
class Budget:
    """Per-source results, the total, and each source's share of what calibration leaves."""

    sources: list[SourceResult]
    total: SourceResult
    samples: int
    calibrated: bool

    def shares(self) -> dict[str, float]:
        """
        Return each source's share of the mean square pointing error (after calibration if run).

        Every run holds the detection noise, so a source's own part is its mean square
        beyond that of the noise alone (in quadrature, at least 0); the noise keeps its own.
        """
        key = 'after' if self.calibrated else 'before'
        squares = {s.name: float(np.mean(np.square(getattr(s, key)))) for s in self.sources}
        floor = squares.get(NOISE, 0.0)
        own = {k: (v if k == NOISE else max(v - floor, 0.0)) for k, v in squares.items()}
        whole = sum(own.values())
        return {k: (v / whole if whole > 0 else 0.0) for k, v in own.items()}


def load_tolerances(path: str | Path) -> dict[str, list[float]]:
    """
    Read a tolerance file: a `tolerances:` mapping of `SOURCES` names to 1-sigma values.

    Raises
    ------
    BudgetError
        unreadable, not a mapping, an unknown name, or a value that is not a list of the
        source's length (a scalar for one element) of finite numbers >= 0.

    """
    path = Path(path)
    try:
        doc = load_rcl_yaml(path.read_text())
    except OSError as exc:
        raise BudgetError(f'cannot read tolerance file {path}: {exc.strerror}') from None
    except (ValueError, yaml.YAMLError) as exc:  # ValueError: not UTF-8 text
        raise BudgetError(f'tolerance file {path} is not YAML text: {exc}') from None
    table = doc.get('tolerances') if isinstance(doc, dict) else None
    if not isinstance(table, dict) or not table:
        raise BudgetError(f"{path}: must hold a 'tolerances:' mapping of errors.* names")
    return check_tolerances(table, str(path))


def check_tolerances(table: dict, where: str = 'tolerances') -> dict[str, list[float]]:
    """Return `table` as name -> list of sigmas, checked (see `load_tolerances`)."""
    out = {}
    for name, value in table.items():
        if name not in SOURCES:
            raise BudgetError(
                f"{where}: '{name}' is not a source; allowed: {', '.join(SOURCES)}"
            )
        count, unit = SOURCES[name]
        values = value if isinstance(value, (list, tuple)) else [value]
        ok = len(values) == count and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            and v >= 0.0 for v in values
        )
        if not ok:
            shape = 'a number' if count == 1 else f'a list of {count} numbers'
            raise BudgetError(
                f"{where}: '{name}' = {value!r} must be {shape} >= 0"
                + (f' [{unit}]' if unit else '') + ' (1 sigma)'
            )
        out[name] = [float(v) for v in values]
    return out


class Drive:
    """
    The two stages' drive trains at rest: true prism angles for commanded encoder readings.

    The servo rests where the (unquantised) reading equals the command; the prism then lies
    behind the motor by the gear's play in the direction it last moved (`control.drive`).
    With no periodic error and no backlash: prism = command + offset, as the tracker node
    and the simulator define it.
    """

    def __init__(self, offsets, amplitudes=(0.0, 0.0), phases=(0.0, 0.0), backlash=(0.0, 0.0)):
        self.encoders = [
            Encoder(offset=o, periodic_amplitude=a, periodic_phase=p)
            for o, a, p in zip(offsets, amplitudes, phases)
        ]
        self.gears = [Backlash(b) for b in backlash]
        self._started = False

    @classmethod
    def of(cls, errors: dict) -> Drive:
        """Return the drive of the `errors.*` values (missing ones zero), as the sim has it."""
        encoders = encoders_from_parameters(errors)
        return cls([e.offset for e in encoders], [e.periodic_amplitude for e in encoders],
                   [e.periodic_phase for e in encoders], backlash_from_parameters(errors))

    def rest(self, encoder) -> tuple[float, float]:
        """Move to the commanded readings `encoder` [rad]; return the true prism angles."""
        motors = [e.motor_angle(c) for e, c in zip(self.encoders, encoder)]
        if not self._started:  # the first rest: the prisms centred in their play
            for gear, m in zip(self.gears, motors):
                gear.position = m
            self._started = True
        a, b = (gear.update(m) for gear, m in zip(self.gears, motors))
        return a, b


def _static_points() -> list[tuple[float, float]]:
    return sorted(paper_static_points(35), key=lambda p: math.atan2(p[1], p[0]))


def static_pointing_errors(
    model: System,
    model_offsets,
    true: System,
    true_offsets,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
    points=None,
    drive: Drive | None = None,
) -> np.ndarray:
    """
    Return the pointing error [px] after one adjustment at each static point (module doc).

    Angles: true = encoder + offset, for the bench (`true_offsets`) and for the model's
    belief (`model_offsets`), as the tracker node and the simulator define them; with a
    `drive` the bench's true angles are its (periodic encoder error, backlash; its offsets
    are then `true_offsets`).
    """
    rng = rng or np.random.default_rng(0)
    drive = drive or Drive(true_offsets)
    points = _static_points() if points is None else list(points)
    solver = Solver.for_system(model)
    cam = true.camera
    z_true, z_model = true.target_plane_z, model.target_plane_z
    m1, m2 = model_offsets

    def command(point, encoder):
        """One adjustment from encoder angles, or None if the target is not in view."""
        x, y = point
        pixel = project(true, (x, y, z_true), *drive.rest(encoder))
        if not cam.in_image(pixel):
            return None
        seen = pixel
        if noise > 0:
            seen = (pixel[0] + rng.normal(0.0, noise), pixel[1] + rng.normal(0.0, noise))
        located = locate(model, seen, encoder[0] + m1, encoder[1] + m2,
                         distance=model.target_distance).target_point
        sol = solver.solve((located[0], located[1], z_model),
                           current=(encoder[0] + m1, encoder[1] + m2))
        return sol.theta1 - m1, sol.theta2 - m2

    errors = []
    belief = solver.solve((points[-1][0], points[-1][1], z_model))
    encoder = (belief.theta1 - m1, belief.theta2 - m2)
    for x, y in points:
        commanded = command((x, y), encoder)
        if commanded is None:  # out of view: from the model's own solution, as a search ends
            sol = solver.solve((x, y, z_model), current=(encoder[0] + m1, encoder[1] + m2))
            commanded = command((x, y), (sol.theta1 - m1, sol.theta2 - m2))
        if commanded is None:
            errors.append(math.nan)
            continue
        encoder = commanded
        pixel = project(true, (x, y, z_true), *drive.rest(encoder))
        errors.append(math.nan if pixel is None else math.dist(pixel, cam.principal_point))
    return np.array(errors)


def _draw(tolerances: dict[str, list[float]], rng: np.random.Generator) -> dict:
    """Return one sample of the errors.* values (each element normal with its sigma)."""
    values: dict[str, float | list[float]] = {}
    for name, sigmas in tolerances.items():
        if name == NOISE:
            continue
        drawn = [float(rng.normal(0.0, s)) if s > 0 else 0.0 for s in sigmas]
        if name == 'errors.backlash_deg':  # a play is a width
            drawn = [abs(d) for d in drawn]
        if name == 'errors.encoder_periodic_deg':  # where on the disc the error peaks
            values['errors.encoder_periodic_phase_deg'] = [
                float(rng.uniform(0.0, 360.0)) for _ in sigmas
            ]
        values[name] = drawn[0] if SOURCES[name][0] == 1 else drawn
    return values


def _observe(true: System, drive: Drive, plan, noise: float, rng) -> list:
    """Return the calibration's observations of `plan` on the bench, through its drives."""
    cam, z = true.camera, true.target_plane_z
    out = []
    for q in plan:
        x, y = CALIBRATION_TARGETS[q.target]
        pixel = project(true, (x, y, z), *drive.rest((q.theta1, q.theta2)))
        if not cam.in_image(pixel):
            continue
        du, dv = rng.normal(0.0, noise, 2) if noise > 0 else (0.0, 0.0)
        out.append(Sighting(q.theta1, q.theta2, pixel[0] + du, pixel[1] + dv, q.target))
    return out


def tracker_model(nominal: System, true: System, known_intrinsics: bool) -> System:
    """Return the tracker's model before calibration: nominal, or with a camera file's f, c."""
    if not known_intrinsics:
        return nominal
    cam = replace(nominal.camera, focal_length=true.camera.focal_length,
                  principal_point=true.camera.principal_point)
    return replace(nominal, camera=cam)


def calibrated_model(
    model: System, true: System, errors: dict, noise: float, plan, rng,
    free_pose=DEFAULT_FREE_POSE, known_intrinsics: bool = False,
):
    """
    Calibrate `model` on the bench `true` as `risley calibrate --sim` would.

    The plan's observations are made through the bench's drive trains with detection noise
    `noise` [px]; with `known_intrinsics` f and the principal point are held (a camera file)
    and the whole camera pose is fitted.  Return the fitted system and encoder offsets [rad].
    """
    fixed: tuple[str, ...] = ()
    if known_intrinsics:
        fixed, free_pose = INTRINSICS, CAMERA_FILE_FREE_POSE
    observations = _observe(true, Drive.of(errors), plan, noise, rng)
    result = fit(
        observations, CALIBRATION_TARGETS, model, pixel_sigma=max(noise, 0.01),
        fixed=fixed, free_pose=free_pose,
    )
    return result.system, result.encoder_offsets


def _one_sample(
    nominal, errors: dict, noise: float, calibrate: bool, plan, rng, free_pose, known: bool
):
    try:
        true = perturbed_from_parameters(nominal, errors)
    except (GeometryError, ValueError):
        return None  # a draw beyond what the geometry allows (a tolerance far too wide)
    model = tracker_model(nominal, true, known)
    offsets = encoder_offsets_from_parameters(errors)
    before = static_pointing_errors(
        model, (0.0, 0.0), true, offsets, noise, rng, drive=Drive.of(errors)
    )
    after = None
    if calibrate:
        fitted, fitted_offsets = calibrated_model(
            model, true, errors, noise, plan, rng, free_pose, known
        )
        after = static_pointing_errors(
            fitted, fitted_offsets, true, offsets, noise, rng, drive=Drive.of(errors)
        )
    return before, after


def _rms(errors: np.ndarray) -> float:
    return float(math.sqrt(np.nanmean(np.square(errors))))


def run_budget(
    nominal: System,
    tolerances: dict[str, list[float]],
    samples: int = 20,
    calibrate: bool = True,
    seed: int = 0,
    progress=None,
    free_pose=DEFAULT_FREE_POSE,
    known_intrinsics: bool = False,
) -> Budget:
    """
    Monte Carlo of the static pointing error per source and in total (module doc).

    Parameters
    ----------
    nominal : System
        the bench as designed (the tracker's model before calibration).
    tolerances : dict[str, list[float]]
        1-sigma per `SOURCES` name (`check_tolerances`).
    samples : int
        draws per source and of the total.
    calibrate : bool
        also calibrate each sample and measure after.
    seed : int
        of every draw: the same seed gives the same budget.
    progress
        called with a line of text after each source, if given.
    free_pose
        the camera pose elements the calibration fits (`calibration.fit`'s `free_pose`).
    known_intrinsics : bool
        the tracker knows the true f and principal point, as from a camera calibration
        (`risley calibrate --camera-file`): the calibration holds them and fits the pose.

    Raises
    ------
    ValueError
        samples < 1.

    """
    if samples < 1:
        raise ValueError(f'samples = {samples!r} must be >= 1')
    tolerances = check_tolerances(tolerances)
    noise = tolerances.get(NOISE, [0.0])[0]
    plan = orientations(nominal, CALIBRATION_TARGETS) if calibrate else None
    groups = [(name, {name: tolerances[name]}) for name in tolerances if name != NOISE]
    if noise > 0:
        groups.append((NOISE, {}))  # detection noise alone: no bench error
    groups.append(('total', {k: v for k, v in tolerances.items() if k != NOISE}))
    results = []
    for index, (name, subset) in enumerate(groups):
        rng = np.random.default_rng([seed, index])
        result = SourceResult(name, tolerances.get(name, []))
        for _ in range(samples):
            errors = _draw(subset, rng)
            one = _one_sample(
                nominal, errors, noise, calibrate, plan, rng, free_pose, known_intrinsics
            )
            if one is None:
                continue
            result.before.append(_rms(one[0]))
            if one[1] is not None:
                result.after.append(_rms(one[1]))
        results.append(result)
        if progress is not None:
            s = result.summary()
            progress(
                f'{name}: before {s.get("before_median_px", math.nan):.3f} px median'
                + (f', after {s["after_median_px"]:.3f}' if result.after else '')
            )
    return Budget(results[:-1], results[-1], samples, calibrate)
