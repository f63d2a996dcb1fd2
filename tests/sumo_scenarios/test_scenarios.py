"""The SUMO scenarios: committed files match their sources, the registry, and that they drive."""

from __future__ import annotations

import contextlib
import io
import math
import subprocess
import sys
from collections import deque

import pytest

import sumo_scenarios
from sumo_scenarios import build, layout


def _libsumo():
    with contextlib.redirect_stdout(io.StringIO()):  # libsumo's banner about pyarrow's version
        import libsumo
    return libsumo


@pytest.fixture(scope="module")
def netconvert():
    return build.find_netconvert()  # eclipse-sumo is a dev dependency: missing netconvert fails


# -- committed files ----------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(layout.LAYOUTS))
def test_committed_sources_match_layout(name):
    assert layout.stale_sources(layout.LAYOUTS[name]) == []


@pytest.mark.parametrize("name", ["highway", "tiny"])
def test_committed_net_matches_sources(name, netconvert):
    assert build.check_net(name, netconvert), f"run python -m sumo_scenarios.build {name}"


def test_netconvert_is_deterministic(tmp_path, netconvert):
    a = build.build_net("tiny", tmp_path / "a.net.xml", netconvert)
    b = build.build_net("tiny", tmp_path / "b.net.xml", netconvert)
    assert build.net_body(a) == build.net_body(b)


def test_check_net_sees_a_changed_net(tmp_path, netconvert):
    net = tmp_path / "tiny.net.xml"
    text = build.committed_net("tiny").read_text(encoding="utf-8")
    net.write_text(text.replace('speed="22.22"', 'speed="22.00"', 1), encoding="utf-8")
    assert not build.check_net("tiny", netconvert, net)
    assert not build.check_net("tiny", netconvert, tmp_path / "missing.net.xml")


# -- registry -----------------------------------------------------------------------------------

def test_registry_lists_both_scenarios():
    assert {"highway", "tiny"} <= set(sumo_scenarios.names())
    for name in ("highway", "tiny"):
        cfg = sumo_scenarios.sumocfg(name)
        assert cfg.is_file() and cfg.suffix == ".sumocfg" and cfg.parent == sumo_scenarios.SCENARIO_ROOT / name


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(KeyError, match=r"unknown scenario 'nope' \(known: highway, tiny\)"):
        sumo_scenarios.sumocfg("nope")


