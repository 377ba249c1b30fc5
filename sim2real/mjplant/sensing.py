"""What the plant's sensors report: encoders, the velocity estimate and the torque channel.

  encoder      q_meas = play(q_shaft) + offset + white noise, rounded to the encoder resolution;
               play() is a hysteresis (backlash operator) of half-width h between the shaft and
               the code disc: the reading follows the shaft only once the shaft has moved h away
  velocity     finite difference of q_meas, first-order low-pass (the lag of a drive's filter)
  torque       the commanded torque, plus optional torque-sensor noise
"""

from __future__ import annotations

import numpy as np


class Encoders:
    """Position readings of n joints; offset, half_play [rad] per joint; noise std [rad]."""

    def __init__(self, n: int, rng: np.random.Generator, noise: float, resolution: float,
                 offset=None, half_play=None):
        self.rng, self.noise, self.resolution = rng, float(noise), float(resolution)
        self.offset = np.zeros(n) if offset is None else np.asarray(offset, float)
        self.half_play = np.zeros(n) if half_play is None else np.asarray(half_play, float)
        self.disc = None

    def read(self, shaft: np.ndarray) -> np.ndarray:
        if self.disc is None:
            self.disc = shaft.copy()
        # the disc stays put until the shaft pushes it from one side of the gap or the other
        self.disc = np.clip(self.disc, shaft - self.half_play, shaft + self.half_play)
        q = self.disc + self.offset + self.rng.normal(0.0, self.noise, shaft.shape)
        if self.resolution > 0:
            q = np.round(q / self.resolution) * self.resolution
        return q


class VelocityFilter:
    """dq estimate: (q_k - q_{k-1}) / dt through a first-order low-pass at `cutoff` [Hz]."""

    def __init__(self, dt: float, cutoff: float):
        self.dt = dt
        self.alpha = 1.0 - np.exp(-2 * np.pi * cutoff * dt)
        self.prev, self.value = None, None

    def update(self, q: np.ndarray) -> np.ndarray:
        if self.prev is None:
            self.prev, self.value = q.copy(), np.zeros_like(q)
        self.value = self.value + self.alpha * ((q - self.prev) / self.dt - self.value)
        self.prev = q.copy()
        return self.value


def time_stamps(n: int, dt: float, rng: np.random.Generator, jitter: float,
                drop: float) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [s], kept-sample mask): the controller runs on a uniform clock, its stamps carry
    Gaussian jitter (std `jitter` [s]) and a fraction `drop` of samples never reaches the log."""
    stamps = np.arange(n) * dt + rng.normal(0.0, jitter, n)
    keep = rng.random(n) >= drop
    keep[:2] = keep[-2:] = True
    # a late stamp never overtakes the next one: the logger writes in order
    stamps = np.maximum.accumulate(np.where(keep, stamps, -np.inf))
    keep &= np.concatenate([[True], np.diff(stamps) > 0])
    return stamps, keep
