"""RoadNetwork: parsing a tiny synthetic SUMO net written by the test itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlrn_data.errors import ScenarioError
from rlrn_data.network import DEFAULT_LANE_WIDTH, PointGrid, RoadNetwork, load_network

# One straight 3-lane edge north (+y) with a sidewalk, one straight 3-lane edge east (+x) whose
# rightmost lane is closed to cars, a junction polygon with an internal lane, and a walking area.
NET_XML = """<?xml version="1.0" encoding="UTF-8"?>
<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50">
    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,300.00,300.00" origBoundary="0,0,300,300" projParameter="!"/>
    <edge id=":J1_0" function="internal">
        <lane id=":J1_0_0" index="0" speed="13.89" length="6.00" shape="0.00,100.00 0.00,106.00"/>
    </edge>
    <edge id=":J1_w0" function="walkingarea">
        <lane id=":J1_w0_0" index="0" speed="1.00" length="5.00" width="2.00" shape="-4.80,106.00 -8.00,106.00"/>
    </edge>
    <edge id="north" from="J0" to="J1" priority="1">
        <lane id="north_0" index="0" speed="30.00" length="200.00" shape="3.20,-100.00 3.20,100.00"/>
        <lane id="north_1" index="1" speed="30.00" length="200.00" shape="0.00,-100.00 0.00,100.00"/>
        <lane id="north_2" index="2" speed="30.00" length="200.00" width="3.50" shape="-3.20,-100.00 -3.20,100.00"/>
        <lane id="north_3" index="3" allow="pedestrian" speed="2.00" length="200.00" width="2.00" shape="-6.20,-100.00 -6.20,100.00"/>
    </edge>
    <edge id="east" from="J2" to="J3" priority="1">
        <lane id="east_0" index="0" disallow="passenger truck" speed="13.89" length="200.00" shape="100.00,296.80 300.00,296.80"/>
        <lane id="east_1" index="1" speed="13.89" length="200.00" shape="100.00,300.00 300.00,300.00"/>
        <lane id="east_2" index="2" allow="all" speed="13.89" length="200.00" shape="100.00,303.20 200.00,303.20 300.00,303.20"/>
    </edge>
    <junction id="J0" type="dead_end" x="0.00" y="-100.00" incLanes="" intLanes="" shape="-4.80,-100.00 4.80,-100.00"/>
    <junction id="J1" type="priority" x="0.00" y="103.00" incLanes="north_0 north_1 north_2" intLanes=":J1_0_0" shape="-4.80,100.00 4.80,100.00 4.80,106.00 -4.80,106.00"/>
    <junction id=":J1_0_0" type="internal" x="0.00" y="103.00" incLanes="" intLanes=""/>
