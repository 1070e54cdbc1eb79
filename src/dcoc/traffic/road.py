"""The road of the traffic simulation: one straight edge with two lanes, written as SUMO plain XML (nodes and
edges) and converted by SUMO's own ``netconvert`` from the ``eclipse-sumo`` wheel (no SUMO_HOME needed)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from ..validation import check_int, check_number

__all__ = ["EDGE", "build_road", "sumo_binary"]

EDGE = "road"


def sumo_binary(name: str) -> str:
    """Path of a SUMO program (``netconvert``, ``sumo``) shipped by the ``eclipse-sumo`` package."""
    try:
        import sumo
    except ImportError as exc:  # pragma: no cover - the extra is installed by the test command
        raise ImportError("the traffic simulation needs SUMO: pip install 'dcoc[traffic]' (eclipse-sumo, libsumo)"
                          ) from exc
    path = Path(sumo.SUMO_HOME) / "bin" / name
    if not path.exists():
        raise FileNotFoundError(f"SUMO program {name!r} not found at {path}")
    return str(path)


def build_road(folder, length: float = 100_000.0, lanes: int = 2, speed_limit: float = 40.0) -> Path:
    """Write ``road.net.xml`` into ``folder``: a straight edge ``road`` of ``length`` metres with ``lanes`` lanes
    (lane 0 is the right lane) and ``speed_limit`` m/s, above every desired speed so that the cars' own maximum
    speeds govern."""
    check_number(length, "length", 0.0, low_inclusive=False)
    check_number(speed_limit, "speed_limit", 0.0, low_inclusive=False)
    check_int(lanes, "lanes", 1)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    nodes, edges, net = folder / "road.nod.xml", folder / "road.edg.xml", folder / "road.net.xml"
    nodes.write_text(f'<nodes>\n  <node id="start" x="0" y="0"/>\n  <node id="end" x="{float(length):.1f}" y="0"/>\n'
                     '</nodes>\n')
    edges.write_text(f'<edges>\n  <edge id="{EDGE}" from="start" to="end" numLanes="{int(lanes)}" '
                     f'speed="{float(speed_limit):.3f}"/>\n</edges>\n')
    cmd = [sumo_binary("netconvert"), "--node-files", str(nodes), "--edge-files", str(edges), "--output-file",
           str(net), "--no-turnarounds", "true", "--no-warnings", "true"]
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ})
    if done.returncode != 0 or not net.exists():
        raise RuntimeError(f"netconvert failed ({done.returncode}): {done.stderr.strip()[-500:]}")
    return net
