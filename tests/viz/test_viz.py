"""Tests of crowdzoo.viz: frames, videos, figures."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest

from crowdzoo.viz import video as video_mod
from crowdzoo.viz.figures import (
    TrajectoryPanel,
    frame_grid,
    group_hull,
    learning_curve_figure,
    trajectory_figure,
)
from crowdzoo.viz.frames import DEFAULT_STYLE, FrameData, fit_extent, render_frame, world_to_pixel
from crowdzoo.viz.video import write_video

EXTENT = (-5.0, 5.0, -5.0, 5.0)
SIZE = (480, 480)  # 48 px per metre over EXTENT; grid lines on whole metres


def snap(robot=(0.3, 0.3, 0.0), humans=(), vel=None, active=None, **kw) -> FrameData:
    humans = np.asarray(humans, dtype=float).reshape(-1, 2)
    n = len(humans)
    base = dict(
        robot_pose=np.asarray(robot, dtype=float), robot_radius=0.5, goal=np.array([3.6, 3.6]), goal_radius=0.3,
        human_pos=humans, human_vel=np.zeros((n, 2)) if vel is None else np.asarray(vel, dtype=float),
        human_active=np.ones(n, bool) if active is None else np.asarray(active), human_radius=0.4,
        observation_radius=2.0, trail=np.zeros((0, 2)), extent=EXTENT,
    )
    base.update(kw)
    return FrameData(**base)


def pixel(img: np.ndarray, xy, extent=EXTENT) -> np.ndarray:
    c, r = np.floor(world_to_pixel(np.asarray(xy, dtype=float), extent, (img.shape[1], img.shape[0]))).astype(int)
    return img[r, c].astype(int)


def close(a, b, tol=12) -> bool:
    return bool(np.abs(np.asarray(a, dtype=int) - np.asarray(b, dtype=int)).max() <= tol)


def color_mask(img: np.ndarray, color, tol=12) -> np.ndarray:
    return (np.abs(img.astype(int) - np.asarray(color)).max(axis=-1) <= tol)


# --- frames -----------------------------------------------------------------------------------------------------


def test_frame_shape_dtype_and_size_is_width_height():
    img = render_frame(snap(), size=(320, 200))
    assert img.shape == (200, 320, 3)
    assert img.dtype == np.uint8


def test_robot_drawn_where_it_is_and_not_elsewhere():
    img = render_frame(snap(robot=(0.3, 0.3, 0.0)), size=SIZE)
    # Behind the centre (heading points +x), inside the body: robot colour.
    assert close(pixel(img, (0.3 - 0.25, 0.3 + 0.1)), DEFAULT_STYLE.robot)
    assert close(img[2, -3], DEFAULT_STYLE.background, tol=0)  # an empty corner
    moved = render_frame(snap(robot=(-2.3, -2.3, 0.0)), size=SIZE)
    assert close(pixel(moved, (0.3 - 0.25, 0.3 + 0.1)), DEFAULT_STYLE.background, tol=0)
    assert close(pixel(moved, (-2.3 - 0.25, -2.3 + 0.1)), DEFAULT_STYLE.robot)


def test_heading_points_the_robot_direction():
    for th, ahead in ((0.0, (1.1, 0.0)), (np.pi / 2, (0.0, 1.1))):
        img = render_frame(snap(robot=(0.3, 0.3, th), observation_radius=0.0), size=SIZE)
        tip = (0.3 + 0.5 * ahead[0] + 0.1 * np.cos(th), 0.3 + 0.5 * ahead[1] + 0.1 * np.sin(th))
        behind = (0.3 - 0.5 * ahead[0] - 0.1 * np.cos(th), 0.3 - 0.5 * ahead[1] - 0.1 * np.sin(th))
        assert close(pixel(img, tip), DEFAULT_STYLE.heading, tol=30)
        assert close(pixel(img, behind), DEFAULT_STYLE.background, tol=0)


def test_extent_gives_a_fixed_world_to_pixel_map():
    a = render_frame(snap(robot=(-1.2, 0.3, 0.0)), size=SIZE)
    b = render_frame(snap(robot=(0.8, 0.3, 0.0)), size=SIZE)
    ca = np.argwhere(color_mask(a, DEFAULT_STYLE.robot)).mean(axis=0)
    cb = np.argwhere(color_mask(b, DEFAULT_STYLE.robot)).mean(axis=0)
    scale = SIZE[0] / (EXTENT[1] - EXTENT[0])
    assert cb[1] - ca[1] == pytest.approx(2.0 * scale, abs=1.0)  # columns move by 2 m
    assert cb[0] - ca[0] == pytest.approx(0.0, abs=0.5)  # rows do not


def test_world_to_pixel_is_y_up_and_centred():
    p = world_to_pixel(np.array([[-5.0, 5.0], [5.0, -5.0], [0.0, 0.0]]), EXTENT, SIZE)
    np.testing.assert_allclose(p, [[0, 0], [480, 480], [240, 240]])
    q = world_to_pixel(np.array([0.0, 0.0]), EXTENT, (640, 480))  # wider image: extent centred, one scale
    np.testing.assert_allclose(q, [320, 240])


def test_humans_drawn_only_when_active_and_in_group_colour():
    h = [(2.3, -2.3), (-2.3, 2.3)]
    vel = [(1.0, 0.0), (1.0, 0.0)]
    img = render_frame(snap(humans=h, vel=vel, active=[True, False]), size=SIZE)
    off = (0.0, 0.2)  # off the velocity tick, inside the body
    assert close(pixel(img, np.add(h[0], off)), DEFAULT_STYLE.human)
    assert close(pixel(img, np.add(h[1], off)), DEFAULT_STYLE.background, tol=0)
    grouped = render_frame(snap(humans=h, vel=vel, human_labels=np.array([1, -1])), size=SIZE)
    assert close(pixel(grouped, np.add(h[0], off)), DEFAULT_STYLE.group_colors[1])
    assert close(pixel(grouped, np.add(h[1], off)), DEFAULT_STYLE.human)


def test_observed_humans_get_a_halo():
    h = [(2.3, -2.3)]
    ring = (2.3 + 0.4 + 0.03, -2.3)  # just outside the body
    plain = render_frame(snap(humans=h), size=SIZE)
    seen = render_frame(snap(humans=h, observed=np.array([True])), size=SIZE)
    assert close(pixel(plain, ring), DEFAULT_STYLE.background, tol=0)
    assert close(pixel(seen, ring), DEFAULT_STYLE.observed_halo, tol=40)


def test_velocity_tick_drawn_along_velocity():
    h = [(-2.3, -2.3)]
    img = render_frame(snap(humans=h, vel=[(1.0, 0.0)]), size=SIZE)
    beyond = (-2.3 + 0.5 * (0.4 + DEFAULT_STYLE.velocity_scale), -2.3)  # past the rim (0.4 m), on the tick
    assert not close(pixel(img, beyond), DEFAULT_STYLE.background, tol=40)
    still = render_frame(snap(humans=h, vel=[(0.0, 0.0)]), size=SIZE)
    assert close(pixel(still, beyond), DEFAULT_STYLE.background, tol=0)


def test_goal_drawn():
    img = render_frame(snap(goal=np.array([3.6, -3.6])), size=SIZE)
    assert close(pixel(img, (3.6, -3.6)), DEFAULT_STYLE.goal)
    other = render_frame(snap(goal=np.array([-3.6, 3.6])), size=SIZE)
    assert close(pixel(other, (3.6, -3.6)), DEFAULT_STYLE.background, tol=0)


def test_observation_circle_dashed_around_robot():
    img = render_frame(snap(robot=(0.3, 0.3, 0.0), observation_radius=3.0), size=SIZE)
    c = world_to_pixel(np.array([0.3, 0.3]), EXTENT, SIZE)
    rr, cc = np.mgrid[0:480, 0:480]
    d = np.hypot(cc + 0.5 - c[0], rr + 0.5 - c[1])
    on_ring = np.abs(d - 3.0 * 48) < 0.5
    grey = color_mask(img, DEFAULT_STYLE.observation, tol=30)
    frac = grey[on_ring].mean()
    dash, gap = DEFAULT_STYLE.dash_px
    assert 0.5 * dash / (dash + gap) < frac < 1.0  # dashed: much of the ring grey, not all of it
    assert not grey[(d > 1.5 * 48) & (d < 2.5 * 48)].any()


def test_trail_and_human_trails_drawn():
    trail = np.array([[-4.3, -3.7], [-1.3, -3.7]])
    ht = np.full((3, 1, 2), np.nan)
    ht[:, 0] = [[-4.3, 3.7], [-2.8, 3.7], [-1.3, 3.7]]
    img = render_frame(snap(humans=[(4.3, 4.3)], trail=trail, human_trails=ht), size=SIZE)
    assert not close(pixel(img, (-2.8, -3.7)), DEFAULT_STYLE.background, tol=20)
    assert not close(pixel(img, (-2.8, 3.7)), DEFAULT_STYLE.background, tol=5)
    ht[:, 0] = np.nan  # inactive throughout: nothing drawn
    img = render_frame(snap(humans=[(4.3, 4.3)], trail=trail, human_trails=ht), size=SIZE)
    assert close(pixel(img, (-2.8, 3.7)), DEFAULT_STYLE.background, tol=0)


def test_translucent_line_has_even_colour_and_frames_are_independent():
    trail = np.array([[-4.3, -3.7], [-1.3, -3.7]])
    img = render_frame(snap(trail=trail, robot=(4.3, 4.3, 0.0)), size=SIZE)
    along = np.array([pixel(img, (x, -3.7)) for x in np.linspace(-3.9, -3.1, 17)])  # between grid lines
    assert not close(along[0], DEFAULT_STYLE.background, tol=20)
    assert (along == along[0]).all()  # overlapping stamps merge, no beading at the joints
    before = img.copy()
    render_frame(snap(robot=(-4.3, -3.7, 0.0)), size=SIZE)
    np.testing.assert_array_equal(img, before)  # a later frame does not write into an earlier one


def test_view_radius_centres_the_robot_and_fit_shows_everything():
    img = render_frame(snap(robot=(3.3, 3.3, 0.0)), size=(200, 200), view_radius=2.0)
    assert close(img[100, 90], DEFAULT_STYLE.robot)
    far = snap(robot=(30.0, 0.0, 0.0), extent=None, goal=np.array([-30.0, 0.0]), humans=[(0.0, 12.0)])
    ext = fit_extent(far)
    assert ext[0] < -30.0 - 0.3 and ext[1] > 30.0 + 2.0 and ext[3] > 12.0 + 0.4  # robot's r_obs is 2 m
    fit = render_frame(far, size=(200, 200))
    for xy in ((30.0, 0.0), (-30.0, 0.0), (0.0, 12.0)):
        assert not close(pixel(fit, xy, ext), DEFAULT_STYLE.background, tol=30)


def test_frame_input_errors_name_the_argument():
    with pytest.raises(ValueError, match="human_vel"):
        snap(humans=[(1.0, 1.0)], vel=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="robot_pose"):
        snap(robot=(0.0, 0.0))
    with pytest.raises(ValueError, match="extent"):
        snap(extent=(1.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="size"):
        render_frame(snap(), size=(480,))
    with pytest.raises(TypeError, match="FrameData"):
        render_frame({"robot_pose": (0, 0, 0)})


# --- video ------------------------------------------------------------------------------------------------------


def _frames(k=5, shape=(60, 80)):
    return [render_frame(snap(robot=(-3 + i, 0.3, 0.0), time=0.1 * i), size=(shape[1], shape[0])) for i in range(k)]


def test_gif_round_trip(tmp_path):
    frames = _frames(5)
    out = write_video(iter(frames), tmp_path / "a.gif", fps=10)
    back = iio.imread(out, index=None)
    assert back.shape[0] == 5 and back.shape[1:3] == (60, 80)
    assert iio.immeta(out, index=0)["duration"] == pytest.approx(100)


@pytest.mark.skipif(not video_mod.mp4_available(), reason="imageio-ffmpeg not installed")
def test_mp4_round_trip(tmp_path):
    frames = _frames(6, shape=(61, 81))  # odd sizes are padded to even for H.264
    out = write_video(frames, tmp_path / "a.mp4", fps=10)
    import imageio.v2 as iio2

    reader = iio2.get_reader(out)
    try:
        assert reader.count_frames() == 6
        assert reader.get_meta_data()["fps"] == pytest.approx(10)
    finally:
        reader.close()


def test_mp4_without_ffmpeg_says_how_to_get_it(tmp_path, monkeypatch):
    monkeypatch.setattr(video_mod, "mp4_available", lambda: False)
    with pytest.raises(ModuleNotFoundError, match="pip install imageio-ffmpeg"):
        write_video(_frames(2), tmp_path / "a.mp4")


def test_video_errors(tmp_path):
    with pytest.raises(ValueError, match=r"\.gif.*\.mp4"):
        write_video(_frames(2), tmp_path / "a.avi")
    with pytest.raises(ValueError, match="empty"):
        write_video([], tmp_path / "a.gif")
    with pytest.raises(ValueError, match="frames\\[1\\]"):
        write_video([np.zeros((8, 8, 3), np.uint8), np.zeros((8, 9, 3), np.uint8)], tmp_path / "b.gif")
    with pytest.raises(ValueError, match="uint8"):
        write_video([np.zeros((8, 8, 3))], tmp_path / "c.gif")
    with pytest.raises(ValueError, match="fps"):
        write_video(_frames(2), tmp_path / "d.gif", fps=0)


# --- figures ----------------------------------------------------------------------------------------------------


def _polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_group_hull_one_member_is_a_circle():
    poly = group_hull(np.array([[1.0, 2.0]]), 0.5)
    np.testing.assert_allclose(np.hypot(poly[:, 0] - 1.0, poly[:, 1] - 2.0), 0.5)
    assert _polygon_area(poly) > 0  # counter-clockwise


def test_group_hull_two_members_is_a_capsule():
    a, b, r = np.array([0.0, 0.0]), np.array([3.0, 4.0]), 0.4
    poly = group_hull(np.stack([a, b]), r, n_arc=64)
    t = np.clip((poly - a) @ (b - a) / 25.0, 0, 1)
    dist = np.linalg.norm(poly - (a + t[:, None] * (b - a)), axis=1)
    assert (dist <= r + 1e-9).all() and (dist >= r * np.cos(np.pi / 64) - 1e-9).all()
    assert _polygon_area(poly) == pytest.approx(2 * r * 5.0 + np.pi * r**2, rel=0.01)


def test_group_hull_many_members_contains_them_all():
    from matplotlib.path import Path as MplPath
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(0)
    pts = rng.normal(size=(9, 2))
    poly = group_hull(pts, 0.25)
    assert MplPath(poly).contains_points(pts).all()
    assert _polygon_area(poly) > ConvexHull(pts).volume
    line = group_hull(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), 0.3)  # collinear members work too
    assert _polygon_area(line) == pytest.approx(2 * 0.3 * 2.0 + np.pi * 0.09, rel=0.02)
    with pytest.raises(ValueError, match="buffer"):
        group_hull(pts, 0.0)
    with pytest.raises(ValueError, match="points"):
        group_hull(np.zeros((0, 2)), 0.3)


def _panel(name, outcome, t=31, n=5):
    s = np.linspace(0, 1, t)
    robot = np.stack([-4 + 8 * s, -3 + 6 * s, np.full(t, 0.64)], axis=1)
    hp = np.stack([np.linspace(-3, 3, t)[:, None] + np.arange(n), np.full((t, n), 1.0) + 0.5 * np.arange(n)], axis=-1)
    act = np.ones((t, n), bool)
    act[:10, 0] = False
    labels = np.array([0, 0, 1, -1, 2])
    return TrajectoryPanel(name, robot, hp, act, np.array([4.0, 3.0]), [0, 15, 30], {0: labels, 15: labels},
                           outcome=outcome)


def test_trajectory_figure_writes_png_of_expected_size(tmp_path):
    panels = [_panel("HiCrowd", "success"), _panel("MPC", "timeout"), _panel("ORCA", "collision")]
    out = trajectory_figure(panels, tmp_path / "traj.png", title="episode 0", panel_size=(3.0, 3.4), dpi=60)
    img = iio.imread(out)
    assert img.shape[:2] == (round(3.4 * 60), round(3 * 3.0 * 60))
    assert img[..., :3].std() > 10  # not a blank image


def test_trajectory_panel_validates():
    p = _panel("x", "success")
    with pytest.raises(ValueError, match="human_active"):
        TrajectoryPanel("x", p.robot_path, p.human_path, p.human_active[:, :2], p.goal, [0])
    with pytest.raises(ValueError, match="outcome"):
        TrajectoryPanel("x", p.robot_path, p.human_path, p.human_active, p.goal, [0], outcome="crash")
    assert TrajectoryPanel("x", p.robot_path, p.human_path, p.human_active, p.goal, [5, 99]).snapshot_steps == [5, 30]


def test_learning_curve_figure(tmp_path):
    k = [0, 1000, 2000, 3000]
    curves = {f"lambda_f={lf}": {"transitions": k, "success_rate": [0, 0.2, 0.5, 0.7], "return": [-5, 0, 3, 4],
                                 "std": {"success_rate": [0.1] * 4}, "return_std": [1.0] * 4} for lf in (0, 1, 5)}
    out = learning_curve_figure(curves, tmp_path / "lc.png", figsize=(6.0, 2.5), dpi=50)
    img = iio.imread(out)
    assert img.shape[:2] == (125, 300) and img[..., :3].std() > 10
    with pytest.raises(ValueError, match="return"):
        learning_curve_figure({"a": {"transitions": k, "success_rate": k}}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="success_rate"):
        learning_curve_figure({"a": {"transitions": k, "success_rate": [1], "return": k}}, tmp_path / "x.png")


def test_frame_grid_tiles_frames(tmp_path):
    frames = _frames(5, shape=(30, 40))
    out = frame_grid(frames, tmp_path / "grid.png", ncols=3, pad=2)
    sheet = iio.imread(out)
    assert sheet.shape == (2 * 30 + 3 * 2, 3 * 40 + 4 * 2, 3)
    np.testing.assert_array_equal(sheet[2:32, 2:42], frames[0])
    np.testing.assert_array_equal(sheet[34:64, 44:84], frames[4])  # row 1, column 1
    assert (sheet[34:64, 86:126] == 255).all()  # the empty sixth slot
