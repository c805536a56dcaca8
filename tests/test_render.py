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

def test_rendering_leaves_the_physics_alone(env, tmp_path):
    from scout_env.envs.render import TimeLapse
    plain = ScoutLocomotionEnv(terrain=generate_terrain(0, SMALL))
    plain.reset(seed=0)
    env.reset(seed=0)
    lapse = TimeLapse(env.model, env.data, VideoConfig(path=str(tmp_path / "v.mp4"), every_s=0.02, fps=10.0,
                                                       render=TINY))
    for k in range(40):
        a = np.array([0.4, 0.0, 0.3])
        obs_p = plain.step(a)[0]
        obs_r, _, _, _, info = env.step(a)
        lapse(info)  # a frame every control step
        env.render()
        np.testing.assert_array_equal(obs_r, obs_p)
    lapse.close()
    assert lapse.video.frames == 40
    for name in ("qpos", "qvel", "qacc_warmstart", "ctrl", "sensordata", "act"):
        np.testing.assert_array_equal(getattr(env.data, name), getattr(plain.data, name), err_msg=name)


def test_camera_follows_the_heading(env):
    frames = {}
    for yaw in (0.0, np.pi / 2, -2.0):
        env.reset(seed=0, options={"pose": (0.0, 0.0, yaw)})
        frames[yaw] = env.render()
        cam = env._chase_camera._renderer.scene.camera[0].pos.copy()  # the left eye of the rendered view
        behind = (cam[:2] - env.data.qpos[:2]) @ np.array([np.cos(yaw), np.sin(yaw)])
        assert behind < -1.0, (yaw, behind)  # the camera sits behind the robot along its heading
    env.reset(seed=0, options={"pose": (0.0, 0.0, 0.0)})
    np.testing.assert_array_equal(env.render(), frames[0.0])  # deterministic
    assert not np.array_equal(frames[0.0], frames[np.pi / 2])  # another part of the terrain behind it


def test_video_writer_round_trip_and_size_check(tmp_path):
    path = tmp_path / "clip.mp4"
    w = VideoWriter(path, fps=10.0, size=(64, 48))
    for k in range(7):
        w.write(np.full((48, 64, 3), 30 * k, np.uint8))
    for bad in (np.zeros((40, 64, 3), np.uint8), np.zeros((48, 64, 4), np.uint8), np.zeros(5, np.uint8)):
        with pytest.raises(ValueError, match=r"expected \(48, 64, 3\) uint8"):
            w.write(bad)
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
    for _ in range(25):  # 0.5 s at 50 Hz: frames at the first step, t = 0.02, then on the grid 0.1, ..., 0.5
        _, _, _, _, info = env.step(np.array([0.3, 0.0, 0.0]))
        lapse(info, "explore")
    lapse.close()
    assert lapse.video.frames == 6
    assert int(cv2.VideoCapture(str(tmp_path / "v.mp4")).get(cv2.CAP_PROP_FRAME_COUNT)) == 6
    # every_s not a multiple of the 0.02 s step: frames stay on its grid (t = 0.02 .. 1.0: 34 grid slots),
    # where "last frame + every_s" would take one every 0.04 s (25)
    lapse = TimeLapse(env.model, env.data, VideoConfig(path=str(tmp_path / "w.mp4"), every_s=0.03, fps=10.0,
                                                       render=TINY))
    times = []
    for k in range(1, 51):
        before = lapse.video.frames
        lapse({"sim_time": 0.02 * k})
        if lapse.video.frames > before:
            times.append(0.02 * k)
    lapse.close()
    assert len(times) == 34 and max(np.diff(times)) <= 0.04 + 1e-9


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
        main(["--roi", "A", "--seed", "0", "--out", str(tmp_path), "--video-every", "0.5"])
    assert "--video-every 0.5 needs --video" in capsys.readouterr().err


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
    # a crop (x in [0, 2], y in [0, 1]) with a target at (1.0, 0.5): the dot sits at its cell, north up
    crop = map_picture(cost, (-1.0, -1.0), 0.1, (0.0, 2.0, 0.0, 1.0), targets=[(1.0, 0.5)], px_per_cell=2)
    assert crop.shape == (20, 40, 3)
    target = np.all(crop == (240, 170, 0), axis=2)
    rows, cols = np.nonzero(target)
    assert abs(rows.mean() - 10) <= 1.5 and abs(cols.mean() - 20) <= 1.5
    np.testing.assert_array_equal(crop[2, 38], (120, 10, 10))  # the dear north-east corner is in the crop
    with pytest.raises(ValueError, match="do not overlap"):
        map_picture(cost, (-1.0, -1.0), 0.1, (5.0, 6.0, 5.0, 6.0))
    with pytest.raises(ValueError, match="2-D uint8"):
        map_picture(cost.astype(float), (-1.0, -1.0), 0.1, (-1.0, 2.0, -1.0, 1.0))


def test_explore_env_renders_its_map():
    from scout_env.envs.explore import ExploreConfig, ScoutExploreEnv
    from scout_env.envs.kinematic import KinematicScoutTestDouble
    base = KinematicScoutTestDouble(generate_terrain(2, TerrainConfig(size=30.0)))
    env = ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="before reset"):
        env.render()
    env.reset(seed=2)
    img = env.render()
    assert img.ndim == 3 and img.shape[0] == img.shape[1] and 700 <= img.shape[0] <= 800
    assert (img == (45, 48, 62)).all(axis=2).mean() > 0.3  # most of the RoI still unknown after the approach
    assert ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base).render() is None
    with pytest.raises(ValueError, match="render_mode='video'"):
        ScoutExploreEnv(ExploreConfig(roi="A"), base_env=base, render_mode="video")
