"""Benchmark metrics: CARLA Leaderboard / NoCrash driving metrics (gp3_ros.metrics.driving)."""

from gp3_ros.metrics.driving import (PENALTIES, RouteRecord, aggregate, format_table,
                                     penalty_factor, route_metrics)

__all__ = ["PENALTIES", "RouteRecord", "aggregate", "format_table", "penalty_factor",
           "route_metrics"]
