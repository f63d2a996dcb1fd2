"""rlrn_data.events: per-ego schedules, and braking leaders and cut-ins acting on the tiny scenario's traffic."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rlrn_data.egos import EgoDriver
from rlrn_data.config import EventConfig, get_preset
from rlrn_data.events import Events, schedule_seed
from rlrn_data.scenario import resolve_scenario
from rlrn_data.sim import Simulation

END = 60.0  # [s] of the tiny run


class _Clock:
    """The part of a Simulation that scheduling reads: the time, and no vehicle to act on."""

    def __init__(self):
        self.time = 0.0
        self.index = {}
        self.cfg = get_preset("tiny")

    def leader(self, vid, reach):
        return "", float("inf")

    def leaders_beside(self, vid, side):
        return []

    def lane_index(self, vid):
        return 0

    def speed_of(self, vid):
        return 20.0


def test_each_egos_schedule_depends_on_the_seed_its_kind_and_its_id_only():
    assert schedule_seed(1, "brake", "ego.3") == schedule_seed(1, "brake", "ego.3")
    assert len({tuple(schedule_seed(s, k, e)) for s in (1, 2) for k in ("brake", "cut_in") for e in ("a", "b")}) == 8
    cfg = EventConfig(brake_rate=0.1, cut_in_rate=0.1, retry=1.0)
    one, other = Events(cfg, 7, lambda v: True), Events(cfg, 7, lambda v: True)
    clock = _Clock()
    one.step(clock, ["ego.1", "ego.2"])
    other.step(clock, ["ego.2", "ego.9", "ego.1"])  # other egos, another order: the same schedule for ego.1
    for key in (("ego.1", "brake"), ("ego.1", "cut_in"), ("ego.2", "brake")):
        assert one._due[key] == other._due[key]
    while clock.time < 200.0:  # nothing to act on: every due event is dropped after `retry` seconds
        clock.time += 0.1
        one.step(clock, ["ego.1"])
    assert one.stats.triggered == {"brake": 0, "cut_in": 0} and one.stats.dropped["brake"] >= 5


def test_no_rate_no_event():
    ev = Events(EventConfig(brake_rate=0.0, cut_in_rate=0.0), 1, lambda v: True)
    ev.step(_Clock(), ["ego.1"])
    assert not ev._due


@pytest.fixture(scope="module")
def events_run():
    """40 s of the tiny scenario under the expert with frequent events; what each event did."""
    cfg = get_preset("tiny")
    cfg = dataclasses.replace(cfg, events=EventConfig(brake_rate=0.1, cut_in_rate=0.1, retry=5.0))
    seen = []
    with Simulation(resolve_scenario("tiny"), cfg, seed=3) as sim:
        driver = EgoDriver(sim, cfg)
        start = driver.events._start

        def spy(sim_, ego, kind, rng, now):
            before = set(driver.events._active)
            ok = start(sim_, ego, kind, rng, now)
            if ok:
                (vid,) = set(driver.events._active) - before
                a = driver.events._active[vid]
                seen.append({"kind": kind, "ego": ego, "vid": vid, "t": now, "speed": sim_.speed_of(vid),
                             "target": a.speed, "ego_lane": sim_.lane_index(ego), "until": a.until, "trace": []})
            return ok

        driver.events._start = spy
        while sim.time < END:
            sim.step(record=True)
            if sim.time < cfg.sim.expert_from:
                driver.egos()
                continue
            driver.drive()
            for e in seen:
                if e["vid"] in sim.index and sim.time - e["t"] < 8.0:
                    e["trace"].append((sim.time, sim.speed_of(e["vid"]), sim.lane_index(e["vid"])))
        stats = driver.events.stats
        types = {e["vid"]: sim.vtype(e["vid"]) for e in seen}
        collisions = sim.collisions
    return seen, stats, types, collisions


def test_events_act_on_background_vehicles_only_and_collide_with_nothing(events_run):
    seen, stats, types, collisions = events_run
    assert stats.triggered["brake"] >= 2 and stats.triggered["cut_in"] >= 1, stats
    assert set(types.values()) == {"basic"}  # never an ego
    assert collisions == 0


def test_a_braking_leader_brakes_hard_to_its_target_speed(events_run):
    seen, *_ = events_run
    brakes = [e for e in seen if e["kind"] == "brake" and e["until"] < END - 0.2]  # its braking ended within the run
    assert len(brakes) >= 2
    for e in brakes:
        t = np.array([x[0] for x in e["trace"]])
        v = np.array([x[1] for x in e["trace"]])
        assert e["target"] < e["speed"] * 0.46 + 1e-6
        done = t <= e["until"] + 0.11
        assert v[done][-1] == pytest.approx(e["target"], abs=0.6)  # at its target speed when the braking ends
        decel = -np.diff(v[done]) / np.diff(t[done])
        assert decel.max() >= 4.0  # hard: events.brake_decel is 4.5-7.5 m/s^2


def test_a_cutter_moves_into_the_egos_lane(events_run):
    seen, *_ = events_run
    cuts = [e for e in seen if e["kind"] == "cut_in"]
    assert cuts
    assert any(any(lane == e["ego_lane"] for _, _, lane in e["trace"]) for e in cuts)
