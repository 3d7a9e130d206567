"""The body's size from free fall: nothing falls faster than gravity.

One camera cannot tell a small near subject from a big far one, so auto-init takes a
height (1.75 m unless told). A reconstruction that is too big by a factor k is also k
times too far and moves k times too far: its accelerations are k times the real ones.
The body's centre of mass never accelerates downwards faster than g (the feet can push
on the floor, not pull), and in the flight of a jump it falls at exactly g. So the
reconstruction's downward acceleration of the centre of mass, in frames where neither
ankle stands, bounds k from below, and in a clip with jumps it measures k.

:func:`free_fall_scale` returns that ratio: the :data:`FLIGHT_QUANTILE` quantile of the
centre of mass's downward acceleration (of parabolas fitted over :data:`WINDOW_S`) over
the frames in which no ankle stands still, over g. Only a ratio above :data:`MIN_SHRINK`
shrinks the body, never the other way; a clip without jumps gives a ratio well below 1.
Measured on the shared clips (2026-12-23, scratch, mtp+ from auto-init at 1.75 m, seed 0,
the scale being 1 / ratio): jumping jacks 0.870 at 20 fps, 0.83-0.87 at 30, 0.84 at 60,
against the truth's 0.873; forward jumps 0.79 / 0.80 / 0.81 against 0.856 (the truth's own
centre of mass, modelled so, falls at up to 1.11 g there); the kick 1 (not shrunk) at 20
fps, 0.93 / 0.87 at 30 / 60 against 0.903; walks, squats, stretches and the jog in place
never shrunk. The quantile was chosen among 0.03, 0.06, 0.10 and 0.2 on these clips (0.2
misses the 20 fps jumping jacks); see the README, "Size from free fall".
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from ..skeleton import JOINT_INDEX

GRAVITY = 9.81
"""m/s^2."""
FLIGHT_QUANTILE = 0.10
"""Quantile of the flight frames' downward accelerations taken as the free fall."""
MIN_SHRINK = 1.15
"""Ratios up to this leave the body's size alone: the modelled centre of mass of the truth
itself falls at up to 1.11 g in the shared forward jumps, so a body of the right size can
measure 1.13 (1.05 until the fourth session of 2026-12-25, when auto-init's body was sized
by the ankle-to-head height and came out 11-22 % too big)."""
WINDOW_S = 0.25
"""The accelerations are those of parabolas fitted over up to this long, an odd count of
frames: 3 at 8-15 fps, 5 at 16-23, 7 at 24-31, 15 at 60."""
TOLD_SIZE_WARNING = 1.15
"""A size that was told, not guessed, whose jumps fall faster than this many g is worth a
warning: the shared clips' jumps fall at 0.0-1.08 g from their true first frames."""
MIN_FLIGHT_FRAMES = 10
"""Fewer frames without a standing ankle measure nothing."""

_SEGMENTS = (
    # (proximal joint, distal joint, mass fraction, centre of mass from the proximal end);
    # after Winter, Biomechanics and Motor Control of Human Movement, table 4.1, with the
    # hands and feet put at the wrists and ankles.
    ("pelvis", "waist", 0.142, 0.5), ("waist", "chest", 0.139, 0.5),
    ("chest", "neck", 0.216, 0.5), ("neck", "head", 0.081, 1.0),
    ("l_shoulder", "l_elbow", 0.028, 0.436), ("r_shoulder", "r_elbow", 0.028, 0.436),
    ("l_elbow", "l_wrist", 0.022, 0.43), ("r_elbow", "r_wrist", 0.022, 0.43),
    ("l_hip", "l_knee", 0.100, 0.433), ("r_hip", "r_knee", 0.100, 0.433),
    ("l_knee", "l_ankle", 0.061, 0.433), ("r_knee", "r_ankle", 0.061, 0.433),
)


def _mass_weights() -> np.ndarray:
    w = np.zeros(len(JOINT_INDEX))
    for a, b, mass, at in _SEGMENTS:
        w[JOINT_INDEX[a]] += mass * (1.0 - at)
        w[JOINT_INDEX[b]] += mass * at
    return w / w.sum()


MASS_WEIGHTS = _mass_weights()
"""(17,) weights of the joints in the centre of mass; they sum to 1."""


def centre_of_mass(positions: np.ndarray) -> np.ndarray:
    """Return the centre of mass (F, 3) of joint positions (F, 17, 3), in their units."""
    return np.einsum("fjk,j->fk", np.asarray(positions, dtype=float), MASS_WEIGHTS)


def free_fall_scale(positions: np.ndarray, up: np.ndarray, standing: np.ndarray,
                    fps: float) -> float:
    """Return the centre of mass's fall in flight over g (about 1 for a true-sized jumper).

    Parameters
    ----------
    positions : ndarray (F, 17, 3), joint positions, metres (any frame, e.g. the camera's)
    up : ndarray (3,), the world's up in those coordinates
    standing : ndarray (F, 2) bool, which ankles stand (:func:`recon.mtp.floor.standing`)
    fps : float, frames per second

    Returns
    -------
    float : the :data:`FLIGHT_QUANTILE` quantile of the downward acceleration over the
        frames without a standing ankle, over :data:`GRAVITY`; 0.0 when fewer than
        :data:`MIN_FLIGHT_FRAMES` of those frames have a finite acceleration, or the clip
        is shorter than the window.
    """
    up = np.asarray(up, dtype=float)
    height = centre_of_mass(positions) @ (up / np.linalg.norm(up))
    window = 2 * int(WINDOW_S * fps / 2.0) + 1
    if window < 3 or len(height) < window:
        return 0.0
    # The second derivative of a parabola fitted over the window (Savitzky-Golay): its noise
    # falls as the window holds more frames, where a mean of second differences' grows.
    acc = savgol_filter(height, window, 2, deriv=2, delta=1.0 / fps, mode="interp")
    flight = ~np.asarray(standing, dtype=bool).any(axis=1)
    falls = -acc[flight & np.isfinite(acc)]
    if len(falls) < MIN_FLIGHT_FRAMES:
        return 0.0
    return float(np.quantile(falls, 1.0 - FLIGHT_QUANTILE) / GRAVITY)
