"""Driving metrics with the CARLA Leaderboard 1.0 / NoCrash conventions.

One :class:`RouteRecord` per mission route (the world fills it when the route ends: arrival,
infraction, or time-out), then:

- ``route_completion`` RC in [0, 1]: fraction of the route length covered
  (``RouteRecord.completion``).
- ``penalty_factor`` P: product over the route's infractions of collision_pedestrian 0.50,
  collision_vehicle 0.60, collision_layout 0.65, red_light 0.70, stop_sign 0.80.
  route_deviation, wrong_way and blocked carry no multiplier (1.0): like the Leaderboard 1.0's
  route deviation and agent-blocked events they end the route, and RC then carries the loss.
- ``driving_score`` = RC x P.
- ``success`` = the route was completed (``completed``: progress >= 0.99) with no collision of any
  kind (NoCrash); other infractions do not void it (NoCrash counts collisions only).
- ``end_reach`` = 1 if the destination was reached (``completed``) whatever happened, else 0.
- ``vehicle_halts``: times the ego came to a halt behind a vehicle in its route corridor
  (``InfractionMonitor.counters["vehicle_halts"]``); blocked events are counted separately.
- ``lights_met`` / ``lights_passed``: signalised stop lines crossed / crossed without violation.

``aggregate(records)``: means over routes of success, driving score, RC, end reach and P; per-km
infraction rates ``<kind>_per_km`` = total count / total km driven (at least 1 m, so an empty run
gives 0 for zero counts instead of a division by zero); ``vehicle_halts``, ``lights_met`` and
``lights_passed`` as means per route; ``n_routes``; ``km_driven``.

``aggregate_seeds(records_by_seed)``: the evaluation suites' figure: :func:`aggregate` per seed,
then the mean and the sample standard deviation over seeds of every aggregate key (``std`` 0 with
one seed), as the paper reports its tables (mean over 5 seeds).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from io import StringIO

import numpy as np

from gp3_ros.rules.infractions import COLLISION_KINDS, INFRACTION_KINDS, Infraction

PENALTIES = {"collision_pedestrian": 0.50, "collision_vehicle": 0.60, "collision_layout": 0.65,
             "red_light": 0.70, "stop_sign": 0.80}
SHORT = {"collision_vehicle": "veh", "collision_pedestrian": "ped", "collision_layout": "layout",
         "red_light": "red", "stop_sign": "stop", "route_deviation": "dev", "wrong_way": "wrong",
         "blocked": "blocked"}
COMPLETED_FRACTION = 0.99
_MIN_KM = 1e-3


@dataclass
class RouteRecord:
    route_length_m: float
    distance_driven_m: float
    completion: float  # 0..1
    infractions: list = field(default_factory=list)  # Infraction objects (or dicts with "kind")
    lights_met: int = 0
    lights_passed: int = 0
    vehicle_halts: int = 0
    duration_s: float = 0.0
    completed: bool | None = None  # None: derived as completion >= 0.99
    end_reason: str = ""  # "arrived", an infraction kind, "timeout", ...
    town: str = ""
    seed: int | None = None

    def __post_init__(self):
        self.completion = float(min(max(self.completion, 0.0), 1.0))
        if self.completed is None:
            self.completed = self.completion >= COMPLETED_FRACTION

    @classmethod
    def from_dict(cls, d: dict) -> "RouteRecord":
        """Inverse of :meth:`to_dict` (infractions stay dicts with ``kind``)."""
        return cls(route_length_m=float(d["route_length_m"]),
                   distance_driven_m=float(d["distance_driven_m"]),
                   completion=float(d["completion"]), infractions=list(d.get("infractions", [])),
                   lights_met=int(d.get("lights_met", 0)),
                   lights_passed=int(d.get("lights_passed", 0)),
                   vehicle_halts=int(d.get("vehicle_halts", 0)),
                   duration_s=float(d.get("duration_s", 0.0)), completed=d.get("completed"),
                   end_reason=str(d.get("end_reason", "")), town=str(d.get("town", "")),
                   seed=d.get("seed"))

    def kinds(self) -> list[str]:
        return [_kind(i) for i in self.infractions]

    def to_dict(self) -> dict:
        return {"town": self.town, "seed": self.seed, "route_length_m": self.route_length_m,
                "distance_driven_m": self.distance_driven_m, "completion": self.completion,
                "infractions": [i.to_dict() if isinstance(i, Infraction) else dict(i)
                                for i in self.infractions],
                "lights_met": self.lights_met, "lights_passed": self.lights_passed,
                "vehicle_halts": self.vehicle_halts, "duration_s": self.duration_s,
                "completed": bool(self.completed), "end_reason": self.end_reason}


def _kind(i) -> str:
    k = i.kind if hasattr(i, "kind") else i["kind"]
    if k not in INFRACTION_KINDS:
        raise ValueError(f"unknown infraction kind {k!r}")
    return k


def penalty_factor(kinds) -> float:
    p = 1.0
    for k in kinds:
        p *= PENALTIES.get(k, 1.0)
    return p


def route_metrics(rec: RouteRecord) -> dict:
    """Per-route metrics (definitions in the module doc)."""
    kinds = rec.kinds()
    p = penalty_factor(kinds)
    collided = any(k in COLLISION_KINDS for k in kinds)
    out = {"route_completion": rec.completion, "penalty_factor": p,
           "driving_score": rec.completion * p,
           "success": bool(rec.completed and not collided),
           "end_reach": 1.0 if rec.completed else 0.0,
           "route_length_m": rec.route_length_m, "distance_driven_m": rec.distance_driven_m,
           "duration_s": rec.duration_s, "lights_met": rec.lights_met,
           "lights_passed": rec.lights_passed, "vehicle_halts": rec.vehicle_halts,
           "end_reason": rec.end_reason, "town": rec.town, "seed": rec.seed,
           "infractions": {k: kinds.count(k) for k in INFRACTION_KINDS}}
    return out


#: Route ends that say nothing about the driving: the episode step limit (a training device) cut
#: the route. Such routes are left out of :func:`aggregate`.
UNJUDGED_END_REASONS = ("episode_limit",)


def aggregate(records: list[RouteRecord]) -> dict:
    """Aggregate over routes (definitions in the module doc); zeros for an empty list. Routes
    cut by the episode step limit (``UNJUDGED_END_REASONS``) are left out."""
    records = [r for r in records if r.end_reason not in UNJUDGED_END_REASONS]
    n = len(records)
    per = [route_metrics(r) for r in records]

    def mean(key):
        return sum(float(m[key]) for m in per) / n if n else 0.0

    km = sum(max(r.distance_driven_m, 0.0) for r in records) / 1000.0
    out = {"n_routes": n, "km_driven": km,
           "success_rate": mean("success"), "driving_score": mean("driving_score"),
           "route_completion": mean("route_completion"), "end_reach": mean("end_reach"),
           "penalty_factor": mean("penalty_factor") if n else 1.0,
           "vehicle_halts": mean("vehicle_halts"), "lights_met": mean("lights_met"),
           "lights_passed": mean("lights_passed")}
    for k in INFRACTION_KINDS:
        count = sum(m["infractions"][k] for m in per)
        out[f"{k}_per_km"] = count / max(km, _MIN_KM)
    return out


def aggregate_seeds(records_by_seed: dict) -> dict:
    """``{"mean": {...}, "std": {...}, "per_seed": {seed: aggregate}}`` over the seeds' aggregates
    (definitions in the module doc). ``mean["n_routes"]`` and ``mean["km_driven"]`` are totals."""
    per_seed = {k: aggregate(v) for k, v in sorted(records_by_seed.items())}
    if not per_seed:
        empty = aggregate([])
        return {"mean": empty, "std": {k: 0.0 for k in empty}, "per_seed": {}}
    keys = list(next(iter(per_seed.values())))
    table = np.array([[float(a[k]) for k in keys] for a in per_seed.values()])
    mean = dict(zip(keys, table.mean(axis=0).tolist()))
    std = dict(zip(keys, (table.std(axis=0, ddof=1) if len(table) > 1
                          else np.zeros(len(keys))).tolist()))
    mean["n_routes"] = int(table[:, keys.index("n_routes")].sum())
    mean["km_driven"] = float(table[:, keys.index("km_driven")].sum())
    std["n_routes"] = std["km_driven"] = 0.0
    return {"mean": mean, "std": std, "per_seed": per_seed}


def format_table(records: list[RouteRecord], agg: dict | None = None, width: int = 140) -> str:
    """A per-route metrics table plus the aggregate line, as plain text (rich)."""
    # rich: loaded on first use, not when this module is imported
    from rich.console import Console
    from rich.table import Table

    agg = aggregate(records) if agg is None else agg
    t = Table(title="Per-route driving metrics", show_lines=False)
    for col in ("#", "town", "seed", "length m", "driven m", "RC", "P", "DS", "success",
                "lights", "veh halts", "time s", "end", "infractions"):
        t.add_column(col, justify="left" if col in ("town", "end", "infractions") else "right",
                     overflow="fold")
    for i, r in enumerate(records):
        m = route_metrics(r)
        infr = " ".join(f"{SHORT[k]}x{v}" for k, v in m["infractions"].items() if v) or "-"
        t.add_row(str(i), r.town or "-", "-" if r.seed is None else str(r.seed),
                  f"{r.route_length_m:.0f}", f"{r.distance_driven_m:.0f}",
                  f"{m['route_completion']:.2f}", f"{m['penalty_factor']:.2f}",
                  f"{m['driving_score']:.2f}", "yes" if m["success"] else "no",
                  f"{r.lights_passed}/{r.lights_met}", str(r.vehicle_halts),
                  f"{r.duration_s:.0f}", SHORT.get(r.end_reason, r.end_reason) or "-", infr)
    buf = StringIO()
    con = Console(file=buf, width=width, force_terminal=False, color_system=None)
    con.print(t)
    rates = ", ".join(f"{SHORT[k[:-len('_per_km')]]} {agg[k]:.2f}" for k in agg
                      if k.endswith("_per_km") and agg[k])
    con.print(f"routes {agg['n_routes']}  km {agg['km_driven']:.2f}  success "
              f"{agg['success_rate']:.2f}  DS {agg['driving_score']:.3f}  RC "
              f"{agg['route_completion']:.3f}  P {agg['penalty_factor']:.3f}  end reach "
              f"{agg['end_reach']:.2f}  per km: {rates or 'none'}")
    con.print("RC route completion, P penalty factor, DS driving score; " +
              ", ".join(f"{v} = {k}" for k, v in SHORT.items()))
    return buf.getvalue()
