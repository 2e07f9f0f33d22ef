"""Constant-acceleration Kalman filters on a part's pose parameters (paper eq. 2)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PoseKalman:
    """Constant-acceleration filters on (x, y, theta, log_scale) of a part, steps of 1 frame.

    Units: px, rad, log scale; per frame. ``scale`` converts the px noises to each parameter.
    """

    jerk: np.ndarray  # (4,) process std per parameter
    measurement: np.ndarray  # (4,) measurement std per parameter
    x: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))
    P: np.ndarray = field(default_factory=lambda: np.tile(np.eye(3) * 1e3, (4, 1, 1)))

    F = np.array([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])
    Q1 = np.array([[1 / 20, 1 / 8, 1 / 6], [1 / 8, 1 / 3, 1 / 2], [1 / 6, 1 / 2, 1.0]])

    def reset(self, z: np.ndarray) -> None:
        self.x = np.zeros((4, 3))
        self.x[:, 0] = z
        self.P = np.zeros((4, 3, 3))
        self.P[:, 0, 0] = self.measurement**2
        self.P[:, 1, 1] = (10 * self.jerk) ** 2
        self.P[:, 2, 2] = (10 * self.jerk) ** 2

    def predict(self) -> np.ndarray:
        self.x = self.x @ self.F.T
        self.P = self.F @ self.P @ self.F.T + self.Q1[None] * (self.jerk**2)[:, None, None]
        return self.x[:, 0].copy()

    def update(self, z: np.ndarray) -> None:
        S = self.P[:, 0, 0] + self.measurement**2  # (4,)
        K = self.P[:, :, 0] / S[:, None]  # (4, 3)
        innovation = z - self.x[:, 0]
        self.x = self.x + K * innovation[:, None]
        self.P = self.P - K[:, :, None] * self.P[:, None, 0, :]
