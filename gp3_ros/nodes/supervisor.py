"""Supervision of the stack's node processes, as launch_ros does it (no rclpy here).

A :class:`Supervisor` owns one process per node. :meth:`Supervisor.poll` (called every 0.1 s by
the launcher) notices an exit at once, says so on stderr (node, exit code or signal, sim time and
wall time), appends it to ``node_events`` (kept in ``<run_dir>/node_events.json``, rewritten
atomically after every event) and starts the node again after ``respawn_delay`` when its
``respawn`` is on (config/nodes.yaml, the same two settings as launch_ros's ``Node``). Exits after
:meth:`Supervisor.stop` began are the run's end, not events.
"""

from __future__ import annotations

import datetime as _dt
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from gp3_ros.core.files import write_json_atomic


@dataclass(frozen=True)
class RespawnPolicy:
    respawn: bool = False
    respawn_delay: float = 1.0


def exit_description(code: int | None) -> tuple[int | None, str | None, str]:
    """(exit code, signal name, words) of a Popen returncode (negative: killed by a signal)."""
    if code is None:
        return None, None, "running"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return None, name, f"killed by {name}"
    return code, None, f"exit code {code}"


def wall_time_iso(t: float | None = None) -> str:
    return _dt.datetime.fromtimestamp(time.time() if t is None else t,
                                      _dt.timezone.utc).isoformat(timespec="milliseconds")


class Supervisor:
    """Start, watch and respawn node processes (see the module docstring).

    ``start(name, restart)`` starts one node and returns an object with ``proc`` (a Popen) and
    ``name``; ``sim_time()`` gives the run's sim time in seconds (None before the world started);
    ``say(line)`` reports (stderr); ``clock`` is monotonic seconds (tests pass their own)."""

    def __init__(self, policies: dict[str, RespawnPolicy], start: Callable[[str, bool], object],
                 sim_time: Callable[[], float | None] = lambda: None,
                 say: Callable[[str], None] = lambda line: None,
                 events_path: Path | None = None, clock: Callable[[], float] = time.monotonic,
                 ends_run: str | None = None):
        self.policies = dict(policies)
        self._start = start
        self._sim_time = sim_time
        self._say = say
        self.events_path = events_path
        self._clock = clock
        self.t0 = clock()
        self.nodes: dict[str, object] = {}
        self.events: list[dict] = []
        self.restarts: dict[str, int] = {}
        self._due: dict[str, float] = {}  # name -> monotonic time of its respawn
        self._handled: set[int] = set()  # pids whose exit is recorded
        self.stopping = False
        self.ends_run = ends_run  # the node whose clean exit (code 0) is the run's end

    # ------------------------------------------------------------------ life
    def start(self, name: str) -> object:
        node = self._start(name, False)
        self.nodes[name] = node
        return node

    def alive(self, name: str) -> bool:
        n = self.nodes.get(name)
        return n is not None and n.proc.poll() is None

    def poll(self) -> list[dict]:
        """Handle exits and due respawns; return the events of this call."""
        now = self._clock()
        new = []
        for name, node in list(self.nodes.items()):
            if self.stopping or node.proc.pid in self._handled or node.proc.poll() is None:
                continue
            self._handled.add(node.proc.pid)
            if name == self.ends_run and node.proc.returncode == 0:
                continue
            new.append(self._exited(name, node, now))
        for name, when in list(self._due.items()):
            if self.stopping:
                break
            if now >= when:
                del self._due[name]
                self.restarts[name] = self.restarts.get(name, 0) + 1
                self.nodes[name] = node = self._start(name, True)
                new.append(self._record({
                    "node": name, "event": "respawned", "pid": node.proc.pid,
                    "restart": self.restarts[name]}, now,
                    f"{name} started again (restart {self.restarts[name]}, pid {node.proc.pid})"))
        return new

    def _exited(self, name: str, node, now: float) -> dict:
        code, sig, words = exit_description(node.proc.returncode)
        pol = self.policies.get(name, RespawnPolicy())
        # a bad parameter (exit code 2) does not go away by starting again
        respawn = pol.respawn and code != 2
        if respawn:
            self._due[name] = now + pol.respawn_delay
        then = f"respawning in {pol.respawn_delay:g} s" if respawn else "not respawned"
        return self._record({"node": name, "event": "exited", "pid": node.proc.pid,
                             "exit_code": code, "signal": sig, "respawn": respawn}, now,
                            f"{name} (pid {node.proc.pid}) {words}; {then}")

    def _record(self, event: dict, now: float, words: str) -> dict:
        sim = self._sim_time()
        event.update(sim_time_s=None if sim is None else round(sim, 3),
                     wall_time=wall_time_iso(), run_time_s=round(now - self.t0, 3))
        where = f"sim {sim:.1f} s" if sim is not None else "before the world started"
        self._say(f"gp3 stack: {words} ({where}, {event['wall_time']}, "
                  f"{event['run_time_s']:.1f} s into the run)")
        self.add_event(event)
        return event

    def add_event(self, event: dict) -> None:
        self.events.append(event)
        if self.events_path is not None:
            write_json_atomic(self.events_path, self.events)

    def stop(self) -> None:
        """From now on exits are the end of the run: no event, no respawn."""
        if not self.stopping:
            self.alive_at_stop = {n: self.alive(n) for n in self.nodes}
        self.stopping = True
        self._due.clear()

    def exits_of(self, name: str) -> list[dict]:
        return [e for e in self.events if e["node"] == name and e["event"] == "exited"]

    def down_at_end(self) -> list[str]:
        """Nodes that exited during the run and were not running when it ended (when
        :meth:`stop` was called, or now)."""
        alive = getattr(self, "alive_at_stop", None) or {n: self.alive(n) for n in self.nodes}
        return [n for n in self.nodes if self.exits_of(n) and not alive.get(n)]
