"""The checks a user's network passes before libsumo starts, and how the rules drive each of
SUMO's junction types.

libsumo stops (or, for some broken connections, crashes the process) on what SUMO itself
rejects, and a crash says nothing, so :class:`NetChecks` repeats SUMO's load-time checks of
connections, lanes and signal programs while :func:`gp3_ros.world.network.net_stats` streams the
file, and :func:`probe_with_sumo` then loads the network once with the SUMO binary in a
subprocess. A network is refused only for what SUMO refuses (the message says ``SUMO refuses
it``) or what the rules cannot drive (``the rules cannot drive it``: no lane for cars).

Every junction type of SUMO's network format is driven by the rules as SUMO drives it
(:data:`JUNCTION_HANDLING`, listed per network by ``gp3 towns --net PATH --json``). Rail
crossings and rail signals have no ``<tlLogic>`` in the file: SUMO builds their programs when it
loads the network, and the rail tracks' links carry ``linkIndex="-1"``.
"""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_json_atomic
from gp3_ros.core.paths import cache_dir
from gp3_ros.world.sumo_tools import sumo_env, sumo_home

#: Junction types whose signal program SUMO builds itself at load time (no ``<tlLogic>``).
SUMO_BUILT_PROGRAMS = ("rail_crossing", "rail_signal")

#: How the rules drive each junction type of SUMO's network format (as SUMO's own driver does).
JUNCTION_HANDLING: dict[str, str] = {
    "priority": "right of way by road priority: minor links (m) yield to the major ones "
                "(v_assigned waits for conflicting traffic, SUMO's junction logic)",
    "traffic_light": "signal: one light line per link, coloured from SUMO's program; entering "
                     "on r/R/u is red_light",
    "traffic_light_unregulated": "signal without conflict rules: light lines as traffic_light; "
                                 "SUMO's drivers do not yield inside, collisions are charged "
                                 "as anywhere",
    "traffic_light_right_on_red": "signal: light lines as traffic_light; a link showing 's' "
                                  "(turn on red) is a stop line: entered without a stop is "
                                  "stop_sign",
    "rail_crossing": "SUMO's crossing program: each road link is a light line, red while a "
                     "train closes the crossing (open without trains); rail links not routed",
    "rail_signal": "SUMO's rail signal program: rail links only (not routed); a road link "
                   "through it would be a light line",
    "allway_stop": "stop line on every approach (link state w): entered without a stop is "
                   "stop_sign; then yield as SUMO decides",
    "priority_stop": "stop line on the minor approaches (s): entered without a stop is "
                     "stop_sign; the major links drive through",
    "right_before_left": "yield to the right (link state =): v_assigned waits for "
                         "conflicting traffic as SUMO's junction logic says",
    "left_before_right": "yield to the left (link state =): v_assigned waits for "
                         "conflicting traffic as SUMO's junction logic says",
    "unregulated": "no right of way: nobody yields (SUMO checks no collisions inside); "
                   "collisions are charged as anywhere",
    "zipper": "merge taking turns (link state Z): v_assigned yields to the merging lane as "
              "SUMO's junction logic says",
    "dead_end": "end of a road: routes end before it (an open network ends the episode there)",
    "internal": "a waiting point inside a junction (left turns): part of its junction's links",
    "district": "a traffic-assignment zone node: SUMO ignores its junction logic, its links "
                "drive as unregulated",
}


def junction_handling(types: dict[str, int]) -> list[dict]:
    """``[{type, count, handled, how}]`` for the junction types of one network (by count)."""
    return [{"type": t, "count": n, "handled": t in JUNCTION_HANDLING,
             "how": JUNCTION_HANDLING.get(t, "not a SUMO junction type: SUMO refuses it")}
            for t, n in sorted(types.items(), key=lambda kv: (-kv[1], kv[0]))]


