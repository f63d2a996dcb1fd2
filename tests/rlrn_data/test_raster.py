"""BevRasterizer and the frame conventions, on tiny synthetic nets written by the tests themselves.

Hand-computed pixels use the convention of ``rlrn_data.raster``: an ego-frame point (x right,
y ahead) lies at col = W/2 + x/mpp, row = H/2 - y/mpp, pixel [r, c] covering [c, c+1) x [r, r+1).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from rlrn_data.config import RasterConfig
from rlrn_data.errors import ConfigError
from rlrn_data.geometry import box_corners, ego_to_world, pose_world_to_ego, world_to_ego
from rlrn_data.network import RoadNetwork
from rlrn_data.raster import (BACKGROUND, DRIVABLE, EGO, LANE_MARKING, ROUTE, TRAJECTORY, VEHICLE,
                              BevRasterizer, ego_to_pixel, pixel_to_ego)

LANE_W = 3.2


def net_xml(edges: list[tuple[str, tuple[float, float], float, float, int]]) -> str:
    """A minimal SUMO net of straight edges: (id, start xy, world heading [deg CCW from east],
    length [m], lanes); lane 0 is the rightmost, lanes 3.2 m wide, centred on the edge line."""
    parts = ['<?xml version="1.0" encoding="UTF-8"?>', '<net version="1.20">']
    for edge_id, (x0, y0), heading, length, n_lanes in edges:
        a = math.radians(heading)
        h = np.array([math.cos(a), math.sin(a)])
        right = np.array([math.sin(a), -math.cos(a)])
        parts.append(f'  <edge id="{edge_id}" from="a" to="b" priority="1">')
        for i in range(n_lanes):
            p0 = np.array([x0, y0]) + right * ((n_lanes - 1) / 2 - i) * LANE_W
            p1 = p0 + h * length
            parts.append(f'    <lane id="{edge_id}_{i}" index="{i}" speed="13.89" length="{length:.2f}" '
                         f'shape="{p0[0]:.4f},{p0[1]:.4f} {p1[0]:.4f},{p1[1]:.4f}"/>')
        parts.append("  </edge>")
    parts.append("</net>")
    return "\n".join(parts)


def make_net(tmp_path, edges, name="t.net.xml") -> RoadNetwork:
    path = tmp_path / name
    path.write_text(net_xml(edges), encoding="utf-8")
    return RoadNetwork.from_file(path)


# one straight 3-lane edge north (+y) from (0, -100) to (0, 100), one east (+x) from (100, 300)
TWO_EDGES = [("north", (0.0, -100.0), 90.0, 200.0, 3), ("east", (100.0, 300.0), 0.0, 200.0, 3)]


@pytest.fixture()
def net(tmp_path) -> RoadNetwork:
    return make_net(tmp_path, TWO_EDGES)


@pytest.fixture()
def raster(net) -> BevRasterizer:
    return BevRasterizer(net, RasterConfig(size=64, meters_per_pixel=1.25))


def colour_mask(img: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return (img == np.array(colour, dtype=np.uint8)).all(axis=-1)


def blank(size: int = 64) -> np.ndarray:
    return np.zeros((size, size, 3), dtype=np.uint8)


def test_pixel_convention():
    cfg = RasterConfig(size=64, meters_per_pixel=1.25)
    np.testing.assert_allclose(ego_to_pixel([[0.0, 0.0], [1.25, 0.0], [0.0, 1.25]], cfg),
                               [[32.0, 32.0], [33.0, 32.0], [32.0, 31.0]])
    centres = np.array([[0.5, 0.5], [40.5, 7.5]])
    np.testing.assert_allclose(ego_to_pixel(pixel_to_ego(centres, cfg), cfg), centres)


# -- vehicles ---------------------------------------------------------------------------------

@pytest.mark.parametrize("box, rows, cols", [
    # 10 m ahead: rows 32 - (10 +- 2.3) / 1.25 = 22.16..25.84, cols 32 +- 0.95 / 1.25 = 31.24..32.76
    ((0.0, 10.0, 0.0, 4.6, 1.9), range(22, 26), range(31, 33)),
    # 5 m to the right: cols 32 + (5 +- 0.95) / 1.25 = 35.24..36.76, rows 32 -+ 1.84 = 30.16..33.84
    ((5.0, 0.0, 0.0), range(30, 34), range(35, 37)),
    # 10 m ahead turned 90 deg left: length across, cols 30.16..33.84, rows 24 -+ 0.76 = 23.24..24.76
    ((0.0, 10.0, math.pi / 2, 4.6, 1.9), range(23, 25), range(30, 34)),
])
def test_vehicle_lands_on_expected_pixels(raster, box, rows, cols):
    img = raster.draw_boxes(blank(), np.array([box]), VEHICLE)
    expected = np.zeros((64, 64), dtype=bool)
    expected[np.ix_(list(rows), list(cols))] = True
    np.testing.assert_array_equal(colour_mask(img, VEHICLE), expected)
    assert not colour_mask(img, BACKGROUND)[expected].any()


def test_world_pose_to_expected_pixels(raster):
    yaw = math.radians(37.0)
    ego = np.array([120.0, 40.0, yaw])
    ahead = ego[:2] + 10.0 * np.array([math.cos(yaw), math.sin(yaw)])
    right = ego[:2] + 5.0 * np.array([math.sin(yaw), -math.cos(yaw)])
    world = np.array([[*ahead, yaw], [*right, yaw + math.pi / 2]])
    rel = pose_world_to_ego(world, ego)
    np.testing.assert_allclose(rel, [[0.0, 10.0, 0.0], [5.0, 0.0, math.pi / 2]], atol=1e-9)
    img = raster.draw_boxes(blank(), rel)  # (K, 3): the footprint of the config
    mask = colour_mask(img, VEHICLE)
    assert mask[22:26, 31:33].all()  # ahead, as above
    assert mask[31:33, 34:38].all()  # right, turned: cols 32 + 4 -+ 1.84, rows 32 -+ 0.76
    assert mask.sum() == 8 + 8


def _inside_boxes(boxes: np.ndarray, size: int, mpp: float) -> np.ndarray:
    """(H, W) bool: pixel centres inside any of the boxes (K, 5), computed without OpenCV."""
    cfg = RasterConfig(size=size, meters_per_pixel=mpp)
    rr, cc = np.mgrid[0:size, 0:size]
    centres = pixel_to_ego(np.stack((cc + 0.5, rr + 0.5), axis=-1), cfg)  # (H, W, 2)
    inside = np.zeros((size, size), dtype=bool)
    for x, y, th, length, width in boxes:
        d = centres - (x, y)
        along = d[..., 0] * -math.sin(th) + d[..., 1] * math.cos(th)
        across = d[..., 0] * math.cos(th) + d[..., 1] * math.sin(th)
        inside |= (np.abs(along) <= length / 2) & (np.abs(across) <= width / 2)
    return inside


def test_overlapping_boxes_leave_no_hole(tmp_path):
    r = BevRasterizer(make_net(tmp_path, TWO_EDGES), RasterConfig(size=64, meters_per_pixel=0.25))
    boxes = np.array([[0.0, 2.0, 0.0, 4.6, 1.9],  # a cross of two boxes and a third across both
                      [0.0, 2.0, math.pi / 2, 4.6, 1.9],
                      [0.8, 2.5, 0.6, 4.6, 1.9]])
    union = _inside_boxes(boxes, 64, 0.25)
    assert union.sum() > 200  # each box is 4.6 x 1.9 m = 140 px
    img = r.draw_boxes(blank(), boxes)
    assert colour_mask(img, VEHICLE)[union].all()
    # the test can see holes: one fillPoly over the overlapping boxes leaves some
    naive = blank()
    corners = np.rint((ego_to_pixel(box_corners(boxes), r.cfg) - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(naive, list(corners), VEHICLE, cv2.LINE_8, 4)
    assert not colour_mask(naive, VEHICLE)[union].all()


def test_ego_drawn_over_vehicles_and_add_boxes_equivalence(raster):
    static = raster.static(np.array([0.0, 0.0, math.pi / 2]))
    real = np.array([[3.2, 12.0, 0.1, 4.6, 1.9], [-3.2, -9.0, 0.0, 5.0, 2.0]])
    ghosts = np.array([[0.5, 1.5, 0.3, 4.6, 1.9]])  # overlaps the ego box
    base = raster.draw_base(static, None, real)
    ego = colour_mask(base, EGO)
    # ego 4.6 x 1.9 m at the centre: rows 32 -+ 1.84 -> 30..33, cols 32 -+ 0.76 -> 31..32
    expected = np.zeros((64, 64), dtype=bool)
    expected[30:34, 31:33] = True
    np.testing.assert_array_equal(ego, expected)
    with_ghost = raster.add_boxes(base, ghosts)
    np.testing.assert_array_equal(colour_mask(with_ghost, EGO), expected)  # ego stays on top
    assert colour_mask(with_ghost, VEHICLE).sum() > colour_mask(base, VEHICLE).sum()
    once = raster.draw_base(static, None, np.concatenate([real, ghosts]))
    assert once.tobytes() == with_ghost.tobytes()


# -- static layers ----------------------------------------------------------------------------

# lane borders of a 3-lane road centred on the ego: x = -4.8, -1.6, 1.6, 4.8 m (4 marking lines)
BORDERS = np.array([-4.8, -1.6, 1.6, 4.8])


@pytest.mark.parametrize("mpp", [0.5, 1.25])
@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 180.0, 37.0])
def test_lane_ahead_is_vertical(tmp_path, yaw_deg, mpp):
    """A 3-lane road along the ego's heading is a vertical band in the image, whatever the yaw,
    with 4 marking lines (2 separators, 2 outer lines), each exactly 1 px wide and unbroken."""
    yaw = math.radians(yaw_deg)
    centre = np.array([50.0, 20.0])
    start = centre - 200.0 * np.array([math.cos(yaw), math.sin(yaw)])
    net = make_net(tmp_path, [("road", tuple(start), yaw_deg, 400.0, 3)])
    r = BevRasterizer(net, RasterConfig(size=64, meters_per_pixel=mpp))
    img = r.static(np.array([*centre, yaw]))
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    # road x in [-4.8, 4.8] m; at 0.5 m/px cols 32 -+ 9.6 = 22.4..41.6 (pixel centres: cols 22..41)
    lo, hi = 32 - 4.8 / mpp, 32 + 4.8 / mpp
    road = ~colour_mask(img, BACKGROUND)
    assert road[:, math.ceil(lo) + 1:math.floor(hi) - 1].all()
    assert not road[:, :math.floor(lo) - 1].any() and not road[:, math.ceil(hi) + 1:].any()
    # the markings: in every row exactly the pixel under each border, nothing else
    marks = colour_mask(img, LANE_MARKING)
    expected = np.zeros((64, 64), dtype=bool)
    expected[:, np.floor(32 + BORDERS / mpp).astype(int)] = True  # 0.5 m/px: cols 22, 28, 35, 41
    np.testing.assert_array_equal(marks, expected)
    if yaw_deg in (0.0, 90.0, 180.0):  # axis aligned: every row the same
        assert (img == img[:1]).all()
        if mpp == 0.5:
            assert road[0].nonzero()[0].tolist() == list(range(22, 42))
    assert colour_mask(img, DRIVABLE)[:, math.ceil(lo):math.floor(hi)].mean() > 0.6


def _line_pixels_ok(mask: np.ndarray, angle: float) -> None:
    """One 1 px LINE_8 line in mask (H, W) at ``angle`` from the image's vertical: one pixel per
    row (steep) or per column (flat) over a contiguous range, neighbours 8-connected."""
    rows, cols = np.nonzero(mask)
    steep = abs(math.cos(angle)) >= abs(math.sin(angle))
    major, minor = (rows, cols) if steep else (cols, rows)
    order = np.argsort(major, kind="stable")
    major, minor = major[order], minor[order]
    assert len(np.unique(major)) == len(major)  # 1 px wide: one pixel per step
    assert (np.diff(major) == 1).all()  # unbroken
    assert (np.abs(np.diff(minor)) <= 1).all()  # 8-connected


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 180.0, 37.0])
def test_markings_one_pixel_wide_at_any_yaw(tmp_path, yaw_deg):
    """An east-west 3-lane road seen from an ego with another heading: 4 thin unbroken lines at the
    borders, turned by the yaw (vertical at 0 and 180 deg, horizontal at 90, diagonal at 37)."""
    centre = np.array([50.0, 20.0])
    net = make_net(tmp_path, [("road", (-350.0, 20.0), 0.0, 800.0, 3)])
    mpp = 0.5
    r = BevRasterizer(net, RasterConfig(size=64, meters_per_pixel=mpp))
    yaw = math.radians(yaw_deg)
    img = r.static(np.array([*centre, yaw]))
    marks = colour_mask(img, LANE_MARKING)
    # the road's world left normal (0, 1) in the ego frame (x right, y ahead) and the distance of
    # every marking pixel centre from the road's centre line along it
    normal = world_to_ego(centre + [0.0, 1.0], np.array([*centre, yaw]))
    rows, cols = np.nonzero(marks)
    across = pixel_to_ego(np.stack((cols + 0.5, rows + 0.5), axis=1), r.cfg) @ normal  # [m]
    dist = np.abs(across[:, None] - BORDERS[None, :])
    # every marking pixel on a border: within 1/2 px when axis aligned; OpenCV's fixed-point LINE_8
    # steps the line from its clipped start, a diagonal pixel may be about 1 px off
    assert dist.min(axis=1).max() <= (0.5 if yaw_deg % 90 == 0 else 1.1) * mpp
    nearest = dist.argmin(axis=1)
    angle = -yaw  # the road's direction in the image, from the vertical
    n_lines, labels = cv2.connectedComponents(marks.astype(np.uint8), connectivity=8)
    assert n_lines - 1 == 4  # 4 separate lines (two separators, two outer lines)
    for k in range(4):
        line = np.zeros_like(marks)
        line[rows[nearest == k], cols[nearest == k]] = True
        _line_pixels_ok(line, angle)
        rr, cc = np.nonzero(line)
        on_border = (rr == 0) | (rr == 63) | (cc == 0) | (cc == 63)
        ends = np.argsort(rr if abs(math.cos(angle)) >= abs(math.sin(angle)) else cc)[[0, -1]]
        assert on_border[ends].all()  # crosses the whole view, border to border
    if yaw_deg in (0.0, 90.0, 180.0):  # axis aligned: straight full rows or columns
        line_axis = 0 if yaw_deg != 90.0 else 1
        assert (marks.sum(axis=line_axis) % 64 == 0).all()


def test_curved_markings_follow_the_borders(tmp_path):
    """A 2-lane arc (radius 60 m, 1 m vertices): 3 unbroken lines within about a pixel of the true
    borders (the lines are simplified to 0.1 px, then drawn with LINE_8)."""
    radius, n_lanes = 60.0, 2
    theta = np.linspace(-0.9, 0.9, 109)  # ~1 m steps, ~108 m of arc around the ego
    parts = ['<net version="1.20">', '  <edge id="arc" from="a" to="b" priority="1">']
    for i in range(n_lanes):
        rad = radius + ((n_lanes - 1) / 2 - i) * LANE_W  # lane 0 rightmost = outside of a left turn
        pts = " ".join(f"{rad * math.sin(t):.4f},{radius - rad * math.cos(t):.4f}" for t in theta)
        parts.append(f'    <lane id="arc_{i}" index="{i}" speed="13.89" shape="{pts}"/>')
    parts += ["  </edge>", "</net>"]
    path = tmp_path / "arc.net.xml"
    path.write_text("\n".join(parts), encoding="utf-8")
    r = BevRasterizer(RoadNetwork.from_file(path), RasterConfig(size=64, meters_per_pixel=0.5))
    img = r.static(np.array([0.0, 0.0, 0.0]))  # heading east, on the arc's middle, turning left
    marks = colour_mask(img, LANE_MARKING)
    rows, cols = np.nonzero(marks)
    world = ego_to_world(pixel_to_ego(np.stack((cols + 0.5, rows + 0.5), axis=1), r.cfg),
                         np.array([0.0, 0.0, 0.0]))
    rad = np.hypot(world[:, 0], world[:, 1] - radius)  # distance from the arc's centre (0, 60)
    borders = radius + np.array([-LANE_W, 0.0, LANE_W])
    assert np.abs(rad[:, None] - borders[None, :]).min(axis=1).max() <= 1.2 * 0.5  # ~1 px (see above)
    n_lines, _ = cv2.connectedComponents(marks.astype(np.uint8), connectivity=8)
    assert n_lines - 1 == 3


def _junction_net(tmp_path) -> RoadNetwork:
    """A 3-lane road north, y -100..0, a junction 0..20 crossed by 3 internal lanes, then y 20..120."""
    lanes = lambda edge, y0, y1, internal: "".join(  # noqa: E731
        f'<lane id="{edge}_{i}" index="{i}" speed="13.89" shape="{(1 - i) * LANE_W:.2f},{y0} '
        f'{(1 - i) * LANE_W:.2f},{y1}"/>' for i in range(3))
    xml = (f'<net version="1.20"><edge id="in" from="a" to="J">{lanes("in", -100, 0, False)}</edge>'
           f'<edge id=":J_0" function="internal">{lanes(":J_0", 0, 20, True)}</edge>'
           f'<edge id="out" from="J" to="b">{lanes("out", 20, 120, False)}</edge>'
           '<junction id="J" type="priority" x="0" y="10" shape="-4.8,0 4.8,0 4.8,20 -4.8,20"/></net>')
    path = tmp_path / "junction.net.xml"
    path.write_text(xml, encoding="utf-8")
    return RoadNetwork.from_file(path)


def test_no_markings_on_internal_lanes(tmp_path):
    net = _junction_net(tmp_path)
    assert sum(lane.internal for lane in net.lanes) == 3
    r = BevRasterizer(net, RasterConfig(size=64, meters_per_pixel=0.5))
    img = r.static(np.array([0.0, 10.0, math.pi / 2]))  # in the junction, heading north
    marks = colour_mask(img, LANE_MARKING)
    # y = 20 m -> row 32 - 10 / 0.5 = 12, y = 0 -> row 52: the edges' markings end there
    assert not marks[14:51].any()
    assert (marks[:11].sum(axis=1) == 4).all() and (marks[54:].sum(axis=1) == 4).all()
    assert colour_mask(img, DRIVABLE)[14:51, 24:40].all()  # the junction is drivable
    # a network of internal lanes only has no markings at all
    only = RoadNetwork([lane for lane in net.lanes if lane.internal])
    img = BevRasterizer(only, RasterConfig(size=64, meters_per_pixel=0.5)).static(
        np.array([0.0, 10.0, math.pi / 2]))
    assert not colour_mask(img, LANE_MARKING).any() and colour_mask(img, DRIVABLE).any()


def test_each_boundary_drawn_once(tmp_path):
    """n + 1 marking lines for an edge of n car lanes; an edge whose middle lane is closed to cars
    has a line on each side of the gap."""
    xml = ['<net version="1.20">']
    for edge, y, n_lanes, closed in (("three", 0.0, 3, None), ("one", 100.0, 1, None), ("gap", 200.0, 3, 1)):
        xml.append(f'<edge id="{edge}" from="a" to="b">')
        for i in range(n_lanes):
            width = ' width="3.50"' if i == 0 else ""  # a wider rightmost lane: its centre moves out
            off = -(1.75 + 1.6) if i == 0 else (i - 1) * LANE_W
            allow = ' allow="bus"' if i == closed else ""
            xml.append(f'<lane id="{edge}_{i}" index="{i}" speed="13.89"{width}{allow} '
                       f'shape="0,{y + off:.2f} 300,{y + off:.2f}"/>')
        xml.append("</edge>")
    xml.append("</net>")
    path = tmp_path / "lines.net.xml"
    path.write_text("".join(xml), encoding="utf-8")
    r = BevRasterizer(RoadNetwork.from_file(path), RasterConfig(size=64, meters_per_pixel=0.5))
    starts = np.flatnonzero(~r._marking_joined)  # the first chunk of every line
    first_y = r._marking_points[r._marking_first[starts], 1]
    ys = sorted(np.round(first_y, 2).tolist())
    # three: borders at y = -5.1, -1.6, 1.6, 4.8 (the shared -1.6 and 1.6 once); one: 94.9, 98.4;
    # gap: 194.9, 198.4 around lane 0 and 201.6, 204.8 around lane 2
    assert ys == [-5.1, -1.6, 1.6, 4.8, 94.9, 98.4, 194.9, 198.4, 201.6, 204.8]


def test_ahead_is_up_and_right_is_right(raster, net):
    r = BevRasterizer(net, RasterConfig(size=64, meters_per_pixel=0.5))
    # on the leftmost lane of `north` (x = -3.2), 10 m before the road ends at y = 100
    img = r.static(np.array([-3.2, 90.0, math.pi / 2]))
    road = ~colour_mask(img, BACKGROUND)
    # the end: y = 10 m -> row 32 - 20 = 12; the road: x from -1.6 to 8 m -> cols 28.8..48
    # (edges within a pixel: the canvas pixel that holds the edge is drivable, then it is resampled)
    assert not road[:11].any() and road[13:, 30:47].all()
    assert not road[:, :28].any() and not road[:, 49:].any()
    # turned around: the end is behind (row 52), the road now extends to the left
    img = r.static(np.array([-3.2, 90.0, -math.pi / 2]))
    road = ~colour_mask(img, BACKGROUND)
    assert not road[53:].any() and road[:51, 17:34].all()
    assert not road[:, :15].any() and not road[:, 36:].any()


def test_crop_equals_a_warp_of_the_whole_canvas(raster):
    """The crop reads a region of interest around the ego; it must equal a warp of the whole canvas.
    static() is that crop with the markings drawn over it, and a batch equals its frames one by one."""
    rng = np.random.default_rng(5)
    xmin, ymin, xmax, ymax = raster.network.bounds
    poses = np.stack([rng.uniform(xmin - 60, xmax + 60, 40), rng.uniform(ymin - 60, ymax + 60, 40),
                      rng.uniform(-math.pi, math.pi, 40)], axis=1)
    poses[:4, :2] = [[xmin, ymin], [xmax, ymax], [xmin - 30, ymax + 30], [0.0, 0.0]]
    crops = raster._crop(poses)
    size, mpp, k = 64, 1.25, 0.5 - 32
    for pose, crop in zip(poses, crops):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        eu = (pose[0] - raster._x0) / mpp - 0.5
        ev = (raster._y1 - pose[1]) / mpp - 0.5
        mat = np.array([[s, -c, eu + k * s - k * c], [c, s, ev + k * c + k * s]])
        full = cv2.warpAffine(raster.canvas, mat, (size, size), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=BACKGROUND)
        np.testing.assert_array_equal(crop, full)
    statics = raster.static(poses)
    changed = (statics != crops).any(axis=-1)
    assert changed.any()
    assert colour_mask(statics, LANE_MARKING)[changed].all()  # only markings are added
    assert not colour_mask(raster.canvas, LANE_MARKING).any()  # none on the canvas
    for pose, img in zip(poses, statics):
        np.testing.assert_array_equal(raster.static(pose), img)


def test_ego_far_from_the_map_sees_background(raster):
    img = raster.static(np.array([[5000.0, -7000.0, 1.0], [0.0, 0.0, math.pi / 2]]))
    assert img.shape == (2, 64, 64, 3)
    assert colour_mask(img[0], BACKGROUND).all()
    assert colour_mask(img[1], DRIVABLE).any()


def test_memory_guard(tmp_path):
    big = make_net(tmp_path, [("n", (0.0, 0.0), 90.0, 20000.0, 3), ("e", (0.0, 0.0), 0.0, 20000.0, 3)],
                   name="big.net.xml")
    with pytest.raises(ConfigError, match=r"big\.net\.xml .* Mpx at raster\.meters_per_pixel = 0\.5 "
                                          r"\(limit 64\.0 Mpx\); use raster\.meters_per_pixel >= \d+\.\d\d"):
        BevRasterizer(big, RasterConfig(size=64, meters_per_pixel=0.5))
    small = make_net(tmp_path, TWO_EDGES, name="small.net.xml")
    with pytest.raises(ConfigError, match=r"use raster\.meters_per_pixel >= ") as err:
        BevRasterizer(small, RasterConfig(size=64, meters_per_pixel=0.5), max_canvas_pixels=200_000)
    suggested = float(str(err.value).rsplit(">= ", 1)[1])
    r = BevRasterizer(small, RasterConfig(size=64, meters_per_pixel=suggested), max_canvas_pixels=200_000)
    assert r.canvas.shape[0] * r.canvas.shape[1] <= 200_000


# -- route, trajectories, batching ------------------------------------------------------------

def test_route_drawn_green(raster):
    route = np.array([[0.6, 5.0], [0.6, 30.0]])  # x = 0.6 m -> col 32.48; y 5..30 m -> rows 28..8
    base = raster.draw_base(blank(), route, None)
    green = colour_mask(base, ROUTE)
    assert green[8:29, 32].all()
    assert green.sum() == 29 - 8 and not green[:, :32].any() and not green[:, 33:].any()
    assert colour_mask(base, EGO).any()


def test_agent_images_differ_only_by_red_trajectory(raster):
    static = raster.static(np.array([0.0, 0.0, math.pi / 2]))
    base = raster.draw_base(static, np.array([[0.0, 5.0], [0.0, 40.0]]),
                            np.array([[3.2, 10.0, 0.0], [-3.2, -12.0, 0.0]]))
    t = np.linspace(-1.4, 0.0, 8)[:, None]
    traj = np.stack([np.concatenate([0 * t, 10 * t], 1),  # ego, from 14 m behind
                     np.concatenate([3.2 + 0 * t, 10 + 10 * t], 1),
                     np.concatenate([-3.2 + 0 * t, -12 + 10 * t], 1),
                     np.concatenate([-20 + 20 * t, 0 * t], 1)])  # (N=4, h=8, 2)
    imgs = raster.agent_images(base, traj)
    assert imgs.shape == (4, 64, 64, 3) and imgs.dtype == np.uint8
    assert not colour_mask(base, TRAJECTORY).any()
    cfg = raster.cfg
    for i in range(4):
        red = colour_mask(imgs[i], TRAJECTORY)
        assert red.any()
        np.testing.assert_array_equal(imgs[i][~red], base[~red])  # only the red line differs
        # every red pixel lies on agent i's line (within a pixel)
        rr, cc = np.nonzero(red)
        px = ego_to_pixel(traj[i], cfg)
        lo, hi = px.min(axis=0) - 1.0, px.max(axis=0) + 1.0
        assert ((cc + 0.5 >= lo[0]) & (cc + 0.5 <= hi[0]) & (rr + 0.5 >= lo[1]) & (rr + 0.5 <= hi[1])).all()
        for j in range(4):
            diff = (imgs[i] != imgs[j]).any(axis=-1)
            assert (colour_mask(imgs[i], TRAJECTORY) | colour_mask(imgs[j], TRAJECTORY))[diff].all()


def test_short_histories_and_thickness(net):
    thin = BevRasterizer(net, RasterConfig(trajectory_thickness=1))
    thick = BevRasterizer(net, RasterConfig(trajectory_thickness=3))
    traj = np.array([[[0.0, -10.0], [0.0, 10.0]], [[np.nan, np.nan], [5.0, 5.0]], [[np.nan] * 2] * 2])
    a = thin.agent_images(blank(), traj)
    b = thick.agent_images(blank(), traj)
    assert colour_mask(b[0], TRAJECTORY).sum() > 2 * colour_mask(a[0], TRAJECTORY).sum()
    assert colour_mask(a[1], TRAJECTORY).sum() == 1  # one valid point: a dot at col 36, row 28
    assert colour_mask(a[1], TRAJECTORY)[28, 36]
    assert not colour_mask(a[2], TRAJECTORY).any()  # nothing valid: nothing drawn


def _scene(n_frames: int, rng: np.random.Generator):
    poses = np.stack([rng.uniform(-3, 3, n_frames), rng.uniform(-80, 80, n_frames),
                      rng.uniform(-math.pi, math.pi, n_frames)], axis=1)
    boxes = np.concatenate([rng.uniform(-10, 10, (n_frames, 6, 1)), rng.uniform(-35, 35, (n_frames, 6, 1)),
                            rng.uniform(-0.3, 0.3, (n_frames, 6, 1)), np.full((n_frames, 6, 1), 4.6),
                            np.full((n_frames, 6, 1), 1.9)], axis=-1)
    boxes[0, 4:] = np.nan  # padding rows
    routes = np.broadcast_to(np.stack([np.zeros(8), 5.0 * np.arange(1, 9)], axis=1), (n_frames, 8, 2)).copy()
    traj = np.cumsum(rng.normal(0, 1, (n_frames, 4, 8, 2)), axis=2) + boxes[:, :4, None, :2]
    traj[0, 1:] = np.cumsum(rng.normal(0, 1, (3, 8, 2)), axis=1)
    traj[1, 2, :3] = np.nan  # a short history
    return poses, routes, boxes, traj


def test_deterministic(tmp_path):
    poses, routes, boxes, traj = _scene(6, np.random.default_rng(11))
    a = BevRasterizer(make_net(tmp_path, TWO_EDGES, "a.net.xml"), RasterConfig())
    b = BevRasterizer(make_net(tmp_path, TWO_EDGES, "b.net.xml"), RasterConfig())
    assert a.canvas.tobytes() == b.canvas.tobytes()

    def images(r):
        statics = r.static(poses)
        return np.stack([r.agent_images(r.draw_base(statics[s], routes[s], boxes[s][np.isfinite(boxes[s]).all(1)]),
                                        traj[s]) for s in range(len(poses))])

    first = images(a)
    assert first.tobytes() == images(b).tobytes()
    assert first.tobytes() == images(a).tobytes()
