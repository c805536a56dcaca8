"""Offscreen pictures of the scout: a chase camera on the trunk, and a time-lapse video of a run.

MuJoCo renders through OpenGL. Without a display set `MUJOCO_GL=egl` (Mesa's EGL renders on the CPU, no GPU
needed) or `MUJOCO_GL=osmesa` before Python imports mujoco; `python -m eval.explore --video` sets egl itself.
Rendering reads the simulation state and never changes it: a run with pictures walks the same path.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scout_env.validation import check_integers, check_numbers


@dataclass(frozen=True)
class RenderConfig:
    width: int = 640              # px
    height: int = 480
    distance_m: float = 2.2       # chase camera: distance from the trunk
    elevation_deg: float = -18.0  # below 0: looking down on the trunk
    # camera azimuth relative to the heading: 0 looks along it from behind; 35 deg shows the legs from the side
    azimuth_offset_deg: float = 35.0
    # off by default: with Mesa on the CPU shadows triple a frame's time (0.26 -> 0.84 s at 640 x 480 on the
    # 1281^2 lunar hfield), and one directional light over a 64 m DEM gives coarse shadows anyway
    shadows: bool = False

    def __post_init__(self):
        check_integers(self, {"width": 16, "height": 16}, {"width": 4096, "height": 4096})
        check_numbers(self, positive=("distance_m",), finite=("elevation_deg", "azimuth_offset_deg"))
        if not -90.0 <= self.elevation_deg <= 90.0:
            raise ValueError(f"RenderConfig.elevation_deg={self.elevation_deg!r}: must be in [-90, 90]")


def _gl_hint(error: Exception) -> RuntimeError:
    import os
    gl = os.environ.get("MUJOCO_GL")
    return RuntimeError(f"no OpenGL context for offscreen rendering (MUJOCO_GL={gl!r}: {error}). Without a "
                        "display set MUJOCO_GL=egl (or osmesa) before Python imports mujoco")


class ChaseCamera:
    """Renders (height, width, 3) uint8 frames of `model` from a camera that follows body `body` (the trunk)."""

    def __init__(self, model, config: RenderConfig = RenderConfig(), body: str = "base"):
        import mujoco
        self.config = config
        self.model = model
        # the offscreen buffer is sized by the model; grow it for larger frames (visual only, no physics)
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), config.width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), config.height)
        self._body = model.body(body).id
        try:
            self._renderer = mujoco.Renderer(model, config.height, config.width)
        except Exception as e:  # mujoco raises FatalError / OpenGL errors of several kinds without a context
            raise _gl_hint(e) from e
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(config.shadows)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self._camera.trackbodyid = self._body
        self._camera.distance = config.distance_m
        self._camera.elevation = config.elevation_deg

    def render(self, data) -> np.ndarray:
        """One frame of the current state (mjData is only read)."""
        r = data.xmat[self._body]
        yaw = math.atan2(r[3], r[0])  # heading of the body's x axis in the world xy-plane
        self._camera.azimuth = math.degrees(yaw) + self.config.azimuth_offset_deg
        self._renderer.update_scene(data, self._camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def caption(frame: np.ndarray, lines) -> np.ndarray:
    """The frame with white text lines in its top-left corner (OpenCV), on a copy."""
    import cv2
    out = np.ascontiguousarray(frame).copy()
    scale = max(out.shape[0] / 480.0, 0.5) * 0.6
    for k, text in enumerate(lines):
        org = (10, int(24 * scale / 0.6 * (k + 1)))
        # a drop shadow in the same weight (a thicker stroke is a wider font in OpenCV 5: it would not line up)
        cv2.putText(out, str(text), (org[0] + 1, org[1] + 1), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1,
                    cv2.LINE_AA)
        cv2.putText(out, str(text), org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return out


class VideoWriter:
    """Frames (RGB uint8, all one size) to an .mp4 (OpenCV's FFmpeg, codec mp4v) at `fps`."""

    def __init__(self, path, fps: float, size: tuple[int, int]):
        import cv2
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"video path {str(path)!r}: expected a .mp4 file")
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"video fps={fps!r}: must be finite and > 0")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.size = tuple(int(v) for v in size)  # (width, height)
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), self.size)
        if not self._writer.isOpened():
            raise RuntimeError(f"OpenCV could not open {self.path} for writing (no FFmpeg mp4v encoder?)")
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        import cv2
        frame = np.asarray(frame)
        if frame.shape != (self.size[1], self.size[0], 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame {frame.shape} {frame.dtype}: expected ({self.size[1]}, {self.size[0]}, 3) uint8")
        self._writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None


@dataclass(frozen=True)
class VideoConfig:
    """A time-lapse of a run: one chase-camera frame every `every_s` simulated seconds, played at `fps`."""
    path: str = "video.mp4"
    every_s: float = 0.5   # s simulated between frames; at 20 fps a 10x time-lapse
    fps: float = 20.0
    render: RenderConfig = RenderConfig()

    def __post_init__(self):
        check_numbers(self, positive=("every_s", "fps"))
        if Path(self.path).suffix.lower() != ".mp4":
            raise ValueError(f"VideoConfig.path={self.path!r}: expected a .mp4 file")


class TimeLapse:
    """Called with each control step's info: writes a captioned frame every `every_s` of sim time.

    `caption_fn(info, stage) -> list[str]` gives the text lines; frames are rendered from `model` / `data`.
    """

    def __init__(self, model, data, config: VideoConfig = VideoConfig(), caption_fn=None):
        self.config = config
        self.data = data
        self.camera = ChaseCamera(model, config.render)
        try:
            self.video = VideoWriter(config.path, config.fps, (config.render.width, config.render.height))
        except Exception:
            self.camera.close()
            raise
        self.caption_fn = caption_fn
        self._next = -math.inf

    def __call__(self, info: dict, stage=None) -> None:
        t = float(info["sim_time"])
        if t + 1e-9 < self._next:
            return
        # the next frame on the every_s grid (not t + every_s: that drifts by a control step per frame
        # when every_s is not a multiple of it)
        self._next = (math.floor(t / self.config.every_s + 1e-9) + 1) * self.config.every_s
        frame = self.camera.render(self.data)
        if self.caption_fn is not None:
            frame = caption(frame, self.caption_fn(info, stage))
        self.video.write(frame)

    def close(self) -> None:
        try:
            self.video.close()
        finally:
            self.camera.close()


def contact_sheet(video_path, out_path, n: int = 6, cols: int = 3) -> Path:
    """`n` frames spread evenly over a video, tiled `cols` wide into one image (format from `out_path`'s suffix)."""
    import cv2
    if not (isinstance(n, int) and n >= 1 and isinstance(cols, int) and cols >= 1):
        raise ValueError(f"contact_sheet n={n!r}, cols={cols!r}: need integers >= 1")
    cap = cv2.VideoCapture(str(video_path))
    frames = []
    try:
        total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        if cap.isOpened() and total >= 1:
            for k in np.linspace(0, total - 1, min(n, total)).round().astype(int):
                cap.set(cv2.CAP_PROP_POS_FRAMES, int(k))
                ok, f = cap.read()
                if ok:
                    frames.append(f)
    finally:
        cap.release()
    if not frames:
        raise ValueError(f"{video_path}: no frames to read")
    h, w = frames[0].shape[:2]
    rows = -(-len(frames) // cols)
    sheet = np.zeros((rows * h, min(cols, len(frames)) * w, 3), np.uint8)
    for i, f in enumerate(frames):
        r, c = divmod(i, cols)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = f
    out = Path(out_path)
    if not cv2.imwrite(str(out), sheet):
        raise RuntimeError(f"could not write {out}")
    return out


def map_picture(cost_nav: np.ndarray, origin, resolution: float, bounds, pose=None, targets=(), roi_bounds=None,
                path=None, px_per_cell: int = 3) -> np.ndarray:
    """Top-down RGB picture of an 8-bit costmap (eq. 12) with the robot, its targets and path.

    cost_nav (rows = y, cols = x, origin = the (x, y) of cell [0, 0]'s corner): 0-252 coloured from light (free)
    to dark red (dear), 255 (unknown) dark blue-grey. `bounds` (xmin, xmax, ymin, ymax) in m is the part drawn
    (clipped to the map); north (+y) is up. `pose` (x, y, yaw) is drawn as an arrow, `targets` (K, 2) as dots,
    `roi_bounds` as a square and `path` (P, 2) as a line.
    """
    import cv2
    from scout_env.mapping.fusion import COST_MAX_VALID, COST_UNKNOWN
    cost = np.asarray(cost_nav)
    if cost.ndim != 2 or cost.dtype != np.uint8:
        raise ValueError(f"cost_nav {cost.shape} {cost.dtype}: expected a 2-D uint8 costmap")
    if not (isinstance(px_per_cell, int) and px_per_cell >= 1):
        raise ValueError(f"px_per_cell={px_per_cell!r}: must be an integer >= 1")
    x0, y0 = float(origin[0]), float(origin[1])
    xmin, xmax, ymin, ymax = (float(v) for v in bounds)
    c0, c1 = max(int(np.floor((xmin - x0) / resolution)), 0), min(int(np.ceil((xmax - x0) / resolution)), cost.shape[1])
    r0, r1 = max(int(np.floor((ymin - y0) / resolution)), 0), min(int(np.ceil((ymax - y0) / resolution)), cost.shape[0])
    if c1 <= c0 or r1 <= r0:
        raise ValueError(f"bounds {bounds} do not overlap the costmap (origin {origin}, {cost.shape} cells)")
    crop = cost[r0:r1, c0:c1]
    # light grey-beige (free) -> dark red (dearest valid cost) in RGB
    t = (np.minimum(crop, COST_MAX_VALID).astype(np.float32) / COST_MAX_VALID)[..., None]
    img = ((1 - t) * np.array([225, 222, 212], np.float32) + t * np.array([120, 10, 10], np.float32)).astype(np.uint8)
    img[crop == COST_UNKNOWN] = (45, 48, 62)
    img = np.ascontiguousarray(np.repeat(np.repeat(img[::-1], px_per_cell, axis=0), px_per_cell, axis=1))
    h = img.shape[0]

    def px(x, y):  # world (m) -> pixel (col, row) of the flipped, scaled crop
        return (int(round(((x - x0) / resolution - c0) * px_per_cell)),
                int(round(h - ((y - y0) / resolution - r0) * px_per_cell)))

    if roi_bounds is not None:
        bx0, bx1, by0, by1 = roi_bounds
        cv2.rectangle(img, px(bx0, by1), px(bx1, by0), (40, 110, 220), 1, cv2.LINE_AA)
    if path is not None and len(path) > 1:
        cv2.polylines(img, [np.array([px(x, y) for x, y in np.asarray(path)[:, :2]], np.int32)], False,
                      (20, 150, 60), 1, cv2.LINE_AA)
    for x, y in np.asarray(targets, dtype=np.float64).reshape(-1, 2):
        cv2.circle(img, px(x, y), max(2, px_per_cell), (240, 170, 0), -1, cv2.LINE_AA)
    if pose is not None:
        x, y, yaw = (float(v) for v in pose)
        tip = (x + 1.0 * math.cos(yaw), y + 1.0 * math.sin(yaw))
        cv2.arrowedLine(img, px(x, y), px(*tip), (0, 0, 0), 2, cv2.LINE_AA, tipLength=0.4)
    return img
