"""The drive between the controller's command and the torque on the joint.

  delay        the command reaches the motor `delay` seconds late (bus and amplifier latency)
  saturation   the amplifier clips the motor torque at ±limit
  friction     a torque against the joint's motion, in the sigmoid form identified on a real
               Panda (Gaz et al., RA-L 2019): phi1/(1+exp(-phi2 (dq + phi3))) - phi1/(1+exp(-phi2
               phi3)), plus viscous drag fv·dq
"""

from __future__ import annotations

from collections import deque

import numpy as np


class DelayLine:
    """Commands stamped at their issue time, released `delay` [s] later."""

    def __init__(self, n: int, delay: float):
        self.delay = float(delay)
        self.queue: deque = deque()
        self.current = np.zeros(n)

    def push(self, t: float, command: np.ndarray) -> None:
        self.queue.append((t + self.delay, command.copy()))

    def at(self, t: float) -> np.ndarray:
        """The command acting at time t [s]."""
        while self.queue and self.queue[0][0] <= t + 1e-12:
            self.current = self.queue.popleft()[1]
        return self.current


class Friction:
    """Per-joint sigmoid Coulomb friction plus viscous drag; zero parameters mean none."""

    def __init__(self, phi1, phi2, phi3, viscous):
        self.phi1, self.phi2, self.phi3 = (np.asarray(v, float) for v in (phi1, phi2, phi3))
        self.viscous = np.asarray(viscous, float)
        self.rest = self.phi1 / (1.0 + np.exp(-self.phi2 * self.phi3))
        self.active = bool(np.any(self.phi1) or np.any(self.viscous))

    def torque(self, dq: np.ndarray) -> np.ndarray:
        """Friction torque [N·m] (positive along +dq: it is subtracted from the drive's)."""
        x = np.clip(-self.phi2 * (dq + self.phi3), -60.0, 60.0)
        return self.phi1 / (1.0 + np.exp(x)) - self.rest + self.viscous * dq
