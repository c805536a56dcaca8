"""Chase-camera rendering, the time-lapse video and the mission's --video option."""
import dataclasses

import cv2
import numpy as np
import pytest

from scout_env.envs.locomotion import ScoutLocomotionEnv
from scout_env.envs.render import RenderConfig, VideoConfig, VideoWriter, caption
from scout_env.terrain import TerrainConfig, generate_terrain

SMALL = TerrainConfig(size=12.0)
TINY = RenderConfig(width=96, height=72)


@pytest.fixture(scope="module")
def env():
    e = ScoutLocomotionEnv(terrain=generate_terrain(0, SMALL), render_mode="rgb_array", render_config=TINY)
    e.reset(seed=0)
    try:
        e.render()
    except RuntimeError as err:  # conftest asks for EGL; a machine without any OpenGL cannot draw
        e.close()
        pytest.skip(f"no OpenGL here: {err}")
    yield e
    e.close()


def test_render_config_and_mode_reject_bad_values():
    with pytest.raises(ValueError, match="width=8"):
        RenderConfig(width=8)
    with pytest.raises(ValueError, match="elevation_deg=-120"):
        RenderConfig(elevation_deg=-120.0)
    with pytest.raises(ValueError, match="distance_m=0"):
        RenderConfig(distance_m=0.0)
    with pytest.raises(ValueError, match="render_mode='human'.*rgb_array"):
        ScoutLocomotionEnv(terrain=generate_terrain(0, SMALL), render_mode="human")
    with pytest.raises(ValueError, match="expected a .mp4"):
        VideoConfig(path="run.avi")
    with pytest.raises(ValueError, match="every_s=0"):
        VideoConfig(every_s=0.0)


def test_no_render_mode_renders_nothing():
    e = ScoutLocomotionEnv(terrain=generate_terrain(0, SMALL))
    e.reset(seed=0)
    assert e.render() is None


def test_frame_shows_the_robot_and_rendering_leaves_the_physics_alone(env):
    frame = env.render()
    assert frame.shape == (72, 96, 3) and frame.dtype == np.uint8
    # the dark robot in the middle, light-grey regolith below it
    assert frame[28:48, 34:58].mean() < frame[52:].mean() - 20
    plain = ScoutLocomotionEnv(terrain=generate_terrain(0, SMALL))
    plain.reset(seed=0)
    env.reset(seed=0)
    for k in range(25):
        a = np.array([0.4, 0.0, 0.3])
        plain.step(a)
        env.step(a)
        if k % 5 == 0:
            env.render()
    np.testing.assert_array_equal(env.data.qpos, plain.data.qpos)


def _robot_pixels(frame):
    """Dark trunk and legs against light regolith, below the black sky."""
    return int((frame[int(0.4 * frame.shape[0]):].mean(axis=2) < 70).sum())


def test_camera_follows_the_heading(env):
    frames = {}
    for yaw in (0.0, np.pi / 2):
        env.reset(seed=0, options={"pose": (0.0, 0.0, yaw)})
        frames[yaw] = env.render()
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    np.testing.assert_array_equal(env.render(), frames[0.0])  # deterministic
    # the terrain behind differs, but the camera turned with the robot: it looks the same size from either heading
    # (a fixed camera would see it end-on at one heading and side-on at the other)
    assert not np.array_equal(frames[0.0], frames[np.pi / 2])
    a, b = _robot_pixels(frames[0.0]), _robot_pixels(frames[np.pi / 2])
    assert a > 50 and abs(a - b) / a < 0.15


def test_video_writer_round_trip_and_size_check(tmp_path):
    path = tmp_path / "clip.mp4"
    w = VideoWriter(path, fps=10.0, size=(64, 48))
    for k in range(7):
        w.write(np.full((48, 64, 3), 30 * k, np.uint8))
    with pytest.raises(ValueError, match=r"expected \(48, 64, 3\) uint8"):
        w.write(np.zeros((40, 64, 3), np.uint8))
    w.close()
    cap = cv2.VideoCapture(str(path))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 7 and cap.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
    cap.set(cv2.CAP_PROP_POS_FRAMES, 6)
    ok, last = cap.read()
    assert ok and abs(float(last.mean()) - 180.0) < 4  # lossy codec: close to the grey level written
    with pytest.raises(ValueError, match="fps=0"):
        VideoWriter(tmp_path / "x.mp4", fps=0.0, size=(64, 48))


def test_contact_sheet_tiles_frames_spread_over_the_video(tmp_path):
    from scout_env.envs.render import contact_sheet
    w = VideoWriter(tmp_path / "c.mp4", fps=10.0, size=(32, 16))
    for k in range(10):
        w.write(np.full((16, 32, 3), 20 * k, np.uint8))
    w.close()
    sheet = cv2.imread(str(contact_sheet(tmp_path / "c.mp4", tmp_path / "s.png", n=4, cols=2)))
    assert sheet.shape == (32, 64, 3)
    levels = [sheet[r * 16:(r + 1) * 16, c * 32:(c + 1) * 32].mean() for r in (0, 1) for c in (0, 1)]
    np.testing.assert_allclose(levels, [0, 60, 120, 180], atol=5)  # frames 0, 3, 6, 9
    with pytest.raises(ValueError, match="no frames"):
        contact_sheet(tmp_path / "missing.mp4", tmp_path / "t.png")


