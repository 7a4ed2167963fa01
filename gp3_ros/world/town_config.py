"""The town recipes and the towns / demand configuration (``config/towns.yaml``), typed and
validated at load (:func:`load_towns_config`). Used by the builder (``town_builder``), the
demand generators (``demand``, ``user_demand``) and ``gp3 towns``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from gp3_ros.core.config import load_config, param, section
from gp3_ros.core.errors import ConfigError

JUNCTION_TYPES = ("traffic_light", "allway_stop", "priority_stop", "priority",
                  "right_before_left")
KINDS = ("urban", "highway", "mixed")
STOP_TYPES = ("allway_stop", "priority_stop")

@dataclass
class UrbanRecipe:
    """The netgenerate-made part of a town."""

    generator: str = param("grid", "netgenerate network type", choices=["grid", "spider", "rand"])
    options: list[str] = param([], "extra netgenerate options, one '--key=value' per item")
    speed: float = param(13.89, "speed limit of urban roads in m/s (<= 13.89 gets sidewalks)",
                         lo=2.0, hi=40.0)
    lanes: int = param(1, "lanes per direction (the maximum with --random-lanenumber)", lo=1, hi=6)
    offset: list[float] = param([0.0, 0.0], "translation (x, y) in m applied to the generated nodes")
    remove_roads: list[str] = param([], "roads to delete: 'A-B' removes both directions between "
                                        "nodes A and B (netgenerate node ids)")
    junction_mix: dict[str, float] = param(
        {}, "share of junctions with >= 3 arms per SUMO node type, drawn with the town seed; "
            "the rest are 'priority'; empty = netconvert's --tls.guess decides")
    tls_guess_threshold: float = param(
        40.0, "--tls.guess.threshold: minimum sum of incoming lane speeds (m/s) for a guessed light",
        lo=0.0, hi=1000.0)

    def validate(self) -> None:
        if len(self.offset) != 2:
            raise ConfigError(f"offset = {self.offset!r} must be [x, y]")
        for key, share in self.junction_mix.items():
            if key not in JUNCTION_TYPES:
                raise ConfigError(f"junction_mix.{key} is not a SUMO node type "
                                  f"(known: {', '.join(JUNCTION_TYPES)})")
            if not 0.0 <= float(share) <= 1.0:
                raise ConfigError(f"junction_mix.{key} = {share!r} is out of range [0, 1]")
        if sum(float(v) for v in self.junction_mix.values()) > 1.0 + 1e-9:
            raise ConfigError(f"junction_mix = {self.junction_mix!r} sums to more than 1")
        for road in self.remove_roads:
            if road.count("-") != 1:
                raise ConfigError(f"remove_roads item {road!r} must look like 'A-B'")
        for opt in self.options:
            if not opt.startswith("--"):
                raise ConfigError(f"options item {opt!r} must start with '--'")


@dataclass
class HighwayRecipe:
    """A straight two-carriageway highway with interchanges (plain XML written by this module)."""

    length_m: float = param(3000.0, "length of the highway in m", lo=300.0, hi=20000.0)
    lanes: int = param(3, "lanes per carriageway", lo=1, hi=6)
    speed: float = param(30.56, "highway speed limit in m/s (must exceed build.highway_min_speed)",
                         lo=15.0, hi=60.0)
    ramp_speed: float = param(16.67, "speed limit of ramps and interchange roads in m/s "
                                     "(> 13.89 so they get no sidewalks)", lo=5.0, hi=30.0)
    median_m: float = param(4.0, "gap between the two carriageways' inner edges in m", lo=0.0, hi=50.0)
    interchanges: list[float] = param([1000.0, 2000.0], "interchange centres, m from the west end")
    ramp_offset_m: float = param(160.0, "distance along the highway from an interchange centre to "
                                        "its diverge / merge point in m", lo=60.0, hi=1000.0)
    ramp_depth_m: float = param(70.0, "distance of the interchange roads from the carriageway in m",
                                lo=30.0, hi=500.0)
    end_loops: bool = param(True, "join the carriageways with a U-turn loop at both ends")
    connect_urban: list[int] = param([], "indices of interchanges whose south side is joined by "
                                         "roads to the nearest urban junctions (mixed towns)")

    def validate(self) -> None:
        for i, x in enumerate(self.interchanges):
            if not (self.ramp_offset_m + 100.0 <= x <= self.length_m - self.ramp_offset_m - 100.0):
                raise ConfigError(f"interchanges[{i}] = {x!r} must lie at least ramp_offset_m + 100 "
                                  f"from both ends of the {self.length_m} m highway")
        xs = sorted(self.interchanges)
        for a, b in zip(xs, xs[1:]):
            if b - a < 2 * self.ramp_offset_m + 200.0:
                raise ConfigError(f"interchanges = {self.interchanges!r} are closer than "
                                  f"2 * ramp_offset_m + 200 m")
        for i in self.connect_urban:
            if not 0 <= i < len(self.interchanges):
                raise ConfigError(f"connect_urban item {i!r} is not an interchange index")


@dataclass
class TownRecipe:
    kind: str = param("urban", "what the town is: urban, highway or mixed", choices=list(KINDS))
    description: str = param("", "one line shown by `gp3 towns`")
    seed: int = param(1, "seed for netgenerate / netconvert and the junction mix", lo=0, hi=2**31 - 1)
    urban: Optional[UrbanRecipe] = param(None, "the netgenerate part (urban and mixed towns)")
    highway: Optional[HighwayRecipe] = param(None, "the highway part (highway and mixed towns)")
    netconvert: list[str] = param([], "extra netconvert options for this town")

    def validate(self) -> None:
        if self.kind in ("urban", "mixed") and self.urban is None:
            raise ConfigError(f"kind = {self.kind!r} needs an 'urban' section")
        if self.kind in ("highway", "mixed") and self.highway is None:
            raise ConfigError(f"kind = {self.kind!r} needs a 'highway' section")
        if self.kind == "urban" and self.highway is not None:
            raise ConfigError("kind = 'urban' must not have a 'highway' section")
        if self.kind == "highway" and self.urban is not None:
            raise ConfigError("kind = 'highway' must not have an 'urban' section")
        if self.highway is not None and self.highway.connect_urban and self.urban is None:
            raise ConfigError("highway.connect_urban needs an 'urban' section")


@dataclass
class BuildSection:
    netconvert_common: list[str] = param(
        ["--no-turnarounds.except-deadend", "--junctions.corner-detail", "5",
         "--rectangular-lane-cut", "--default.lanewidth", "3.2"],
        "netconvert options for every town")
    netconvert_urban: list[str] = param(
        ["--sidewalks.guess", "--sidewalks.guess.max-speed", "13.9", "--crossings.guess",
         "--walkingareas"],
        "netconvert options added where a town has urban road (sidewalks, crossings, walking areas)")
    netconvert_highway: list[str] = param(
        ["--ramps.guess", "--ramps.ramp-length", "120"],
        "netconvert options added where a town has a highway (acceleration / deceleration lanes)")
    highway_min_speed: float = param(
        21.9, "edges at least this fast (m/s) count as highway when counting ramps", lo=5.0, hi=60.0)
    timeout_s: float = param(120.0, "time limit for one netgenerate / netconvert call in s",
                             lo=5.0, hi=3600.0)
    protect_links: bool = param(
        True, "rebuild with a <prohibition> per pair of junction links that netconvert makes no "
        "foes although their paths meet (gp3_ros.world.link_protection); the towns without such "
        "pairs are built once, as netconvert makes them")


@dataclass
class DensityLevel:
    vehicles: int = param(0, "vehicles present at once on the reference town", lo=0, hi=5000)
    pedestrians: int = param(0, "pedestrians present at once on the reference town", lo=0, hi=5000)


@dataclass
class DemandSection:
    """Background traffic (used by gp3_ros.world.demand)."""

    densities: dict[str, DensityLevel] = param(
        {"empty": DensityLevel(0, 0), "regular": DensityLevel(20, 50),
         "dense": DensityLevel(100, 250)},
        "NoCrash-style agents present at once on the reference town, per density name")
    reference_lane_km: float = param(
        4.496, "traffic lane length (km) of the reference town (our town01, Town01-size); vehicle "
               "counts scale by Town.traffic_lane_km / reference_lane_km", lo=0.1, hi=1000.0)
    reference_sidewalk_km: float = param(
        4.496, "sidewalk length (km) of the reference town; pedestrian counts scale by "
             "sidewalk_km / reference_sidewalk_km", lo=0.1, hi=1000.0)
    max_vehicles_per_lane_km: float = param(
        40.0, "cap on the vehicle target per traffic lane km (calibration backs off jams)",
        lo=1.0, hi=150.0)
    max_pedestrians_per_sidewalk_km: float = param(
        120.0, "cap on pedestrians per sidewalk km", lo=1.0, hi=1000.0)
    end_s: float = param(3600.0, "last departure time of the generated demand in s (episode horizon)",
                         lo=60.0, hi=86400.0)
    min_trip_m: float = param(250.0, "preferred minimum straight-line trip length in m "
                                     "(halved until trips can be drawn on small nets)",
                              lo=0.0, hi=10000.0)
    fringe_factor: float = param(1.0, "randomTrips --fringe-factor (weight of trips from the edge "
                                      "of the net)", lo=0.0, hi=1000.0)
    vehicle_class: str = param("passenger", "SUMO vClass of the background vehicles",
                               choices=["passenger", "taxi", "delivery", "private"])
    calibrate: bool = param(True, "simulate the demand (SUMO binary) to measure how many agents it "
                                  "keeps present and rescale the flow to the target")
    calibration_step_s: float = param(
        0.2, "calibration: SUMO step length in s (the world uses 0.1; 0.2 gives the same counts "
             "within a few % at half the cost, 1.0 overcounts dense highways by 25 %)",
        lo=0.05, hi=1.0)
    calibration_warmup_s: float = param(
        300.0, "calibration: the least simulated time skipped before averaging, in s",
        lo=0.0, hi=7200.0)
    warmup_trip_times: float = param(
        2.0, "calibration: mean trip times skipped before averaging (the flow's ramp-up)",
        lo=0.0, hi=20.0)
    calibration_window_s: float = param(900.0, "calibration: simulated time averaged over, in s",
                                        lo=60.0, hi=7200.0)
    vehicle_delay_factor: float = param(
        2.5, "initial guess: real trip time / free-flow trip time for vehicles", lo=1.0, hi=10.0)
    pedestrian_speed: float = param(1.2, "initial guess: mean walking speed in m/s", lo=0.3, hi=3.0)

    def validate(self) -> None:
        for name in ("empty", "regular", "dense"):
            if name not in self.densities:
                raise ConfigError(f"densities.{name} is missing")


@dataclass
class UserNetDemandSection:
    """Demand on a user's network (``--net``): any size, so generation is bounded. The shipped
    towns keep the fully calibrated demand of ``demand``."""

    flow_pool: int = param(300, "routed trips drawn once per agent type (besides the initial "
                                "population) and reused by the steady flow, so a calibration "
                                "round needs no new randomTrips / duarouter run", lo=10, hi=100000)
    calibration_agent_s: float = param(
        100000.0, "simulated agent-seconds of all calibration runs together (a person counts "
                  "0.3 of a vehicle; people get half, vehicles, calibrated alone, the rest): "
                  "each run is shortened to fit and measured over the later half of its span "
                  "when it cannot reach the steady state; 0 = no calibration",
        lo=0.0, hi=1e9)
    max_walk_m: float = param(
        1000.0, "longest walk (straight line, m) drawn for a person: people walk short distances, "
                "and routing city-wide walks through every walking area took longer than 600 s "
                "for the 5,300 people of an 8,000-edge network", lo=50.0, hi=100000.0)
    max_trip_m: float = param(
        1500.0, "longest trip (straight line, m) drawn for a background vehicle: city-wide "
                "trips on a large network all funnel through its few through routes (an "
                "8,000-edge city's densest 10 % of lane-km held 64 % of its vehicles, and a "
                "route met 3.4 times the mean density, congested at regular); trips of a "
                "town's length spread the traffic as on the towns", lo=100.0, hi=1e6)


@dataclass
class DemandRegionSection:
    """Background traffic bounded around the ego's routes on large networks: the network's
    demand is generated (and cached) whole as usual, but only the agents within ``ego_radius_m``
    of the ego's current and next route enter SUMO (gp3_ros.world.bounded_demand), so SUMO
    steps the traffic that can matter, not a whole city's."""

    ego_radius_m: float = param(
        250.0, "background agents are simulated only on edges within this distance (m) of the "
               "ego's current and next route; 250 m is about 18 s of driving at 50 km/h ahead "
               "of the route and well beyond the 60 m read radius", lo=50.0, hi=100000.0)
    min_edges: int = param(
        2000, "networks with more vehicle edges than this get bounded demand; smaller ones (every "
              "shipped town, and every network the tests build) the whole demand as generated",
        lo=0, hi=10**8)
    route_horizon_m: float = param(
        1000.0, "the region covers the ego's routes only this far ahead of it (m), moving on as "
                "it drives (a 4.6 km route held 700-800 vehicles in its region when covered "
                "whole)", lo=100.0, hi=1e6)
    feed_s: float = param(
        30.0, "departures are handed to SUMO this many seconds ahead, for the region of the "
              "moment (a region left behind stops being fed)", lo=1.0, hi=3600.0)
    max_depart_delay_s: float = param(
        10.0, "SUMO's --max-depart-delay on such networks: an agent that cannot enter at its "
              "run's first edge (a queue at the region's border) within this many seconds is "
              "dropped; SUMO retries a blocked insertion every step (measured: 6-15 pending "
              "vehicles cost 1.1 ms of a 7 ms step)", lo=0.0, hi=3600.0)


