"""SUMO towns: the shipped recipes built once and cached, and a user's own network (``--net``).

The parts live in their own modules: the configuration (``town_config``), the network record,
statistics and checks (``network``, ``net_checks``), SUMO's tools and the build-once cache
(``sumo_tools``) and the generator (``town_builder``). This module is the entry point the rest of
the project uses (``get_town``, ``town_from_net``, ``resolve_town``, ``TOWN_NAMES``) and keeps
every name it had before the split importable from here.

Built towns are cached under ``cache_dir()/towns/<name>-<hash>/`` where the hash covers the recipe,
the build options, the builder's version and the SUMO version; a build happens in a temporary
directory and is renamed into place under a file lock, so concurrent processes never see half a town.
"""

from __future__ import annotations

import json
from pathlib import Path

from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.files import write_json_atomic
from gp3_ros.core.paths import cache_dir
from gp3_ros.world.net_checks import (JUNCTION_HANDLING, NetChecks, junction_handling,
                                      probe_with_sumo)
from gp3_ros.world.network import (URBAN_SPEED, Town, _allows, _sha256, allows, net_name,
                                   net_stats, open_net, sha256_file)
from gp3_ros.world.sumo_tools import (_sumo_env, build_once, file_lock, run_tool, sumo_env,
                                      sumo_home, sumo_version)
from gp3_ros.world.town_builder import (BUILD_VERSION, _connect_urban, _highway_part, _Plain,
                                        _strip_header, _urban_part, build_town, recipe_hash)
from gp3_ros.world.town_config import (JUNCTION_TYPES, KINDS, STOP_TYPES, BuildSection,
                                       DemandSection, DensityLevel, HighwayRecipe, TownRecipe,
                                       TownsConfig, UrbanRecipe, UserNetDemandSection,
                                       load_towns_config)

_NetChecks, _probe_with_sumo, _build = NetChecks, probe_with_sumo, build_town  # old names

__all__ = [
    "BUILD_VERSION", "DEFAULT_TOWN", "JUNCTION_HANDLING", "JUNCTION_TYPES", "KINDS", "STOP_TYPES",
    "TOWN_NAMES", "URBAN_SPEED", "BuildSection", "DemandSection", "DensityLevel",
    "HighwayRecipe", "Town", "TownRecipe", "TownsConfig", "UrbanRecipe", "UserNetDemandSection",
    "allows", "build_once", "build_town", "cached_town", "file_lock", "get_town",
    "junction_handling", "load_towns_config", "net_name", "net_stats", "open_net",
    "recipe_hash", "resolve_town", "run_tool", "sha256_file", "sumo_env", "sumo_home",
    "sumo_version", "town_dir", "town_from_net",
]


def _town_names() -> list[str]:
    try:
        return list(load_towns_config().towns)
    except ConfigError:  # a broken shipped config must not break `import`
        return []


TOWN_NAMES: list[str] = _town_names()
DEFAULT_TOWN = "town01"


def town_dir(name: str, cfg: TownsConfig | None = None) -> Path:
    return cache_dir() / "towns" / f"{name}-{recipe_hash(name, cfg)}"


def _load_cached(final: Path) -> Town | None:
    meta = final / "town.json"
    if not meta.is_file():
        return None
    town = Town.from_json(json.loads(meta.read_text()))
    town.net_path = final / town.net_path.name  # the cache may have moved (GP3_CACHE)
    return town if town.net_path.is_file() else None


def cached_town(name: str, config: TownsConfig | None = None) -> Town | None:
    """The town if it is already built (never builds); unknown name -> ``InputError``."""
    cfg = config or load_towns_config()
    if name not in cfg.towns:
        raise InputError(f"unknown town {name!r} (known: {', '.join(cfg.towns)})")
    return _load_cached(town_dir(name, cfg))


_TOWN_CACHE: dict[tuple[str, str], Town] = {}


def get_town(name: str, config: TownsConfig | None = None) -> Town:
    """The town ``name`` from the recipes, built on first use and cached on disk."""
    cfg = config or load_towns_config()
    if name not in cfg.towns:
        raise InputError(f"unknown town {name!r} (known: {', '.join(cfg.towns)})")
    final = town_dir(name, cfg)
    key = (str(final), name)
    if key in _TOWN_CACHE and _TOWN_CACHE[key].net_path.is_file():
        return _TOWN_CACHE[key]

    def build(tmp: Path) -> None:
        built = build_town(name, cfg, tmp)
        data = built.to_json()
        data["net_path"] = str(final / built.net_path.name)
        write_json_atomic(tmp / "town.json", data)

    build_once(final, lambda d: _load_cached(d) is not None, build)
    town = _load_cached(final)
    assert town is not None
    _TOWN_CACHE[key] = town
    return town


_NET_TOWNS: dict[tuple[str, float, int], Town] = {}


def town_from_net(path: str | Path) -> Town:
    """A user's ``.net.xml`` (or ``.net.xml.gz``) as a :class:`Town` (kind ``custom``, name =
    :func:`net_name`). Checked before anything starts libsumo: the XML, the connections, lanes,
    signal programs and junction types (:class:`NetChecks`), then one load by the SUMO binary.

    Missing file, malformed XML, broken connections, a net SUMO rejects or a net without
    drivable lanes -> ``InputError`` naming the path and the first problem.
    """
    p = Path(path).expanduser()
    if p.is_dir():
        raise InputError(f"network {p}: is a directory, expected a .net.xml file")
    key = (str(p.resolve()), p.stat().st_mtime if p.is_file() else 0.0,
           p.stat().st_size if p.is_file() else 0)
    hit = _NET_TOWNS.get(key)
    if hit is not None:
        return hit
    if not p.is_file():
        raise InputError(f"network {p}: file does not exist")
    sha = sha256_file(p)
    min_speed = load_towns_config().build.highway_min_speed
    # A network that passed once is not streamed and checked again (seconds on a city).
    known = cache_dir() / "net_checks" / f"{sha[:24]}-{min_speed}-v1.stats.json"
    stats = _read_stats(known)
    if stats is None:
        stats = net_stats(p, min_speed, check=True)
        probe_with_sumo(p.resolve(), sha)
        write_json_atomic(known, {**stats, "bounds": list(stats["bounds"])})
    town = Town(name=net_name(p, sha), net_path=p.resolve(), kind="custom",
                description=f"user network {p.name}", net_sha256=sha, **stats)
    _NET_TOWNS[key] = town
    return town


def _read_stats(path: Path) -> dict | None:
    try:
        stats = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    stats["bounds"] = tuple(stats["bounds"])
    return stats


def resolve_town(town: str | None, net: str | None) -> Town:
    """The town a CLI asked for: ``--net PATH`` (a user network) or ``--town NAME`` (a name
    that is the path of a network file counts as ``--net``)."""
    if town is not None and net is not None:
        raise InputError(f"--town {town!r} and --net {net!r} exclude each other; give one")
    if net is not None:
        return town_from_net(net)
    if town is not None and town not in TOWN_NAMES and (
            str(town).endswith((".xml", ".xml.gz")) or Path(town).is_file()):
        return town_from_net(town)  # a path where a town name was expected (vector env, ...)
    return get_town(town if town is not None else DEFAULT_TOWN)
