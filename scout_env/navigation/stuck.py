"""Stuck detection: no motion, or no progress along the path, while motion is commanded."""
from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["ProgressChecker", "StuckDetector"]


def _commanded(cmd) -> bool:
    """Motion is commanded (both checkers: a stop is not a failure to move or to progress)."""
    return bool(np.any(np.abs(np.asarray(cmd, dtype=np.float64)) > 1e-3))


def _check_positive(**values) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")


class StuckDetector:
    """Stuck = a non-zero command was issued during the last `window_s` seconds without
    interruption, yet the base moved less than `min_progress_m` (net, start to now) and
    turned less than `min_yaw` rad (so in-place rotations are progress, not stuck)."""

    def __init__(self, window_s: float, min_progress_m: float, min_yaw: float):
        _check_positive(window_s=window_s, min_progress_m=min_progress_m, min_yaw=min_yaw)
        self.window_s, self.min_progress_m, self.min_yaw = float(window_s), float(min_progress_m), float(min_yaw)
        self.reset()

    def reset(self) -> None:
        self._hist: deque = deque()  # (t, x, y, unwrapped yaw)
        self._yaw = 0.0
        self._last_yaw = None

    def update(self, t: float, pose_xy_yaw, cmd) -> bool:
        x, y, yaw = (float(v) for v in pose_xy_yaw)
        if not np.all(np.isfinite([t, x, y, yaw])):
            raise ValueError(f"t and pose must be finite, got t={t!r}, pose={pose_xy_yaw!r}")
        if self._hist and t < self._hist[-1][0]:
            raise ValueError(f"time went backwards: {t} < {self._hist[-1][0]}")
        if not _commanded(cmd):
            self.reset()  # a stop is not a failure to move
            return False
        if self._last_yaw is not None:
            self._yaw += (yaw - self._last_yaw + np.pi) % (2 * np.pi) - np.pi
        self._last_yaw = yaw
        self._hist.append((float(t), x, y, self._yaw))
        # keep the newest sample at or before t - window as the reference
        while len(self._hist) > 1 and self._hist[1][0] <= t - self.window_s:
            self._hist.popleft()
        t0, x0, y0, w0 = self._hist[0]
        if t - t0 < self.window_s:
            return False
        return bool(np.hypot(x - x0, y - y0) < self.min_progress_m and abs(self._yaw - w0) < self.min_yaw)


class ProgressChecker:
    """No progress = motion was commanded for `window_s` seconds without interruption, yet the
    path length left to the goal did not fall by `min_progress_m` (Nav2's progress checker, measured
    along the path instead of from a reference pose: a base rocking back and forth in one spot,
    or turning on it, moves and turns but does not get closer).

    The reference is the last remaining length that beat the one before it by min_progress_m;
    `rebase` moves it up when a re-plan lengthens the route (a detour is not a lack of progress).
    """

    def __init__(self, window_s: float, min_progress_m: float):
        _check_positive(window_s=window_s, min_progress_m=min_progress_m)
        self.window_s, self.min_progress_m = float(window_s), float(min_progress_m)
        self.reset()

    def reset(self) -> None:
        self._ref = None  # (t, remaining_m)

    def rebase(self, t: float, remaining_m: float) -> None:
        """A new plan of `remaining_m`: restart the window if it is longer than the reference allows."""
        if self._ref is not None and remaining_m > self._ref[1] + self.min_progress_m:
            self._ref = (float(t), float(remaining_m))

    def update(self, t: float, remaining_m: float, cmd) -> bool:
        if not (np.isfinite(t) and np.isfinite(remaining_m) and remaining_m >= 0):
            raise ValueError(f"t and remaining_m must be finite (remaining_m >= 0), got t={t!r}, "
                             f"remaining_m={remaining_m!r}")
        if self._ref is not None and t < self._ref[0]:
            raise ValueError(f"time went backwards: {t} < {self._ref[0]}")
        if not _commanded(cmd):
            self.reset()  # a stop is not a failure to progress
            return False
        if self._ref is None or remaining_m <= self._ref[1] - self.min_progress_m:
            self._ref = (float(t), float(remaining_m))
            return False
        return t - self._ref[0] >= self.window_s
