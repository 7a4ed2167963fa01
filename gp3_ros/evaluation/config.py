"""Parameters of the benchmark suites and the eight driving conditions (config/evaluation.yaml).

Every key has a documented default here; a user file (``gp3 evaluate --config``) may give only the
keys it changes. A ``conditions`` mapping in a user file replaces the whole set of conditions.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gp3_ros.core.config import load_config, param, section
from gp3_ros.core.errors import ConfigError

SUITE_NAMES = ("leaderboard", "nocrash", "conditions", "comparison")
CONDITION_GROUPS = ("training", "new")


@dataclass
class Condition:
    """One named driving condition: what the planner perceives and how the world behaves.

    ``null`` for an ego or driver parameter keeps the world's own value (config/world.yaml for the
    ego; the generated demand's vTypes, SUMO defaults, for background drivers).
    """

    group: str = param("training", "training (a trainer may use it) or new (held out)",
                       choices=CONDITION_GROUPS)
    description: str = param("", "one line: what this condition changes")
    position_noise_m: float = param(0.0, "std of Gaussian noise on each tracked object's x and y "
                                         "every step (m)", 0.0, 10.0)
    yaw_noise_deg: float = param(0.0, "std of Gaussian noise on each tracked object's heading "
                                      "(deg)", 0.0, 180.0)
    speed_noise_mps: float = param(0.0, "std of Gaussian noise on each tracked object's speed "
                                        "(m/s; perceived speed clipped at 0)", 0.0, 20.0)
    dropout_prob: float = param(0.0, "probability that a tracked object is missing from one "
                                     "step's perception", 0.0, 1.0)
    latency_steps: int = param(0, "other road users and lights reach the agent this many 0.1 s "
                                  "steps late (the ego's own odometry stays current)", 0, 100)
    ego_max_accel: float | None = param(None, "ego acceleration at full throttle (m/s^2): grip; "
                                              "null keeps world.yaml", 0.1, 20.0)
    ego_max_decel: float | None = param(None, "ego deceleration at full brake (m/s^2): grip; null "
                                              "keeps world.yaml", 0.1, 20.0)
    driver_sigma: float | None = param(None, "Krauss imperfection sigma of background drivers "
                                             "(SUMO default 0.5)", 0.0, 1.0)
    driver_tau_s: float | None = param(None, "desired time headway of background drivers (s; SUMO "
                                             "default 1.0)", 0.1, 10.0)
    driver_action_step_s: float | None = param(None, "reaction time of background drivers: they "
                                                     "decide every this many s (SUMO default: "
                                                     "the 0.1 s step)", 0.1, 5.0)
    driver_impatience: float | None = param(None, "impatience of background drivers at "
                                                  "junctions: 1 forces its way in (SUMO default 0)",
                                            0.0, 1.0)
    jaywalker_interval_s: float = param(0.0, "a pedestrian crosses the carriageway mid-block ahead "
                                             "of the ego every this many s (0: never)",
                                        0.0, 3600.0)
    jaywalker_min_ahead_m: float = param(25.0, "nearest crossing point ahead of the ego on its "
                                               "route (m)", 5.0, 500.0)
    jaywalker_max_ahead_m: float = param(45.0, "farthest crossing point ahead of the ego (m)",
                                         5.0, 500.0)
    jaywalker_offset_m: float = param(6.0, "a jaywalker starts and ends this far to the side of "
                                           "the route centre line (m)", 1.0, 30.0)
    jaywalker_speed_mps: float = param(1.3, "jaywalker walking speed (m/s)", 0.2, 5.0)
    jaywalker_junction_clearance_m: float = param(20.0, "jaywalkers cross only this far from "
                                                        "every junction (mid-block; SUMO 1.28 "
                                                        "crashes on people moved onto crossings)",
                                                  0.0, 500.0)

    def validate(self) -> None:
        if self.jaywalker_min_ahead_m > self.jaywalker_max_ahead_m:
            raise ConfigError(f"jaywalker_min_ahead_m = {self.jaywalker_min_ahead_m} exceeds "
                              f"jaywalker_max_ahead_m = {self.jaywalker_max_ahead_m}")


def _c(group: str, description: str, **kw) -> Condition:
    return Condition(group=group, description=description, **kw)


#: the shipped eight conditions (config/evaluation.yaml repeats them); see docs/evaluation.md
DEFAULT_CONDITIONS = {
    "nominal": _c("training", "the world as in training: exact perception, world.yaml grip"),
    "noisy_perception": _c("training", "tracked objects with 0.25 m / 3 deg / 0.3 m/s noise, "
                                       "5 % drop-outs", position_noise_m=0.25, yaw_noise_deg=3.0,
                           speed_noise_mps=0.3, dropout_prob=0.05),
    "wet_road": _c("training", "reduced grip: 2.5 m/s^2 throttle, 5 m/s^2 brake",
                   ego_max_accel=2.5, ego_max_decel=5.0),
    "erratic_drivers": _c("training", "background drivers: sigma 0.8, 0.3 s reaction, "
                                      "impatience 0.5", driver_sigma=0.8,
                          driver_action_step_s=0.3, driver_impatience=0.5),
    "degraded_perception": _c("new", "tracked objects with 0.6 m / 8 deg / 0.8 m/s noise, "
                                     "20 % drop-outs", position_noise_m=0.6, yaw_noise_deg=8.0,
                              speed_noise_mps=0.8, dropout_prob=0.20),
    "perception_latency": _c("new", "other road users and lights perceived 0.3 s late",
                             latency_steps=3),
    "icy_road": _c("new", "low grip: 1.5 m/s^2 throttle, 3 m/s^2 brake; drivers with 1.5 s "
                          "headway", ego_max_accel=1.5, ego_max_decel=3.0, driver_tau_s=1.5),
    "jaywalkers": _c("new", "a pedestrian crosses mid-block 25-45 m ahead every 12 s; "
                            "drivers sigma 0.7, 0.5 s reaction", jaywalker_interval_s=12.0,
                     driver_sigma=0.7, driver_action_step_s=0.5),
}


@dataclass
class LeaderboardSuite:
    towns: list[str] = param([], "towns driven (empty: every town of config/towns.yaml)")
    routes: int = param(20, "routes per town per seed", 1, 100000)
    density: str = param("regular", "background traffic density")
    condition: str = param("nominal", "driving condition of every route")


@dataclass
class NoCrashSuite:
    train_town: str = param("town01", "the training town of the ablation (NoCrash: Town01)")
    new_town: str = param("town02", "the new town (NoCrash: Town02; keep it out of training)")
    densities: list[str] = param(["empty", "regular", "dense"], "traffic densities")
    routes: int = param(25, "routes per (town, density, condition group) per seed", 1, 100000)


@dataclass
class ConditionsSuite:
    towns: list[str] = param(["town01", "town02"], "towns driven (the paper: Town 1 and 2)")
    routes: int = param(10, "routes per (town, condition) per seed", 1, 100000)
    density: str = param("regular", "background traffic density")


@dataclass
class ComparisonSuite:
    """Agents against a reference on the same routes (paired): the training towns in several
    densities, plus maps no model was trained on."""

    towns: list[str] = param(["town01", "town02", "town03", "town04"],
                             "training towns driven (the towns the shipped models trained in)")
    densities: list[str] = param(["regular", "dense"], "traffic densities of the training towns")
    routes: int = param(13, "routes per (training town, density) per seed", 1, 100000)
    nets: list[str] = param(["${SUMO_HOME}/tools/sumolib/scenario/scenarios/RealWorld/"
                             "RiLSA_example4/rilsa4.net.xml"],
                            "unseen maps: .net.xml paths (${SUMO_HOME}: the installed SUMO; "
                            "relative paths: from the working directory)")
    net_routes: int = param(20, "routes per unseen map per seed", 0, 100000)
    net_density: str = param("regular", "background traffic density on the unseen maps")
    seeds: int = param(1, "evaluation seeds of this suite (more seeds are more routes: the "
                          "comparison is over routes)", 1, 100)
    condition: str = param("nominal", "driving condition of every route")
    reference: str = param("imitation", "the agent every other one is compared with, route by "
                                        "route (gp3 evaluate --reference)")


@dataclass
class EvaluationConfig:
    seeds: int = param(5, "evaluation seeds: every figure is the mean (and std) over them", 1, 100)
    seed_stride: int = param(100000, "route i of evaluation seed k is episode seed base + k x "
                                     "stride + i", 1, 10**8)
    workers: int = param(2, "worker processes (one SUMO each)", 1, 256)
    leaderboard: LeaderboardSuite = section(LeaderboardSuite, "per-town SR/DS (paper Tables 1, 5)")
    nocrash: NoCrashSuite = section(NoCrashSuite, "training vs new town x density x conditions "
                                                  "(paper Table 3)")
    conditions: ConditionsSuite = section(ConditionsSuite, "the eight conditions (paper Table 2)")
    comparison: ComparisonSuite = section(ComparisonSuite, "paired comparison of agents against "
                                                           "a reference (issue 25)")
    condition_set: dict[str, Condition] = param(DEFAULT_CONDITIONS, "named driving conditions")

    def validate(self) -> None:
        groups = {c.group for c in self.condition_set.values()}
        for g in CONDITION_GROUPS:
            if g not in groups:
                raise ConfigError(f"condition_set has no condition of group {g!r}")
        for name, s in (("leaderboard", self.leaderboard), ("comparison", self.comparison)):
            if s.condition not in self.condition_set:
                raise ConfigError(f"{name}.condition = {s.condition!r} is not in "
                                  f"condition_set ({', '.join(self.condition_set)})")
        for s in (self.leaderboard, self.nocrash, self.conditions, self.comparison):
            if s.routes > self.seed_stride:
                raise ConfigError(f"routes = {s.routes} exceeds seed_stride = "
                                  f"{self.seed_stride} (episode seeds would repeat)")

        if self.comparison.net_routes > self.seed_stride:
            raise ConfigError(f"comparison.net_routes = {self.comparison.net_routes} exceeds "
                              f"seed_stride = {self.seed_stride} (episode seeds would repeat)")

    def group(self, name: str) -> list[str]:
        """The condition names of group ``name``, in config order."""
        return [k for k, c in self.condition_set.items() if c.group == name]


def load_evaluation_config(path: str | Path | None = None) -> EvaluationConfig:
    return load_config(EvaluationConfig, path, "evaluation.yaml")


def resolve_net_path(path: str) -> Path:
    """A configured network path: ``${SUMO_HOME}`` is the installed SUMO's home, ``~`` the user's
    home; relative paths are from the working directory."""
    if "${SUMO_HOME}" in path:
        from gp3_ros.world.sumo_tools import sumo_home  # deferred: imports the SUMO wheel

        path = path.replace("${SUMO_HOME}", str(sumo_home()))
    return Path(path).expanduser().resolve()
