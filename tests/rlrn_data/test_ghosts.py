"""Ghost sampling: Gaussian statistics, placements, own kinematics, displaced copies."""

import numpy as np
import pytest

from rlrn_data.config import GhostConfig
from rlrn_data.geometry import heading_dir
from rlrn_data.ghosts import SceneContext, phantom_history, sample_ghosts

H, DT, R = 8, 0.2, 40.0
SUB = 2  # SUMO steps of 0.1 s per history interval


def _ctx(**kw):
    base = dict(
        ego_speed=25.0,
        context_heading=np.array([0.0, 0.1, -0.1, 0.2]),
        context_speed=np.array([25.0, 27.0, 23.0, 29.0]),
        neighbour_hist=np.zeros((0, H, 5)),
        neighbour_size=np.zeros((0, 2)),
        lane_points=np.zeros((0, 2)),
        lane_heading=np.zeros(0),
        path=np.stack([np.zeros(50), np.arange(50.0)], 1),
    )
    base.update(kw)
    return SceneContext(**base)


def _draw(cfg, ctx, n=4000, seed=0):
    return sample_ghosts(n, ctx, cfg, R, H, DT, (4.6, 1.9), np.random.default_rng(seed), substeps=SUB)


def test_speed_and_heading_means_match_scene_averages():
    cfg = GhostConfig(speed_sigma=3.0, heading_sigma=15.0)
    g = _draw(cfg, _ctx())
    speed = np.hypot(g.hist[:, -1, 2], g.hist[:, -1, 3])
    theta = g.hist[:, -1, 4]
    assert speed.mean() == pytest.approx(26.0, abs=0.2)  # mean of context speeds
    assert speed.std() == pytest.approx(3.0, abs=0.15)
    mean_heading = np.arctan2(np.sin([0.0, 0.1, -0.1, 0.2]).sum(), np.cos([0.0, 0.1, -0.1, 0.2]).sum())
    assert theta.mean() == pytest.approx(mean_heading, abs=0.02)
    assert theta.std() == pytest.approx(np.deg2rad(15.0), rel=0.06)


def test_uniform_placement_fills_the_annulus():
    g = _draw(GhostConfig(min_distance=5.0), _ctx())
    r = np.hypot(g.hist[:, -1, 0], g.hist[:, -1, 1])
    assert r.min() >= 5.0 and r.max() <= R
    # uniform over area: P(r < median) = 1/2 at median = sqrt((5^2 + 40^2) / 2)
    assert np.mean(r < np.sqrt((25 + 1600) / 2)) == pytest.approx(0.5, abs=0.03)
    assert set(g.placement) == {"uniform"} and set(g.kind) == {"phantom"}


def test_ahead_ghosts_lie_on_the_path_within_braking_distance():
    cfg = GhostConfig(placements=(("ahead", 1.0),), ahead_decel=4.5, lane_heading_sigma=0.0)
    g = _draw(cfg, _ctx(ego_speed=15.0), n=500)  # braking distance 25 m
    pos = g.hist[:, -1, :2]
    assert np.abs(pos[:, 0]).max() < 1e-9
    assert pos[:, 1].min() >= 5.0 and pos[:, 1].max() <= 25.0
    np.testing.assert_allclose(g.hist[:, -1, 4], 0.0, atol=1e-9)  # along the path


def test_lane_ghosts_sit_on_lane_points_heading_along_the_lane():
    pts = np.array([[3.2, 10.0], [-3.2, 20.0], [0.0, 2.0], [0.0, 60.0]])  # the last two out of range
    heading = np.array([0.05, -0.05, 0.0, 0.0])
    cfg = GhostConfig(placements=(("lane", 1.0),), lane_heading_sigma=0.0)
    g = _draw(cfg, _ctx(lane_points=pts, lane_heading=heading), n=200)
    pos = g.hist[:, -1, :2]
    idx = [int(np.argmin(np.linalg.norm(pts - p, axis=1))) for p in pos]
    assert set(idx) == {0, 1}
    np.testing.assert_allclose(g.hist[:, -1, 4], heading[idx], atol=1e-9)


def test_lane_placement_without_lanes_falls_back_to_uniform():
    g = _draw(GhostConfig(placements=(("lane", 1.0),)), _ctx(), n=10)
    assert set(g.placement) == {"uniform"}


def test_phantom_history_is_kinematically_consistent():
    hist = phantom_history(np.array([3.0, 12.0]), 0.2, 20.0, 1.0, 0.1, H, DT, substeps=1)
    assert hist.shape == (H, 5)
    np.testing.assert_allclose(hist[-1, :2], [3.0, 12.0])
    # one simulator step per interval: the position moves by the newer state's velocity (SUMO's Euler)
    np.testing.assert_allclose(np.diff(hist[:, :2], axis=0), hist[1:, 2:4] * DT, atol=1e-9)
    speed = np.hypot(hist[:, 2], hist[:, 3])
    np.testing.assert_allclose(np.diff(speed), 1.0 * DT, atol=1e-9)  # constant acceleration
    np.testing.assert_allclose(np.diff(hist[:, 4]), 0.1 * DT, atol=1e-9)  # constant yaw rate
    np.testing.assert_allclose(hist[:, 2:4], speed[:, None] * heading_dir(hist[:, 4]), atol=1e-9)