class NetChecks:
    """SUMO's load-time checks of connections, lanes, signal programs and junction types,
    collected while :func:`gp3_ros.world.network.net_stats` streams the file."""

    def __init__(self) -> None:
        self.lanes: dict[str, int] = {}  # edge -> number of lanes
        self.lane_ids: set[str] = set()
        self.internal: set[str] = set()  # internal edge ids
        self.conns: list[tuple[str, str, str, str, str, str, str]] = []
        self.tls: dict[str, int] = {}  # tlLogic id -> state length
        self.junction_types: dict[str, str] = {}  # junction id -> type
        self.problems: list[str] = []

    def edge(self, el: ET.Element) -> None:
        eid = el.get("id", "")
        lanes = el.findall("lane")
        self.lanes[eid] = len(lanes)
        if el.get("function") == "internal":
            self.internal.add(eid)
        for ln in lanes:
            lid = ln.get("id", "")
            self.lane_ids.add(lid)
            pts = ln.get("shape", "").split()
            if len(pts) < 2:
                self.problems.append(f"lane {lid} has a broken shape ({len(pts)} point(s))")

    def junction(self, el: ET.Element) -> None:
        jid, kind = el.get("id", ""), el.get("type", "")
        self.junction_types[jid] = kind
        if kind not in JUNCTION_HANDLING:
            self.problems.append(f"junction {jid} has type {kind!r}, not a SUMO junction type")

    def connection(self, el: ET.Element) -> None:
        self.conns.append(tuple(el.get(k, "") for k in ("from", "to", "fromLane", "toLane",
                                                        "via", "tl", "linkIndex")))

    def tl_logic(self, el: ET.Element) -> None:
        states = [ph.get("state", "") for ph in el.findall("phase")]
        if states:
            self.tls[el.get("id", "")] = min(len(x) for x in states)

    def _signal_problem(self, tls: str, link: str) -> str:
        """What SUMO would refuse about a link controlled by ``tls`` ('' for nothing)."""
        if tls not in self.tls:
            if self.junction_types.get(tls) in SUMO_BUILT_PROGRAMS:
                return ""  # SUMO builds the program; rail links carry linkIndex -1
            return f"traffic light {tls!r} has no program"
        if not link.isdigit() or int(link) >= self.tls[tls]:
            return f"linkIndex {link!r} outside the {self.tls[tls]} links of traffic light {tls!r}"
        return ""

    def finish(self, net_path: Path) -> None:
        leaving: set[str] = set()
        for frm, to, fl, tl_, via, tls, link in self.conns:
            what = f"connection {frm} -> {to}"
            if frm not in self.lanes:
                self.problems.append(f"{what}: unknown from-edge {frm!r}")
                continue
            if to not in self.lanes:
                self.problems.append(f"{what}: unknown to-edge {to!r}")
                continue
            leaving.add(frm)
            for key, idx, edge in (("fromLane", fl, frm), ("toLane", tl_, to)):
                if not idx.lstrip("-").isdigit() or not 0 <= int(idx) < self.lanes[edge]:
                    self.problems.append(f"{what}: {key} {idx!r} but {edge} has "
                                         f"{self.lanes[edge]} lane(s)")
            if via and via not in self.lane_ids:
                self.problems.append(f"{what}: via-lane {via!r} does not exist")
            if tls:
                problem = self._signal_problem(tls, link)
                if problem:
                    self.problems.append(f"{what}: {problem}")
        for eid in sorted(self.internal - leaving):
            self.problems.append(f"internal edge {eid} leads nowhere (no connection from it)")
        if self.problems:
            more = f" (and {len(self.problems) - 1} more)" if len(self.problems) > 1 else ""
            raise InputError(f"network {net_path}: SUMO refuses it: {self.problems[0]}{more}")


def probe_with_sumo(path: Path, sha: str) -> None:
    """Load the network once with the SUMO binary (a subprocess, so a crash cannot take this
    process with it) and turn its first error, or a crash, into one line. Cached per net hash."""
    ok = cache_dir() / "net_checks" / f"{sha[:24]}.ok"
    if ok.is_file():
        return
    args = [str(sumo_home() / "bin" / "sumo"), "-n", str(path), "--begin", "0", "--end", "1",
            "--no-step-log", "--no-warnings"]
    try:
        res = subprocess.run(args, env=sumo_env(), capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        raise InputError(f"network {path}: SUMO did not load it within 300 s") from None
    if res.returncode != 0:
        lines = [l.strip() for l in (res.stderr + res.stdout).splitlines() if l.strip()]
        err = next((l for l in lines if l.startswith("Error")), lines[-1] if lines else "")
        how = (f"SUMO crashed loading it (signal {-res.returncode})" if res.returncode < 0
               else "SUMO rejects it")
        raise InputError(f"network {path}: {how}: {err or 'no message'}")
    write_json_atomic(ok, {"net": str(path)}, indent=None)
