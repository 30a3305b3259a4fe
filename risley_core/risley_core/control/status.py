"""
What an observation says about the target (`TrackStatus`), and its code on the wire.

The solver's reach (`optics.solve.Reach`: ok, blind zone, out of range) and the tracker's
own (lost, searching).  The codes are the STATUS_* constants of
risley_msgs/msg/TrackerObservation.msg; test_tracking.py checks that they agree.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ['TrackStatus']


class TrackStatus(StrEnum):
    """
    The status of a tracker observation.

    Its value is the name written in the observation's text and the debug image ("ok", ...);
    `code` is the message's STATUS_* constant.  A solver's `Reach` converts by value:
    ``TrackStatus(solution.status)``.
    """

    OK = 'ok'
    BLIND_ZONE = 'blind_zone'
    OUT_OF_RANGE = 'out_of_range'
    LOST = 'lost'  # no marker; holding or the search ended
    SEARCHING = 'searching'  # a search pattern runs

    @property
    def code(self) -> int:
        """Return the status's code in risley_msgs/TrackerObservation (`status`)."""
        return _CODES[self]


_CODES = {
    TrackStatus.OK: 0,
    TrackStatus.BLIND_ZONE: 1,
    TrackStatus.OUT_OF_RANGE: 2,
    TrackStatus.LOST: 3,
    TrackStatus.SEARCHING: 4,
}