def step_speed_ratio(hist: np.ndarray) -> np.ndarray:
    """(v_new - mean speed over the interval) / (v_new - v_old) of each interval: 1/4 for SUMO's Euler
    update on two steps per interval, 1/2 for exact kinematics. Shapes: (..., h, 5) -> (..., h-1)."""
    speed = np.hypot(hist[..., 2], hist[..., 3])
    mean = np.linalg.norm(np.diff(hist[..., :2], axis=-2), axis=-1) / DT
    dv = np.diff(speed, axis=-1)
    return np.divide(speed[..., 1:] - mean, dv, out=np.full_like(dv, np.nan), where=dv != 0)


@pytest.mark.parametrize("accel", [1.5, -2.0])
def test_phantom_positions_relate_to_speeds_as_a_sumo_vehicle(accel):
    """Two 0.1 s steps per interval: a real car's mean speed is v_new - dv/4 (the exact integral
    would give dv/2, a difference a model could tell every accelerating phantom by)."""
    hist = phantom_history(np.array([0.0, 20.0]), 0.0, 20.0, accel, 0.0, H, DT, substeps=SUB)
    np.testing.assert_allclose(step_speed_ratio(hist), 0.25, atol=1e-9)


@pytest.mark.parametrize("substeps", [0, -1])
def test_phantom_history_needs_a_simulator_step(substeps):
    with pytest.raises(ValueError, match="at least one simulator step"):
        phantom_history(np.zeros(2), 0.0, 1.0, 0.0, 0.0, H, DT, substeps=substeps)


def test_phantom_never_drives_backwards():
    hist = phantom_history(np.zeros(2), 0.0, 1.0, 3.0, 0.0, H, DT, SUB)  # decelerating into t from the past
    assert (np.hypot(hist[:, 2], hist[:, 3]) >= 0).all()


def test_displaced_ghost_copies_a_neighbour_at_a_wrong_place():
    src = np.zeros((1, H, 5))
    src[0, :, 1] = np.linspace(-14.0, 0.0, H) + 8.0  # driving ahead, now at y = 8
    src[0, :, 3] = 10.0
    cfg = GhostConfig(kinds=(("displaced", 1.0),))
    g = _draw(cfg, _ctx(neighbour_hist=src, neighbour_size=np.array([[5.0, 2.0]])), n=20)
    assert set(g.kind) == {"displaced"}
    for hist in g.hist:
        np.testing.assert_allclose(np.diff(hist[:, :2], axis=0), np.diff(src[0, :, :2], axis=0))
        np.testing.assert_allclose(hist[:, 2:], src[0, :, 2:])
        assert not np.allclose(hist[-1, :2], src[0, -1, :2])
    np.testing.assert_allclose(g.size, [[5.0, 2.0]] * 20)


def test_displaced_without_neighbours_is_a_phantom():
    g = _draw(GhostConfig(kinds=(("displaced", 1.0),)), _ctx(), n=3)
    assert set(g.kind) == {"phantom"}


def test_same_seed_same_ghosts():
    a = _draw(GhostConfig(), _ctx(), n=5, seed=7)
    b = _draw(GhostConfig(), _ctx(), n=5, seed=7)
    np.testing.assert_array_equal(a.hist, b.hist)


def test_zero_ghosts():
    g = _draw(GhostConfig(), _ctx(), n=0)
    assert g.hist.shape == (0, H, 5)


def test_in_a_dataset_phantoms_and_real_cars_share_one_update(tiny_dataset):
    """On the tiny build's rows: accelerating real vehicles (SUMO) and phantoms (the generator) give the
    same step-speed ratio, so positions against speeds tell no ghost apart."""
    import glob

    import pyarrow.parquet as pq

    ratios = {"real": [], "phantom": []}
    for f in glob.glob(str(tiny_dataset / "data" / "*" / "*" / "*.parquet")):
        t = pq.read_table(f, columns=["agent_hist", "agent_ghost_kind"]).to_pylist()
        for row in t:
            for hist, kind in zip(row["agent_hist"][1:], row["agent_ghost_kind"][1:]):
                h = np.asarray(hist, np.float64)
                dv = np.diff(np.hypot(h[:, 2], h[:, 3]))
                ok = (np.hypot(h[1:, 2], h[1:, 3]) > 3.0) & (np.abs(dv) > 0.1)  # moving and changing speed
                if kind in ("", "phantom") and ok.any():
                    ratios["real" if kind == "" else "phantom"].extend(step_speed_ratio(h)[ok])
    assert len(ratios["real"]) > 20 and len(ratios["phantom"]) > 20
    for name, r in ratios.items():
        assert np.median(r) == pytest.approx(0.25, abs=0.02), name
