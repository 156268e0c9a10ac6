"""Pictures of maps: frames draw the obstacles (filled polygons, thick walls) under the agents and, on request,
the robot's range scan; trajectory figures draw the map under the paths."""

from __future__ import annotations

import numpy as np
import pytest

from crowdzoo.core.geometry import rectangle
from crowdzoo.viz.frames import DEFAULT_STYLE, FrameData, fit_extent, map_extent, render_frame, world_to_pixel

EXTENT = (-5.0, 5.0, -5.0, 5.0)
SIZE = (200, 200)


def snap(**kw):
    base = dict(robot_pose=np.array([0.0, 0.0, 0.0]), robot_radius=0.25, goal=np.array([4.0, 4.0]),
                goal_radius=0.3, human_pos=np.array([[3.0, -3.0]]), human_vel=np.zeros((1, 2)),
                human_active=np.array([True]), human_radius=0.25, observation_radius=5.0, trail=np.zeros((0, 2)),
                extent=EXTENT)
    base.update(kw)
    return FrameData(**base)


def pixel(img, xy):
    c, r = np.floor(world_to_pixel(np.asarray(xy, float), EXTENT, SIZE)).astype(int)
    return img[r, c]


TABLE = rectangle(1.0, -1.0, 3.0, 1.0)
WALL = np.array([[-4.0, -2.0], [-4.0, 2.0]])


def test_map_is_drawn_filled_with_walls_thick_and_under_the_agents():
    plain = render_frame(snap(), size=SIZE)
    img = render_frame(snap(obstacles=(TABLE, WALL)), size=SIZE)
    np.testing.assert_array_equal(pixel(img, (2.0, 0.5)), DEFAULT_STYLE.obstacle)  # inside the table
    np.testing.assert_array_equal(pixel(img, (-4.0, 0.5)), DEFAULT_STYLE.obstacle_edge)  # on the wall
    np.testing.assert_array_equal(pixel(plain, (2.0, 0.5)), pixel(plain, (2.0, 3.5)))  # nothing there without
    # a pedestrian standing on the table is drawn over it
    on = render_frame(snap(obstacles=(TABLE,), human_pos=np.array([[2.0, 0.5]])), size=SIZE)
    assert not np.array_equal(pixel(on, (2.0, 0.5)), DEFAULT_STYLE.obstacle)
    # away from the map the two frames agree
    far = world_to_pixel(np.array([[0.0, 3.0]]), EXTENT, SIZE)[0].astype(int)
    np.testing.assert_array_equal(img[far[1] - 3: far[1] + 3, far[0] - 3: far[0] + 3],
                                  plain[far[1] - 3: far[1] + 3, far[0] - 3: far[0] + 3])


def test_scan_rays_only_on_request_and_stop_at_the_first_obstacle():
    s = snap(obstacles=(TABLE,))
    off = render_frame(s, size=SIZE)
    on = render_frame(s, size=SIZE, show_scan=True)
    assert not np.array_equal(off, on)
    # the ray straight ahead stops at the table's near face x = 1: behind the table (x = 3.5) it is not drawn
    np.testing.assert_array_equal(pixel(on, (3.5, 0.0)), pixel(off, (3.5, 0.0)))
    assert not np.array_equal(pixel(on, (0.6, 0.0)), pixel(off, (0.6, 0.0)))
    # a given scan is drawn as given; no map and no scan: nothing to draw
    given = render_frame(snap(scan=np.full(8, 2.0)), size=SIZE, show_scan=True)
    assert not np.array_equal(given, render_frame(snap(), size=SIZE))
    np.testing.assert_array_equal(render_frame(snap(), size=SIZE, show_scan=True), render_frame(snap(), size=SIZE))


def test_extents_and_bad_obstacles():
    assert map_extent(()) is None
    assert map_extent((TABLE, WALL), 0.5) == (-4.5, 3.5, -2.5, 2.5)
    xmin, xmax, ymin, ymax = fit_extent(snap(obstacles=(rectangle(8.0, 0.0, 9.0, 1.0),), extent=None))
    assert xmax >= 9.0
    with pytest.raises(ValueError, match="obstacles\\[0\\]"):
        snap(obstacles=(np.zeros((1, 2)),))


@pytest.mark.slow
def test_every_map_scenario_renders_and_its_figure_draws(tmp_path):
    pytest.importorskip("matplotlib")
    from crowdzoo.scenarios.maps import MAP_SCENARIOS, MapEpisodes
    from crowdzoo.viz.figures import TrajectoryPanel, trajectory_figure

    for name in MAP_SCENARIOS:
        ep = MapEpisodes(name, "test")[0]
        pose = np.array([*ep.robot_start, ep.robot_heading])
        img = render_frame(snap(robot_pose=pose, goal=ep.robot_goal, human_pos=ep.human_positions[0],
                                human_vel=ep.human_velocities[0], human_active=ep.human_active[0],
                                obstacles=ep.obstacles, extent=map_extent(ep.obstacles)), show_scan=True)
        assert (np.abs(img.astype(int) - DEFAULT_STYLE.obstacle).sum(axis=-1) == 0).any(), name
    T = 5
    panel = TrajectoryPanel(name="x", robot_path=np.tile(pose, (T, 1)), human_path=ep.human_positions[:T],
                            human_active=ep.human_active[:T], goal=ep.robot_goal, snapshot_steps=[0, T - 1],
                            obstacles=ep.obstacles)
    out = trajectory_figure([panel], tmp_path / "fig.png")
    assert out.stat().st_size > 0