def test_package_does_not_import_downstream():
    code = ("import sys, sumo_scenarios, sumo_scenarios.build, sumo_scenarios.layout; "
            "print(sorted(m for m in sys.modules if m.startswith(('rlrn_data', 'rlrn_model'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"  # only rlrn_common, the shared helpers below every package


# -- the tiny scenario drives -------------------------------------------------------------------

def _run(ls, name: str, seconds: float, every: int = 10):
    """Run a scenario; sample every ``every`` steps. Returns per-sample dicts and totals."""
    ls.start(["sumo", "-c", str(sumo_scenarios.sumocfg(name)), "--no-warnings", "true"])
    samples, teleports, collisions = [], 0, 0
    try:
        for k in range(int(round(seconds / 0.1))):
            ls.simulationStep()
            teleports += ls.simulation.getStartingTeleportNumber()
            collisions += len(ls.simulation.getCollisions())
            if k % every == 0:
                ids = ls.vehicle.getIDList()
                samples.append({
                    "t": ls.simulation.getTime(),
                    "expected": ls.simulation.getMinExpectedNumber(),
                    "vtype": {v: ls.vehicle.getTypeID(v) for v in ids},
                    "pos": {v: ls.vehicle.getPosition(v) for v in ids},
                    "speed": {v: ls.vehicle.getSpeed(v) for v in ids},
                    "angle": {v: ls.vehicle.getAngle(v) for v in ids},
                    "lane": {v: ls.vehicle.getLaneID(v) for v in ids},
                })
    finally:
        ls.close()
    return samples, teleports, collisions


@pytest.fixture(scope="module")
def tiny_run():
    return _run(_libsumo(), "tiny", 60.0)


def test_tiny_keeps_its_vehicles_without_teleports(tiny_run):
    samples, teleports, collisions = tiny_run
    assert teleports == 0 and collisions == 0
    settled = [s for s in samples if s["t"] >= 5.0]
    assert settled and all(len(s["vtype"]) == 46 and s["expected"] == 46 for s in settled)
    vtype = settled[-1]["vtype"]
    assert sorted(v for v, t in vtype.items() if t == "basic") == sorted(f"bg.{k}" for k in range(40))
    assert sorted(v for v, t in vtype.items() if t == "behaviour") == sorted(f"ego.{k}" for k in range(6))


def test_tiny_traffic_flows_and_egos_have_neighbours(tiny_run):
    samples = [s for s in tiny_run[0] if s["t"] >= 10.0]
    speeds = [v for s in samples for v in s["speed"].values()]
    assert sum(speeds) / len(speeds) > 15.0  # [m/s]; the limit is 22.22
    counts = [sum(1 for o, q in s["pos"].items() if o != e and math.dist(q, p) <= 40.0)
              for s in samples for e, p in s["pos"].items() if e.startswith("ego.")]
    assert sum(c >= 3 for c in counts) / len(counts) > 0.7


def test_tiny_egos_turn_in_the_curves_and_use_the_ramp(tiny_run):
    samples = tiny_run[0]
    rates = []
    for a, b in zip(samples, samples[1:]):
        dt = b["t"] - a["t"]
        for v in a["angle"]:
            if v.startswith("ego.") and v in b["angle"]:
                rates.append(abs(math.radians((b["angle"][v] - a["angle"][v] + 180) % 360 - 180)) / dt)
    assert max(rates) > 0.2  # [rad/s]: about speed / 50 m on the tight end
    lanes = {lane for s in samples for lane in s["lane"].values()}
    assert {"A_off1_0", "A_local1_0", "A_on1_0"} <= lanes


def test_libsumo_restarts_reproducibly():
    ls = _libsumo()
    first = _run(ls, "tiny", 5.0, every=49)[0][-1]["pos"]
    second = _run(ls, "tiny", 5.0, every=49)[0][-1]["pos"]
    assert first.keys() == second.keys()
    assert all(first[v] == pytest.approx(second[v]) for v in first)


# -- the highway's structure --------------------------------------------------------------------

@pytest.fixture(scope="module")
def highway_net():
    import sumolib

    return sumolib.net.readNet(str(build.committed_net("highway")), withInternal=False)


def _reachable(edge):
    seen, todo = {edge.getID()}, deque([edge])
    while todo:
        for nxt in todo.popleft().getOutgoing():
            if nxt.getID() not in seen:
                seen.add(nxt.getID())
                todo.append(nxt)
    return seen


def test_highway_carriageways_have_three_lanes_and_loop(highway_net):
    main = [e for e in highway_net.getEdges() if e.getType() == "highway"]
    assert main and all(e.getLaneNumber() >= 3 for e in main)
    for cw in ("A", "B"):
        edges = [e for e in main if e.getID().startswith(cw)]
        # following the mainline from its first edge comes back to it through every edge once
        e, lap, length = edges[0], [], 0.0
        while True:
            lap.append(e.getID())
            length += e.getLength()
            (e,) = [o for o in e.getOutgoing() if o.getType() == "highway"]
            if e.getID() == lap[0]:
                break
            assert e.getID() not in lap
        assert sorted(lap) == sorted(x.getID() for x in edges)
        assert 2800.0 < length < 3300.0  # [m] one lap
        # every edge of the carriageway (ramps and local roads included) reaches all the others
        everything = {x.getID() for x in highway_net.getEdges() if x.getID().startswith(cw)}
        assert all(_reachable(highway_net.getEdge(x)) >= everything for x in everything)
    assert not (_reachable(highway_net.getEdge("A0")) & {e.getID() for e in main if e.getID().startswith("B")})


def test_highway_has_two_on_ramps_and_two_off_ramps(highway_net):
    merges = [n for n in highway_net.getNodes() if len(n.getIncoming()) >= 2 and len(n.getOutgoing()) == 1]
    diverges = [n for n in highway_net.getNodes() if len(n.getIncoming()) == 1 and len(n.getOutgoing()) >= 2]
    assert len(merges) >= 2 and len(diverges) >= 2
    for n in merges:  # a one-lane ramp joins onto an acceleration lane of the highway
        (out,) = n.getOutgoing()
        assert {e.getType() for e in n.getIncoming()} == {"highway", "ramp"}
        assert out.getLaneNumber() == max(e.getLaneNumber() for e in n.getIncoming()) + 1
    for n in diverges:
        assert {e.getType() for e in n.getOutgoing()} == {"highway", "ramp"}
    for e in highway_net.getEdges():
        lo, hi = {"highway": (27.7, 33.4), "ramp": (16.6, 16.7), "local": (8.0, 16.7)}[e.getType()]
        assert lo <= e.getSpeed() <= hi, e.getID()