@dataclass
class TownsConfig:
    build: BuildSection = section(BuildSection, "how recipes are compiled")
    demand: DemandSection = section(DemandSection, "background traffic densities")
    user_demand: UserNetDemandSection = section(UserNetDemandSection,
                                                "background traffic on user networks (--net)")
    demand_region: DemandRegionSection = section(
        DemandRegionSection, "background traffic bounded around the ego's routes (large networks)")
    towns: dict[str, TownRecipe] = param({}, "the town recipes, in listing order")

    def validate(self) -> None:
        if not self.towns:
            raise ConfigError("towns is empty")
        for name in self.towns:
            if not name.replace("_", "").isalnum():
                raise ConfigError(f"towns.{name}: a town name may only have letters, digits and _")


_CONFIG_CACHE: dict[str, TownsConfig] = {}


def load_towns_config(path: str | Path | None = None) -> TownsConfig:
    """The validated ``config/towns.yaml`` (or ``path``); the shipped one is read once."""
    key = str(path) if path is not None else ""
    if key not in _CONFIG_CACHE:
        _CONFIG_CACHE[key] = load_config(TownsConfig, path, "towns.yaml")
    return _CONFIG_CACHE[key]


def _town_names() -> list[str]:
    try:
        return list(load_towns_config().towns)
    except ConfigError:  # a broken shipped config must not break `import`
        return []

