"""The shot's numbers: the ocean ring around the grid and the camera on the wave."""

import math

import numpy as np
import pytest

from swell_addon import (
    Framing,
    SwellInputError,
    camera_pose,
    frame_wave,
    grid_coords,
    ring_mesh,
    robust_std,
    vertical_fov,
)


def test_the_ring_meets_every_grid_edge_vertex_and_leaves_the_grid_open():
    rows, cols, cell = 6, 9, 0.5
    co, quads = ring_mesh(rows, cols, cell, far=40.0)
    grid = grid_coords(rows, cols, cell).reshape(rows, cols, 3)
    edge = np.concatenate([grid[0], grid[-1], grid[:, 0], grid[:, -1]])[:, :2]
    dist = np.abs(co[None, :, :2] - edge[:, None, :]).sum(-1).min(1)
    assert dist.max() < 1e-6  # a ring vertex at every edge vertex: the surfaces meet point for point
    centres = co[quads].mean(axis=1)
    inside = ((centres[:, 0] > 0) & (centres[:, 0] < (cols - 1) * cell)
              & (centres[:, 1] > 0) & (centres[:, 1] < (rows - 1) * cell))
    assert not inside.any()  # no face over the grid
    assert co[:, 0].min() <= -40.0 and co[:, 1].max() >= (rows - 1) * cell + 40.0  # reaches `far` all round
    a, b, c = (co[quads[:, k]] for k in range(3))
    assert (np.cross(b - a, c - a)[:, 2] > 0).all()  # counter-clockwise from above: normals up, like the grid's


def test_the_ring_grows_coarse_outwards_so_a_horizon_costs_few_vertices():
    co, _ = ring_mesh(288, 352, 0.25)
    assert co[:, 0].min() < -5000 and len(co) < 1.2 * 288 * 352


def test_a_ring_for_a_degenerate_grid_is_refused():
    with pytest.raises(SwellInputError, match="1x5"):
        ring_mesh(1, 5, 1.0)
    with pytest.raises(SwellInputError, match="cell size"):
        ring_mesh(4, 5, 0.0)


def _horizon_row_fraction(location, rotation, lens, sensor, aspect):
    """Where a level line of sight lands in the frame, 0 = top, 1 = bottom (a pinhole camera)."""
    pitch = math.pi / 2 - rotation[0]
    half = math.tan(vertical_fov(lens, sensor, aspect) / 2)
    return 0.5 - 0.5 * math.tan(pitch) / half


@pytest.mark.parametrize("travel", [1, -1])
def test_the_camera_looks_back_at_the_wave_with_the_horizon_on_the_upper_third(travel):
    f = Framing(x=40.0, y=30.0, travel=travel, amplitude=1.2, level=0.1, trough=-1.0)
    location, rotation, _ = camera_pose(f, lens=35.0, sensor=36.0, aspect=16 / 9)
    assert (location[0] - f.x) * travel > 0  # on the side the wave travels to
    yaw = rotation[2]
    look = np.array([-math.sin(yaw), math.cos(yaw)])
    to_crest = np.array([f.x - location[0], f.y - location[1]])
    assert np.dot(look, to_crest) / np.linalg.norm(to_crest) > 0.999  # straight at the crest's middle
    assert 1.7 <= location[2] - f.level <= 10.0  # eye level to a low drone
    assert _horizon_row_fraction(location, rotation, 35.0, 36.0, 16 / 9) == pytest.approx(1 / 3, abs=1e-6)


def test_the_wave_framed_is_the_moved_crest_and_its_travel_comes_from_its_later_line():
    rng = np.random.default_rng(0)
    h = rng.normal(0, 0.02, (40, 60)).astype(np.float32)
    h[:, 10] += 2.0  # a taller crest elsewhere: not the one that moved
    h[:, 45] += 1.0
    line = np.full(40, 45.0)
    later = line - 3.0  # travelling towards -x
    f = frame_wave(h, 0.5, line, later)
    assert f.x == pytest.approx(45 * 0.5) and f.y == pytest.approx(19.5 * 0.5)
    assert f.travel == -1 and f.amplitude == pytest.approx(1.0, abs=0.05)
    tallest = frame_wave(h, 0.5)  # no moved crest known: each row's highest cell
    assert tallest.x == pytest.approx(10 * 0.5) and tallest.travel == 1


def _project(point, location, rotation, lens, sensor):
    """Where a grid-local point lands on a camera's sensor, in sensor widths from the centre (x right, y up)."""
    from scipy.spatial.transform import Rotation

    cam = Rotation.from_euler("xyz", rotation).as_matrix()  # Blender's XYZ Euler: the camera looks along -Z
    local = cam.T @ (np.asarray(point) - np.asarray(location))
    return np.array([local[0], local[1]]) / -local[2] * lens / sensor


def test_a_long_low_swell_is_framed_from_far_and_high_enough_to_show_its_crest():
    # a coastal run's crest: 0.4 m high, 216 m long (144 rows of 1.5 m); from 8 m and 1.7 m up it was a flat sheet
    f = Framing(x=120.0, y=108.0, travel=1, amplitude=0.4, level=0.0, trough=-0.5, length=216.0)
    location, rotation, _ = camera_pose(f, lens=35.0, sensor=36.0, aspect=16 / 9)
    reach = math.hypot(location[0] - f.x, location[1] - f.y)
    down = math.degrees(math.atan2(location[2] - f.level - f.amplitude, reach))
    assert 10.0 <= down <= 20.0  # the crest seen from above its own height, as from a drone, not edge-on
    ends = [_project((f.x, f.y + s * f.length / 2, f.level + f.amplitude), location, rotation, 35.0, 36.0)
            for s in (-1, 1)]
    assert min(e[0] for e in ends) < -0.5 and max(e[0] for e in ends) > 0.5  # the crest runs across the frame
    short = camera_pose(Framing(x=120.0, y=108.0, travel=1, amplitude=0.4, level=0.0, trough=-0.5), lens=35.0,
                        sensor=36.0, aspect=16 / 9)[0]
    assert math.hypot(short[0] - f.x, short[1] - f.y) == pytest.approx(8.0)  # a crest of unknown length: as before


def test_the_framed_crest_knows_its_length():
    h = np.zeros((40, 60), np.float32)
    h[5:31, 20] = 1.0
    line = np.full(40, np.nan)
    line[5:31] = 20.0
    assert frame_wave(h, 0.5, line).length == pytest.approx(25 * 0.5)


def test_the_robust_spread_of_a_sea_ignores_its_few_tall_crests_and_its_flat_beach():
    rng = np.random.default_rng(3)
    sea = rng.normal(0.0, 0.2, 20000)
    assert robust_std(sea) == pytest.approx(0.2, rel=0.03)
    sea[:400] = 3.0  # 2% crests
    sea[400:2000] = 0.0  # 8% beach at the level
    assert robust_std(sea) == pytest.approx(0.2, rel=0.15)