def test_caption_writes_into_a_copy():
    frame = np.zeros((96, 128, 3), np.uint8)
    out = caption(frame, ["RoI-A", "t = 3 s"])
    assert frame.max() == 0 and out[:40].max() > 150 and out[60:].max() == 0


def test_mission_video_frames_follow_sim_time(env, tmp_path):
    from scout_env.envs.render import TimeLapse
    lapse = TimeLapse(env.model, env.data, VideoConfig(path=str(tmp_path / "v.mp4"), every_s=0.1, fps=10.0,
                                                       render=TINY), caption_fn=lambda info, stage: [f"{stage}"])
    env.reset(seed=0)
    for _ in range(25):  # 0.5 s at 50 Hz: frames at t = 0.02, 0.12, ..., 0.42
        _, _, _, _, info = env.step(np.array([0.3, 0.0, 0.0]))
        lapse(info, "explore")
    lapse.close()
    assert lapse.video.frames == 5
    assert int(cv2.VideoCapture(str(tmp_path / "v.mp4")).get(cv2.CAP_PROP_FRAME_COUNT)) == 5


def test_mission_video_needs_a_mujoco_base(tmp_path):
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    from scout_env.mission import MissionConfig, run_mission
    base = KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0)))
    with pytest.raises(ValueError, match="video needs a MuJoCo base env; KinematicScoutTestDouble"):
        run_mission(MissionConfig(roi="A", seed=2, time_budget_s=5.0), progress=False, base_env=base,
                    video=VideoConfig(path=str(tmp_path / "v.mp4")))


def test_explore_cli_video_every_needs_video(tmp_path, capsys):
    from eval.explore import main
    with pytest.raises(SystemExit):
        main(["--roi", "A", "--seed", "0", "--out", str(tmp_path), "--video-every", "1.0"])
    assert "--video-every 1.0 needs --video" in capsys.readouterr().err


def test_render_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TINY.width = 10


def test_gymnasium_env_checker_with_rgb_array(env):
    from gymnasium.utils.env_checker import check_env
    check_env(env, skip_render_check=False)


def test_map_picture_puts_cells_and_robot_where_they_are():
    from scout_env.envs.render import map_picture
    cost = np.zeros((20, 30), np.uint8)   # 0.1 m cells, origin (-1, -1): x in [-1, 2], y in [-1, 1]
    cost[:, :10] = 255                    # unknown west third
    cost[15:, 20:] = 252                  # dearest valid cost in the north-east corner
    img = map_picture(cost, (-1.0, -1.0), 0.1, (-1.0, 2.0, -1.0, 1.0), px_per_cell=2)
    assert img.shape == (40, 60, 3) and img.dtype == np.uint8
    np.testing.assert_array_equal(img[20, 5], (45, 48, 62))      # unknown
    np.testing.assert_array_equal(img[30, 30], (225, 222, 212))  # free, south middle
    np.testing.assert_array_equal(img[2, 55], (120, 10, 10))     # north (top rows) east: dear
    # a robot at (1.5, -0.5) facing north: dark pixels around its cell and above it, none far away
    with_robot = map_picture(cost, (-1.0, -1.0), 0.1, (-1.0, 2.0, -1.0, 1.0), pose=(1.5, -0.5, np.pi / 2),
                             px_per_cell=2)
    dark = with_robot.sum(axis=2) < 60
    rows, cols = np.nonzero(dark & ~(img.sum(axis=2) < 60))
    # tail at row 40 - 2 * 5 = 30, tip 1 m north at row 10 (plus the 2 px stroke)
    assert abs(cols.mean() - 50) < 3 and 8 <= rows.min() <= 11 and 29 <= rows.max() <= 32
    with pytest.raises(ValueError, match="do not overlap"):
        map_picture(cost, (-1.0, -1.0), 0.1, (5.0, 6.0, 5.0, 6.0))
    with pytest.raises(ValueError, match="2-D uint8"):
        map_picture(cost.astype(float), (-1.0, -1.0), 0.1, (-1.0, 2.0, -1.0, 1.0))


def test_explore_env_renders_its_map():
    from scout_env.envs.explore import ExploreConfig, ScoutExploreEnv
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    base = KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0)))
    env = ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base, render_mode="rgb_array")
    env.reset(seed=2)
    img = env.render()
    assert img.ndim == 3 and img.shape[0] == img.shape[1] and 700 <= img.shape[0] <= 800
    assert (img == (45, 48, 62)).all(axis=2).mean() > 0.3  # most of the RoI still unknown after the approach
    assert ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base).render() is None
    with pytest.raises(ValueError, match="render_mode='video'"):
        ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base, render_mode="video")
