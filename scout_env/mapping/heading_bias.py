"""Gyro-bias estimation from yaw matches against ground of known age (beyond the paper; session 33).

Scan-to-map matching sees only how far the heading has turned since the matched ground was mapped: a map built
under a drifting heading turns with it, and matching it holds the heading to the map, not to the world
(eval/NOTES.md, session 31). With the time and the heading correction each map cell was mapped at, that relative
turn becomes a measurement of the bias itself. Model: a constant gyro bias b turns the raw estimate's heading by
b per second, and A(t) is the correction applied on top of it (registration's yaw matches, and the bias
compensation below), so the heading error is e(t) = e0 + b t + A(t). Ground mapped at times t_i under corrections
A_i carries the mean error e0 + b t_mapped + A_mapped (t_mapped, A_mapped: the means over its observations). A
frame matched at time t under correction A(t) finds the yaw r = (map's error) - e(t), hence

    b (t - t_mapped) = A_mapped - A(t) - r,

one linear observation of b per frame, whatever the corrections were. The estimate is the Bayesian
least-squares fit of these with a zero-mean Gaussian prior on b; it is subtracted from the gyro rate
(`ElevationMappingWrapper`), so the estimate stops drifting instead of the map drifting with it. Exact for the
constant bias that `PoseNoiseConfig.yaw_drift_rad_per_s` simulates; a bias that wanders would need forgetting
(not modelled). A heading fix resets e0 and is not combined with it. Consecutive frames match much the same
ground, so they are not independent observations: the per-frame std (RegistrationConfig.gyro_bias_match_std_rad)
counts the ~25 frames that see the same ground as about one. Taken as independent, the estimate grew
over-confident and its gate locked it at a wrong value (session 33, eval/NOTES.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def bias_observation(yaw_match: float, correction_now: float, correction_mapped: float, t_now: float,
                     t_mapped: float) -> tuple[float, float]:
    """(y, dt) with y = b dt: the heading the gyro bias turned over dt = t_now - t_mapped [s] (module docstring).

    yaw_match: the frame's yaw match [rad] (the turn that puts it on the map); correction_now: the heading
    correction the frame was matched under; correction_mapped, t_mapped: the mean correction and time the matched
    ground was mapped at."""
    return correction_mapped - correction_now - yaw_match, t_now - t_mapped


def bias_posterior(dt, y, sigma, prior_std: float) -> tuple[float, float]:
    """(mean, std) of b given observations y_i = b dt_i + N(0, sigma_i^2) and the prior b ~ N(0, prior_std^2)."""
    dt, y, s2 = (np.asarray(a, dtype=np.float64) for a in (dt, y, np.square(sigma)))
    info = 1.0 / prior_std ** 2 + float(np.sum(dt * dt / s2))
    return float(np.sum(dt * y / s2)) / info, 1.0 / math.sqrt(info)


@dataclass
class GyroBiasEstimator:
    """The running `bias_posterior`, with a gate against outliers (a wrong-basin match, ground re-mapped under a
    heading that the mean over its observations does not describe): an observation is used when its residual
    y - mean dt is within `gate` standard deviations of its prediction's (sigma^2 + dt^2 std^2)."""

    prior_std: float  # rad/s
    gate: float = 3.0
    info: float = 0.0      # 1 / variance of the estimate
    weighted: float = 0.0  # sum dt y / sigma^2
    used: int = 0
    rejected: int = 0

    def __post_init__(self):
        if not (self.prior_std > 0 and math.isfinite(self.prior_std)):
            raise ValueError(f"GyroBiasEstimator.prior_std={self.prior_std!r}: must be a positive rad/s")
        if not self.gate > 0:
            raise ValueError(f"GyroBiasEstimator.gate={self.gate!r}: must be > 0 (standard deviations)")
        if self.info == 0.0:
            self.info = 1.0 / self.prior_std ** 2

    @property
    def mean(self) -> float:
        return self.weighted / self.info

    @property
    def std(self) -> float:
        return 1.0 / math.sqrt(self.info)

    def update(self, y: float, dt: float, sigma: float) -> bool:
        """Add one observation (bias_observation's y, dt; sigma its std [rad]); False when the gate rejected it."""
        if not (math.isfinite(y) and math.isfinite(dt) and sigma > 0):
            raise ValueError(f"bias observation y={y!r}, dt={dt!r}, sigma={sigma!r}: need finite y, dt and sigma > 0")
        predicted_var = sigma * sigma + dt * dt / self.info
        if (y - self.mean * dt) ** 2 > self.gate ** 2 * predicted_var:
            self.rejected += 1
            return False
        self.info += dt * dt / (sigma * sigma)
        self.weighted += dt * y / (sigma * sigma)
        self.used += 1
        return True


def lever_weighted_mean(values, xy, center) -> float:
    """The mean of `values` (N,) over points `xy` (N, 2) weighted by their squared distance from `center` (2,):
    how much each point's map-heading error moves a yaw match (a turn displaces a point by its lever arm); NaN
    when no point has weight."""
    v = np.asarray(values, dtype=np.float64)
    w = np.sum(np.square(np.asarray(xy, dtype=np.float64) - np.asarray(center, dtype=np.float64)[:2]), axis=1)
    keep = np.isfinite(v) & (w > 0)
    if not keep.any():
        return math.nan
    return float(np.sum(w[keep] * v[keep]) / np.sum(w[keep]))