</net>
"""


@pytest.fixture()
def net_path(tmp_path):
    path = tmp_path / "tiny.net.xml"
    path.write_text(NET_XML, encoding="utf-8")
    return path


@pytest.fixture()
def net(net_path) -> RoadNetwork:
    return RoadNetwork.from_file(net_path)


def test_lanes_widths_and_flags(net):
    assert set(net.lane_ids) == {"north_0", "north_1", "north_2", "east_1", "east_2", ":J1_0_0"}
    assert net.lane_ids == tuple(lane.id for lane in net.lanes)
    lane = net.lane("north_2")
    assert lane.edge_id == "north" and lane.index == 2
    assert lane.width == pytest.approx(3.5)
    assert net.lane("north_0").width == pytest.approx(DEFAULT_LANE_WIDTH)
    assert lane.speed == pytest.approx(30.0)
    assert lane.length == pytest.approx(200.0)
    assert net.lane(":J1_0_0").internal and not lane.internal
    np.testing.assert_allclose(net.lane_shape("east_2"), [[100.0, 303.2], [200.0, 303.2], [300.0, 303.2]])
    assert net.lane_shape("north_1").dtype == np.float64 and net.lane_shape("north_1").shape == (2, 2)


def test_non_passenger_lanes_excluded(net):
    assert set(net.excluded_lane_ids) == {"north_3", "east_0", ":J1_w0_0"}
    for lane_id in net.excluded_lane_ids:
        assert lane_id not in net.lane_ids
    with pytest.raises(KeyError, match="no passenger lane 'north_3'"):
        net.lane("north_3")


def test_junctions_and_bounds(net):
    assert net.junction_ids == ("J1",)  # J0 has a degenerate 2-point shape, internal ones none
    np.testing.assert_allclose(net.junctions[0], [[-4.8, 100], [4.8, 100], [4.8, 106], [-4.8, 106]])
    xmin, ymin, xmax, ymax = net.bounds
    # lane centre lines +- half their width, and the junction polygon
    assert xmin == pytest.approx(-3.2 - 3.5 / 2)
    assert xmax == pytest.approx(300.0 + 1.6)
    assert ymin == pytest.approx(-100.0 - 3.5 / 2)  # each lane box is padded by its half width
    assert ymax == pytest.approx(303.2 + 1.6)


def test_lane_points_every_metre_on_centre_lines(net):
    pts, heading, lane_of = net.lane_points, net.lane_point_heading, net.lane_point_lane
    assert pts.shape == (len(heading), 2) and lane_of.shape == heading.shape
    ids = {net.lane_ids[i] for i in np.unique(lane_of)}
    assert ids == {"north_0", "north_1", "north_2", "east_1", "east_2"}  # no internal lane
    for i, lane_id in enumerate(net.lane_ids):
        sel = lane_of == i
        if lane_id.startswith(":"):
            assert not sel.any()
            continue
        p = pts[sel]
        assert len(p) == 201  # 200 m, both ends included
        step = np.hypot(*np.diff(p, axis=0).T)
        assert step.max() <= 1.0 + 1e-9
        if lane_id.startswith("north"):
            np.testing.assert_allclose(p[:, 0], net.lane_shape(lane_id)[0, 0])
            np.testing.assert_allclose(heading[sel], math.pi / 2)
        else:
            np.testing.assert_allclose(p[:, 1], net.lane_shape(lane_id)[0, 1])
            np.testing.assert_allclose(heading[sel], 0.0, atol=1e-12)
    np.testing.assert_allclose(net.lane_point_s[lane_of == net.lane_ids.index("east_2")][[0, 100, -1]],
                               [0.0, 100.0, 200.0])


@pytest.mark.parametrize("cell_size", [10.0, 3.0, 1000.0])
def test_points_within_matches_brute_force(net_path, cell_size):
    net = RoadNetwork.from_file(net_path, cell_size=cell_size)
    rng = np.random.default_rng(7)
    queries = np.concatenate([rng.uniform([-20, -120], [320, 320], (60, 2)),
                              net.lane_points[rng.integers(0, len(net.lane_points), 20)],
                              [[-500.0, -500.0], [1e6, 0.0]]])
    for q in queries:
        for radius in (0.0, 0.5, 4.0, 25.0, 400.0):
            got = net.points_within(q, radius)
            d2 = ((net.lane_points - q) ** 2).sum(axis=1)
            want = np.flatnonzero(d2 <= radius * radius)
            np.testing.assert_array_equal(got, want)
            assert got.dtype == np.int64


def test_lane_neighbours(net):
    """Neighbours on the same edge by SUMO index; a lane closed to cars is no neighbour."""
    def ids(table):
        return {net.lane_ids[i]: (net.lane_ids[j] if j >= 0 else None) for i, j in enumerate(table)}
    assert net.lane_right_neighbour.dtype == np.int64 and net.lane_right_neighbour.shape == (len(net.lanes),)
    assert ids(net.lane_right_neighbour) == {"north_0": None, "north_1": "north_0", "north_2": "north_1",
                                             "east_1": None, "east_2": "east_1", ":J1_0_0": None}
    assert ids(net.lane_left_neighbour) == {"north_0": "north_1", "north_1": "north_2", "north_2": None,
                                            "east_1": "east_2", "east_2": None, ":J1_0_0": None}


@pytest.mark.parametrize("cell", [3.0, 10.0, 1000.0])
def test_point_grid_batched_queries_match_brute_force(net, cell):
    pts = net.lane_points
    grid = PointGrid(pts, cell)
    rng = np.random.default_rng(3)
    xy = np.concatenate([rng.uniform([-20, -120], [320, 320], (30, 2)), [[-500.0, -500.0], [1e6, 0.0]]])
    for radius in (0.0, 4.0, 25.0, 400.0):
        query, idx = grid.within_many(xy, radius)
        assert (np.diff(query) >= 0).all() and query.dtype == idx.dtype == np.int64
        for q in range(len(xy)):
            want = np.flatnonzero(((pts - xy[q]) ** 2).sum(axis=1) <= radius * radius)
            np.testing.assert_array_equal(np.sort(idx[query == q]), want)
            np.testing.assert_array_equal(grid.within(xy[q], radius), want)
    lo = rng.uniform([-50, -150], [300, 300], (20, 2))
    hi = lo + rng.uniform(-10, 150, (20, 2))  # some boxes empty (hi < lo)
    lo[:3] = [[np.nan, 0.0], [-1e300, -1e300], [1e20, 1e20]]  # NaN, everything, far away
    hi[:3] = [[10.0, 10.0], [1e300, 1e300], [1e21, 1e21]]
    query, idx = grid.candidates_many(lo, hi)
    assert (np.diff(query) >= 0).all()
    for q in range(len(lo)):
        got = idx[query == q]
        assert len(np.unique(got)) == len(got)
        inside = np.flatnonzero(((pts >= lo[q]) & (pts <= hi[q])).all(axis=1))
        assert set(inside) <= set(got)  # a superset: the points of the cells under the box
    assert not (query == 0).any() and not (query == 2).any()
    assert (query == 1).sum() == len(pts)
    empty = PointGrid(np.zeros((0, 2)), 10.0)
    assert empty.within_many(xy, 5.0)[1].size == 0 and empty.candidates_many(lo, hi)[1].size == 0


def test_load_network_alias(net_path):
    assert load_network(net_path).lane_ids == RoadNetwork.from_file(net_path).lane_ids


def test_missing_file_error(tmp_path):
    missing = tmp_path / "nowhere.net.xml"
    with pytest.raises(ScenarioError, match=r"nowhere\.net\.xml: SUMO network file not found"):
        RoadNetwork.from_file(missing)


def test_not_a_sumo_net(tmp_path):
    path = tmp_path / "routes.rou.xml"
    path.write_text("<routes><vType id='car'/></routes>", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"routes\.rou\.xml: not a SUMO network \(root element <routes>"):
        RoadNetwork.from_file(path)
    path.write_text("<net><edge id='x'>", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"routes\.rou\.xml: not a SUMO network \(XML parse error"):
        RoadNetwork.from_file(path)


def test_net_without_car_lanes(tmp_path):
    path = tmp_path / "walk.net.xml"
    path.write_text('<net><edge id="w"><lane id="w_0" index="0" allow="pedestrian" speed="1" '
                    'shape="0,0 10,0"/></edge></net>', encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"walk\.net\.xml: the SUMO network has no lane open to passenger cars"):
        RoadNetwork.from_file(path)
