"""
The drive train of one prism stage: its encoder and the backlash of its gear.

A stage is a motor turning the prism through a gear.  The encoder sits on the motor side
and the servo closes its loop on the encoder reading; the prism follows the motor
through the gear's play.  Angles are those of the prism frame [rad] (the motor angle is
the prism angle it would give without play):

* `Encoder`: reading = motor - offset + A sin(motor + phase), quantised to the counts per
  turn.  The sine is the first harmonic of the periodic error, the one a disc mounted
  off-centre on its shaft makes (eccentricity e on a code track of radius r gives
  A = e / r rad); `offset` is the encoder zero's disagreement with the prism's.  The servo
  drives the reading to the command, so the motor settles where the reading equals it:
  `servo_target` is the motor angle the Axis law is steered to, `motor_angle` inverts a
  reading.
* `Backlash`: a deadband of `width` between the motor (input) and the prism (output).
  The prism stays where it is while the motor moves inside the play, and is dragged at
  `width` / 2 behind it beyond; after a reversal the motor crosses the whole play before
  the prism moves again.  So the prism lies within `width` / 2 of the motor angle the
  encoder reads.

With every error zero each function returns its input exactly (not merely within
rounding), so a bench without these errors moves bit for bit as before they existed.
Following error is not modelled here: it is the servo law's own lag (`motion.Axis`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from risley_core.control.motion import quantize

__all__ = [
    'Encoder', 'Backlash', 'encoders_from_parameters', 'encoder_offsets_from_parameters',
    'backlash_from_parameters',
]


@dataclass(frozen=True)
class Encoder:
    """
    The encoder of one stage and its errors.

    Parameters
    ----------
    counts_per_turn : int
        resolution; the reading is quantised to 2 pi / counts_per_turn.
    offset : float
        motor (prism) angle minus reading at the encoder's zero [rad].
    periodic_amplitude : float
        amplitude A of the once-per-turn periodic error [rad].
    periodic_phase : float
        its phase [rad]: the error is A sin(motor + phase).

    """

    counts_per_turn: int = 65536
    offset: float = 0.0
    periodic_amplitude: float = 0.0
    periodic_phase: float = 0.0

    def periodic(self, motor: float) -> float:
        """Return the periodic error [rad] at the motor angle `motor` [rad]."""
        return self.periodic_amplitude * math.sin(motor + self.periodic_phase)

    def read(self, motor: float) -> float:
        """Return the quantised reading [rad] at the motor angle `motor` [rad]."""
        return quantize(motor - self.offset + self.periodic(motor), self.counts_per_turn)

    def servo_target(self, command: float, motor: float) -> float:
        """
        Return the motor angle the servo steers to for a commanded reading.

        The servo's error is command - reading: steering the motor towards this target
        from `motor` [rad] is steering the (unquantised) reading towards `command` [rad].
        """
        return command + self.offset - self.periodic(motor)

    def motor_angle(self, reading: float, iterations: int = 4) -> float:
        """
        Return the motor angle [rad] whose unquantised reading is `reading` [rad].

        A fixed-point iteration: it contracts by A per step (A is far below 1 rad).
        """
        motor = reading + self.offset
        if self.periodic_amplitude == 0.0:
            return motor
        for _ in range(iterations):
            motor = reading + self.offset - self.periodic(motor)
        return motor


class Backlash:
    """
    The play of a gear between the motor (input) and the prism (output).

    Parameters
    ----------
    width : float
        the deadband [rad], >= 0: the motor turns this far after a reversal before the
        prism follows.
    position : float
        the prism's starting angle [rad], the motor's too (centred in the play).

    Raises
    ------
    ValueError
        a width that is negative or not finite.

    """

    def __init__(self, width: float = 0.0, position: float = 0.0):
        self.width = width
        self.position = float(position)

    @property
    def width(self) -> float:
        """Return the deadband [rad]; it may change while running (the prism keeps its angle)."""
        return self._width

    @width.setter
    def width(self, value: float) -> None:
        if not (value >= 0.0 and math.isfinite(value)):
            raise ValueError(f'backlash width = {value!r} must be >= 0 and finite')
        self._width = float(value)
        self._half = 0.5 * self._width

    def update(self, motor: float) -> float:
        """Move the motor to `motor` [rad]; return the prism angle [rad] then."""
        if motor - self.position > self._half:
            self.position = motor - self._half
        elif self.position - motor > self._half:
            self.position = motor + self._half
        return self.position


def _pair_rad(p: dict, key: str) -> list[float]:
    return [math.radians(v) for v in p.get(key, (0.0, 0.0))]


def encoders_from_parameters(p: dict, counts_per_turn: int = 65536) -> list[Encoder]:
    """
    Return the two stages' encoders of the sim's `errors.*` values [deg] (missing ones 0).

    `errors.encoder_offset_deg`, `errors.encoder_periodic_deg` and
    `errors.encoder_periodic_phase_deg`, each [stage 1, stage 2].
    """
    return [
        Encoder(counts_per_turn, offset, amplitude, phase)
        for offset, amplitude, phase in zip(
            encoder_offsets_from_parameters(p),
            _pair_rad(p, 'errors.encoder_periodic_deg'),
            _pair_rad(p, 'errors.encoder_periodic_phase_deg'),
        )
    ]


def encoder_offsets_from_parameters(p: dict) -> tuple[float, float]:
    """Return the true minus read angle [rad] of `errors.encoder_offset_deg` (missing: 0)."""
    a, b = _pair_rad(p, 'errors.encoder_offset_deg')
    return a, b


def backlash_from_parameters(p: dict) -> list[float]:
    """Return the two gears' play [rad] of `errors.backlash_deg` [deg] (missing: none)."""
    return _pair_rad(p, 'errors.backlash_deg')
