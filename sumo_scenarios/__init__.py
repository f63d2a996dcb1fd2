"""The SUMO scenarios the dataset is simulated in, looked up by name.

The paper drives 300 "basic" and 20 "behaviour" CARLA agents on Town04's highway loop; these
scenarios are a SUMO stand-in for it. Each folder holds the XML sources (``.nod/.edg/.con/.typ.xml``,
written by :mod:`sumo_scenarios.layout` from its parameters), the netconvert configuration
(``.netccfg``), the generated network (``.net.xml``, rebuilt by ``python -m sumo_scenarios.build``),
the vehicles (``.rou.xml``) and the ``.sumocfg`` that a collector starts.

Scenarios
---------
``highway``
    A Town04-like closed divided highway: an "egg"-shaped loop whose centreline is 3043 m long
    (east end R = 300 m; west end R = 150 m, limited to 100 km/h; a gentle S-bend of R = 1000 m on the
    north straight; 120 km/h elsewhere). Two one-way carriageways of 3 lanes (3.5 m) with a 4 m median:
    ``A`` counter-clockwise outside (one lap 3.05 km), ``B`` clockwise inside (2.95 km). Each
    carriageway has two interchanges: a 120 m deceleration lane, a one-lane off-ramp (60 km/h), a
    140 m local road (50 km/h), a one-lane on-ramp and a 200 m acceleration lane that ends. The local
    road leads back to the highway, so the population stays 320: 300 ``basic`` (ids ``bg.<k>``) and
    20 ``behaviour`` (``ego.<k>``), all departing at t = 0 spread along both carriageways (all
    inserted by t = 6 s). Routes are one lap repeated 1000 times: ``A_main``, ``A_via1``, ``A_via2``,
    ``A_via12`` and the same for ``B``; on each carriageway 20 % of the basic and 60 % of the
    behaviour vehicles take one or both interchanges on every lap, so merges never stop.
``tiny``
    The same design shrunk for the unit tests: a 695 m centreline (R = 80 m / 50 m, 80 km/h; laps of
    0.72 km and 0.65 km), 3 lanes per carriageway, one interchange on ``A``, 40 ``basic`` + 6
    ``behaviour`` vehicles inserted within 1 s — dense enough that an ego has 3 or more others within
    40 m in about 9 scenes out of 10. 60 s simulated take about 0.3 s.

vTypes
------
``basic``
    The background traffic (the paper's basic agents): passenger cars 4.6 x 1.9 m, SUMO's default
    Krauss car-following with driver imperfection (sigma 0.5) and LC2013 lane changing, with
    heterogeneous desired speeds (``speedFactor="normc(1,0.1,0.2,2)"``) so that vehicles overtake.
``behaviour``
    The egos (the paper's behaviour agents), whose controls become the labels: IDM car-following
    (smooth accelerations without random dawdling, so throttle and brake follow the traffic, not
    noise), a slightly higher desired speed (``normc(1.1,0.05,0.9,1.3)``) and more active lane changing
    (``lcSpeedGain=2``, ``lcKeepRight=2``, ``lcAssertive=1.5``), so that ego headings change both in the
    curves and during lane changes (continuous lane changes of 3 s, ``lanechange.duration``).

This package imports neither ``rlrn_data`` nor ``rlrn_model``: data flows sumo_scenarios -> rlrn_data
-> rlrn_model.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["SCENARIO_ROOT", "names", "sumocfg"]

SCENARIO_ROOT = Path(__file__).resolve().parent


def names() -> list[str]:
    """Registered scenarios: the sub-folders that hold exactly one ``.sumocfg`` (sorted)."""
    return sorted(p.name for p in SCENARIO_ROOT.iterdir()
                  if p.is_dir() and len(list(p.glob("*.sumocfg"))) == 1)


def sumocfg(name: str) -> Path:
    """The ``.sumocfg`` of the registered scenario ``name``.

    Raises ``KeyError("unknown scenario 'x' (known: highway, tiny)")`` for any other name.
    """
    if name not in names():
        raise KeyError(f"unknown scenario {name!r} (known: {', '.join(names())})")
    (cfg,) = (SCENARIO_ROOT / name).glob("*.sumocfg")
    return cfg
