"""CARLA Leaderboard / NoCrash metrics against hand-computed examples."""

import json

import pytest

from gp3_ros.metrics.driving import RouteRecord, aggregate, format_table, route_metrics
from gp3_ros.rules.infractions import INFRACTION_KINDS, Infraction


def inf(kind):
    return Infraction(kind, 1.0, 0.0, 0.0, "x")


def test_penalty_product_and_driving_score():
    rec = RouteRecord(1000.0, 500.0, 0.5, [inf("collision_vehicle"), inf("red_light"),
                                           inf("stop_sign")], end_reason="collision_vehicle")
    m = route_metrics(rec)
    assert m["penalty_factor"] == pytest.approx(0.60 * 0.70 * 0.80)
    assert m["driving_score"] == pytest.approx(0.5 * 0.336)
    assert m["success"] is False and m["end_reach"] == 0.0
    rec = RouteRecord(800.0, 800.0, 1.0, [inf("collision_pedestrian"), inf("collision_layout")])
    m = route_metrics(rec)
    assert m["penalty_factor"] == pytest.approx(0.50 * 0.65)
    assert m["end_reach"] == 1.0 and m["success"] is False  # completed, but collided
    # Route deviation, wrong way, blocked: no multiplier.
    for k in ("route_deviation", "wrong_way", "blocked"):
        assert route_metrics(RouteRecord(100.0, 30.0, 0.3, [inf(k)]))["penalty_factor"] == 1.0


def test_success_needs_completion_without_collision():
    assert route_metrics(RouteRecord(300.0, 299.0, 0.995, []))["success"] is True
    assert route_metrics(RouteRecord(300.0, 290.0, 0.98, []))["success"] is False
    # A red light does not void NoCrash success (it only counts collisions), but costs DS.
    m = route_metrics(RouteRecord(300.0, 300.0, 1.0, [inf("red_light")]))
    assert m["success"] is True and m["driving_score"] == pytest.approx(0.7)
    with pytest.raises(ValueError, match="unknown infraction kind"):
        route_metrics(RouteRecord(1.0, 1.0, 1.0, [{"kind": "speeding"}]))


def test_aggregate_means_and_per_km_rates():
    recs = [
        RouteRecord(1000.0, 1000.0, 1.0, [], lights_met=4, lights_passed=4, vehicle_halts=2),
        RouteRecord(1000.0, 500.0, 0.5, [inf("collision_vehicle")], lights_met=2,
                    lights_passed=2, vehicle_halts=0),
        RouteRecord(2000.0, 500.0, 0.25, [inf("red_light")], lights_met=3, lights_passed=2,
                    vehicle_halts=1),
    ]
    a = aggregate(recs)
    assert a["n_routes"] == 3 and a["km_driven"] == pytest.approx(2.0)
    assert a["success_rate"] == pytest.approx(1 / 3)
    assert a["route_completion"] == pytest.approx((1.0 + 0.5 + 0.25) / 3)
    assert a["penalty_factor"] == pytest.approx((1.0 + 0.6 + 0.7) / 3)
    assert a["driving_score"] == pytest.approx((1.0 + 0.3 + 0.175) / 3)
    assert a["end_reach"] == pytest.approx(1 / 3)
    assert a["collision_vehicle_per_km"] == pytest.approx(0.5)
    assert a["red_light_per_km"] == pytest.approx(0.5)
    assert a["collision_pedestrian_per_km"] == 0.0
    assert a["lights_met"] == pytest.approx(3.0) and a["lights_passed"] == pytest.approx(8 / 3)
    assert a["vehicle_halts"] == pytest.approx(1.0)
    for k in INFRACTION_KINDS:
        assert f"{k}_per_km" in a
    json.dumps(a)
    json.dumps([r.to_dict() for r in recs])


def test_zero_distance_and_empty_are_guarded():
    a = aggregate([])
    assert a["n_routes"] == 0 and a["success_rate"] == 0.0 and a["km_driven"] == 0.0
    a = aggregate([RouteRecord(500.0, 0.0, 0.0, [inf("collision_layout")])])
    assert a["collision_layout_per_km"] == pytest.approx(1000.0)  # 1 over the 1 m floor
    assert a["blocked_per_km"] == 0.0


def test_format_table_lists_every_route():
    recs = [RouteRecord(1000.0, 1000.0, 1.0, [], town="town01", seed=3, end_reason="arrived"),
            RouteRecord(900.0, 120.0, 0.13, [inf("collision_pedestrian")], town="town02",
                        seed=4, end_reason="collision_pedestrian")]
    text = format_table(recs, aggregate(recs))
    assert "town01" in text and "town02" in text and "arrived" in text
    assert "pedx1" in text and "ped = collision_pedestrian" in text
    assert "success 0.50" in text


def test_aggregate_seeds_mean_std_and_totals():
    from gp3_ros.metrics.driving import aggregate_seeds

    by_seed = {
        0: [RouteRecord(1000.0, 1000.0, 1.0, []), RouteRecord(1000.0, 500.0, 0.5,
                                                                [inf("collision_vehicle")])],
        1: [RouteRecord(500.0, 500.0, 1.0, [inf("red_light")])],
        2: [RouteRecord(500.0, 250.0, 0.5, [inf("collision_layout")])],
    }
    out = aggregate_seeds(by_seed)
    sr = [0.5, 1.0, 0.0]
    ds = [(1.0 + 0.3) / 2, 0.7, 0.5 * 0.65]
    assert out["mean"]["success_rate"] == pytest.approx(sum(sr) / 3)
    assert out["std"]["success_rate"] == pytest.approx(0.5)  # sample std of 0.5, 1, 0
    assert out["mean"]["driving_score"] == pytest.approx(sum(ds) / 3)
    m = sum(ds) / 3
    assert out["std"]["driving_score"] == pytest.approx(
        (sum((d - m) ** 2 for d in ds) / 2) ** 0.5)
    # per-km rates are per seed first: 1 / 1.5 km, 0, 0 vehicle crashes
    assert out["mean"]["collision_vehicle_per_km"] == pytest.approx((1 / 1.5) / 3)
    assert out["mean"]["collision_layout_per_km"] == pytest.approx((1 / 0.25) / 3)
    assert out["mean"]["n_routes"] == 4 and out["mean"]["km_driven"] == pytest.approx(2.25)
    assert set(out["per_seed"]) == {0, 1, 2}
    one = aggregate_seeds({5: by_seed[0]})
    assert one["std"]["success_rate"] == 0.0 and one["mean"]["success_rate"] == 0.5
    assert aggregate_seeds({})["mean"]["n_routes"] == 0


def test_route_record_round_trips_through_json():
    r = RouteRecord(800.0, 640.0, 0.8, [inf("collision_pedestrian"), inf("stop_sign")],
                    lights_met=3, lights_passed=2, vehicle_halts=1, duration_s=91.5,
                    end_reason="collision_pedestrian", town="town02", seed=12)
    back = RouteRecord.from_dict(json.loads(json.dumps(r.to_dict())))
    assert route_metrics(back) == route_metrics(r)
    assert back.to_dict() == r.to_dict()
