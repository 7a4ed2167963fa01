"""One set of track histories per process of the stack (gp3_ros.nodes.tracks): fed once per step
whichever node's messages complete it, each consumer predicting with its own predictors as a
router of its own would; and the stack's processes counted: the composed stack holds one, the
bridge none."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gp3_ros.core.state import VEHICLE
from gp3_ros.nodes.sync import StepInputs
from gp3_ros.nodes.tracks import ProcessTracks, release, shared_tracks
from gp3_ros.observation.builder import ObservationConfig
from gp3_ros.prediction.baselines import ConstantAccelerationPredictor
from gp3_ros.prediction.routing import PredictionRouter
from ros_helpers import make_policy, ros_env
from test_observation_builder import scene_states

HERE = Path(__file__).resolve().parent


def same(a, b) -> bool:
    return (a.ids.tobytes() == b.ids.tobytes() and a.xy.tobytes() == b.xy.tobytes()
            and a.sigma.tobytes() == b.sigma.tobytes())


def test_two_nodes_feeding_one_process_push_each_step_once_and_predict_as_their_own_router():
    c = ObservationConfig()
    tracks = ProcessTracks(c.prediction, c.future)
    other = {cls: ConstantAccelerationPredictor(c.prediction.baseline)
             for cls in tracks.router.predictors}
    own = PredictionRouter.from_config(c.prediction, c.future, None)  # the fallback's alone
    theirs = PredictionRouter(other, own.classes, c.prediction.history_length,
                              c.prediction.stride_steps, c.prediction.range_m,
                              c.prediction.baseline.horizon)  # the prediction node's alone
    seen, differ = [], False
    tracks.listen(lambda s: seen.append(("a", s.step, tracks.router.steps_pushed)))
    tracks.listen(lambda s: seen.append(("b", s.step, tracks.router.steps_pushed)))
    for i, s in enumerate(scene_states(9, seed=2)):
        ns = (i + 1) * 100_000_000
        # both nodes put the step's two messages into the process's feed, in any order
        tracks.feed.put("objects", ns, (s.vehicles, s.pedestrians))
        tracks.feed.put("ego", ns, (s.ego, i, 0))
        tracks.feed.put("ego", ns, (s.ego, i, 0))
        tracks.feed.put("objects", ns, (s.vehicles, s.pedestrians))
        tracks.step(StepInputs(ns, s.ego, i, 0, s.vehicles, s.pedestrians, i == 0))  # again
        for r in (own, theirs):
            r.push(s.vehicles, s.pedestrians)
        ego = (s.ego.x, s.ego.y)
        got = tracks.predict(ego, other)
        assert same(got, theirs.predict(ego)) and same(tracks.predict(ego), own.predict(ego))
        assert len(got) and tracks.router.predictors[VEHICLE] is not other[VEHICLE]
        differ = differ or not same(got, tracks.predict(ego))
    assert differ  # the other predictors were used, not the router's constant velocity
    # each step once, both consumers after it is in the histories
    assert seen == [(k, i, i + 1) for i in range(9) for k in "ab"]


def test_predicting_with_other_predictors_leaves_the_routers_own_in_place():
    """A consumer's predictors are an argument of the one predict call: the router's own stay
    in place while they run (a composed stack's other node, predicting meanwhile, sees its own)."""
    c = ObservationConfig()
    tracks = ProcessTracks(c.prediction, c.future)
    own = dict(tracks.router.predictors)
    seen = []

    class Watching(ConstantAccelerationPredictor):
        def predict(self, h):
            seen.append(dict(tracks.router.predictors) == own)
            return super().predict(h)

    other = {cls: Watching(c.prediction.baseline) for cls in own}
    for i, s in enumerate(scene_states(5, seed=2)):
        tracks.step(StepInputs((i + 1) * 100_000_000, s.ego, i, 0, s.vehicles, s.pedestrians,
                               i == 0))
        tracks.predict((s.ego.x, s.ego.y), other)
    assert seen and all(seen)


def test_nodes_of_one_process_share_one_set_and_the_last_to_close_forgets_it():
    c = ObservationConfig()
    a, b = shared_tracks(c.prediction, c.future), shared_tracks(c.prediction, c.future)
    c2 = ObservationConfig()
    c2.prediction.range_m = 30.0
    other = shared_tracks(c2.prediction, c2.future)  # histories of another configuration
    assert a is b and other is not a
    a.listen(print)
    release(a, print)
    assert a.consumers == [] and shared_tracks(c.prediction, c.future) is a
    release(a)
    release(a)
    release(other)
    assert shared_tracks(c.prediction, c.future) is not a


COUNT = textwrap.dedent("""
    import gc, json, sys
    import rclpy
    from gp3_ros.nodes.container import make_nodes
    from gp3_ros.nodes.launcher import prepare_run
    from gp3_ros.prediction.history import TrackHistory
    from gp3_ros.prediction.routing import PredictionRouter

    def count():
        gc.collect()
        objs = gc.get_objects()
        return [sum(isinstance(o, t) for o in objs) for t in (PredictionRouter, TrackHistory)]

    params, names = prepare_run(sys.argv[1], policy=sys.argv[2], town="town01", max_steps=5)
    rclpy.init(args=["count", "--ros-args", "--params-file", str(params)])
    out = {}
    for group in [names] + [[n] for n in names]:
        base = count()
        nodes = make_nodes(group)
        out[",".join(group)] = [x - b for x, b in zip(count(), base)]
        for node in reversed(list(nodes.values())):
            node.close()
            node.destroy_node()
        del nodes
    print(json.dumps(out))
""")


@pytest.mark.slow  # makes every node of the stack, the world included (about 15 s)
def test_the_composed_stack_holds_one_set_of_track_histories_and_the_bridge_none(tmp_path):
    policy = make_policy(tmp_path / "p.pt", "graph")
    got = subprocess.run([sys.executable, "-c", COUNT, str(tmp_path / "run"), str(policy)],
                         env=ros_env(), cwd=HERE, capture_output=True, text=True, timeout=300)
    assert got.returncode == 0, got.stderr[-3000:]
    counts = json.loads(got.stdout.strip().splitlines()[-1])
    names = [k for k in counts if "," not in k]
    # [routers, TrackHistory objects]: one router, its two per-class histories
    assert counts[",".join(names)] == [1, 2]
    assert counts["sim_bridge_node"] == [0, 0]
    assert counts["trajectory_prediction_node"] == counts["planner_node"] == [1, 2]
    assert counts["future_mask_node"] == [0, 0]
