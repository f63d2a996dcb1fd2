"""Regenerate (or check) the committed ``.net.xml`` of every scenario with netconvert.

``python -m sumo_scenarios.build`` runs ``netconvert -c <name>.netccfg`` for each registered
scenario; ``--check`` builds into a temporary folder instead and exits 1 if a committed net differs
from what its sources give (the XML comment at the top, which holds netconvert's version, the date
and the configuration, is ignored).

netconvert always runs in a temporary copy of the scenario's inputs, so the configuration recorded
in the net's header comment holds the same relative paths whatever the destination; the result
is written into place atomically (``rlrn_common.files.write_atomic``).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from rlrn_common.files import write_atomic

from . import SCENARIO_ROOT, names

_HEADER = re.compile(r"<!--\s*generated on .*?-->", re.S)


class NetconvertNotFound(RuntimeError):
    pass


def find_netconvert() -> Path:
    """netconvert next to the running Python, else on PATH, else in the ``sumo`` (eclipse-sumo) package."""
    exe = "netconvert.exe" if os.name == "nt" else "netconvert"
    beside = Path(sys.executable).parent / exe
    if beside.is_file():
        return beside
    found = shutil.which("netconvert")
    if found:
        return Path(found)
    try:
        import sumo  # noqa: PLC0415 - the eclipse-sumo wheel

        in_package = Path(sumo.SUMO_HOME) / "bin" / exe
        if in_package.is_file():
            return in_package
    except ImportError:
        pass
    raise NetconvertNotFound("netconvert not found (next to the Python interpreter, on PATH, or in the "
                             "eclipse-sumo package); install it with `pip install eclipse-sumo`")


def netccfg(name: str) -> Path:
    """The netconvert configuration of a registered scenario."""
    if name not in names():
        raise KeyError(f"unknown scenario {name!r} (known: {', '.join(names())})")
    cfgs = sorted((SCENARIO_ROOT / name).glob("*.netccfg"))
    if len(cfgs) != 1:
        raise FileNotFoundError(f"{SCENARIO_ROOT / name}: expected one .netccfg, found {len(cfgs)}")
    return cfgs[0]


def committed_net(name: str) -> Path:
    """The ``.net.xml`` that the scenario's netccfg writes (its ``output-file``)."""
    cfg = netccfg(name)
    out = ET.parse(cfg).getroot().find("./output/output-file")
    if out is None or not out.get("value"):
        raise ValueError(f"{cfg}: no <output><output-file value=...> entry")
    return cfg.parent / out.get("value")


def _inputs(cfg: Path) -> list[Path]:
    """Every file named in the netccfg's <input> section."""
    section = ET.parse(cfg).getroot().find("./input")
    files = []
    for entry in section if section is not None else []:
        for value in (entry.get("value") or "").split(","):
            if value.strip():
                files.append(cfg.parent / value.strip())
    return files


def build_net(name: str, out_path: Path | str | None = None, netconvert: Path | None = None) -> Path:
    """Run netconvert on the scenario's sources; write the net to ``out_path`` (default: the committed one)."""
    cfg = netccfg(name)
    target = Path(out_path) if out_path is not None else committed_net(name)
    exe = netconvert or find_netconvert()
    with tempfile.TemporaryDirectory(prefix=f"netconvert-{name}-") as tmp:
        work = Path(tmp)
        for src in [cfg, *_inputs(cfg)]:
            rel = src.relative_to(cfg.parent)
            (work / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, work / rel)
        proc = subprocess.run([str(exe), "-c", cfg.name], cwd=work, capture_output=True, text=True)
        built = work / committed_net(name).relative_to(cfg.parent)
        if proc.returncode != 0 or not built.is_file():
            detail = (proc.stderr or proc.stdout).strip().splitlines()
            raise RuntimeError(f"netconvert failed on {cfg} (exit {proc.returncode}): "
                               f"{detail[-1] if detail else 'no output'}")
        target.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(target, built.read_bytes())
    return target


def net_body(path: Path | str) -> str:
    """A net's text without netconvert's header comment (version, date, configuration)."""
    return _HEADER.sub("", Path(path).read_text(encoding="utf-8"), count=1)


def check_net(name: str, netconvert: Path | None = None, net: Path | str | None = None) -> bool:
    """Whether ``net`` (default: the committed one) equals a fresh build from the sources.

    netconvert's header comment (version, date, configuration) is ignored.
    """
    committed = Path(net) if net is not None else committed_net(name)
    if not committed.is_file():
        return False
    with tempfile.TemporaryDirectory(prefix=f"check-{name}-") as tmp:
        fresh = build_net(name, Path(tmp) / committed.name, netconvert)
        return net_body(fresh) == net_body(committed)


def main(argv: list[str] | None = None) -> int:
    known = names()
    p = argparse.ArgumentParser(
        prog="python -m sumo_scenarios.build",
        description="Regenerate the committed .net.xml of the SUMO scenarios by running netconvert on each "
                    "scenario's .netccfg (sources: .nod/.edg/.con/.typ.xml).",
        epilog="netconvert is looked up next to the Python interpreter, then on PATH, then in the "
               "eclipse-sumo package. Exit status: 0 ok, 1 a committed net is out of date (--check), "
               "2 netconvert missing or failing.")
    p.add_argument("names", nargs="*", metavar="NAME",
                   help=f"scenarios to build (default: all of {', '.join(known)})")
    p.add_argument("--check", action="store_true",
                   help="build into a temporary folder and exit 1 if a committed net differs from it")
    args = p.parse_args(argv)
    for name in args.names:
        if name not in known:
            p.error(f"unknown scenario {name!r} (known: {', '.join(known)})")
    try:
        exe = find_netconvert()
        for name in args.names or known:
            if args.check:
                if not check_net(name, exe):
                    net = committed_net(name).relative_to(SCENARIO_ROOT.parent)
                    print(f"{name}: {net} is out of date with its sources; "
                          f"run python -m sumo_scenarios.build {name}", file=sys.stderr)
                    return 1
                print(f"{name}: net up to date")
            else:
                out = build_net(name, netconvert=exe)
                print(f"{name}: wrote {out.relative_to(SCENARIO_ROOT.parent)}")
    except (NetconvertNotFound, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
