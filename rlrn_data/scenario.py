"""Resolve ``--scenario`` (a registered name or any SUMO scenario folder) to its files."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import sumo_scenarios

from .errors import ScenarioError


@dataclass(frozen=True)
class Scenario:
    """A SUMO scenario: a folder holding one ``.sumocfg`` that names a net file."""

    name: str
    sumocfg: Path
    net_file: Path

    def describe(self) -> dict[str, str]:
        return {"name": self.name, "sumocfg": str(self.sumocfg), "net_file": str(self.net_file)}


def resolve_scenario(name_or_path: str) -> Scenario:
    """A registered name (``highway``, ``tiny``) or a folder / ``.sumocfg`` path."""
    candidate = Path(name_or_path)
    if name_or_path in sumo_scenarios.names():
        cfg = sumo_scenarios.sumocfg(name_or_path)
        name = name_or_path
    elif candidate.is_dir():
        cfgs = sorted(candidate.glob("*.sumocfg"))
        if len(cfgs) != 1:
            raise ScenarioError(f"scenario folder {candidate}: expected exactly one .sumocfg, found {len(cfgs)}")
        cfg, name = cfgs[0], candidate.name
    elif candidate.is_file() and candidate.suffix == ".sumocfg":
        cfg, name = candidate, candidate.parent.name
    else:
        raise ScenarioError(f"unknown scenario {name_or_path!r} (known: {', '.join(sumo_scenarios.names())}, "
                            f"or a folder holding one .sumocfg)")
    return Scenario(name=name, sumocfg=cfg.resolve(), net_file=_net_file(cfg))


def _net_file(cfg: Path) -> Path:
    try:
        root = ET.parse(cfg).getroot()
    except ET.ParseError as e:
        raise ScenarioError(f"{cfg}: not valid XML ({e})") from None
    node = root.find("./input/net-file")
    if node is None or not node.get("value"):
        raise ScenarioError(f"{cfg}: no <input><net-file value=...> entry")
    net = (cfg.parent / node.get("value").split(",")[0]).resolve()
    if not net.is_file():
        raise ScenarioError(f"{cfg}: net file {net} does not exist")
    return net
