"""planner_node: O_c + O_p layers, O_f layers and the ego state -> the control command.

For each step it assembles the observation exactly as the offline env does (layers concatenated
in channel order, O_m from the ego state in float32) and publishes ``load_policy(policy).act``'s
[acc, steer] stamped with the step's stamp. A watchdog (``watchdog_hz``) commands a safe stop
(full brake, straight) when the ego state or the layers are older than ``input_timeout_s`` or
missing for a pending step; O_f missing for ``prediction_wait_s`` -> constant-velocity O_f made
here from the tracked objects (``prediction_fallback``) or a safe stop. Every such decision is
said on ``/diagnostics``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.common import Gp3Node, node_main
from gp3_ros.nodes.sync import StampSync

#: seconds a step waits for O_f once the planner is on the fallback (predictions gone)
FALLBACK_GRACE_S = 0.02


class PlannerNode(Gp3Node):
    def __init__(self) -> None:
        super().__init__("planner_node")
        import torch

        from gp3_ros.observation.bev import BevGeometry
        from gp3_ros.observation.builder import channel_table_of, load_observation_config
        from gp3_ros.observation.future_masks import FutureMaskGenerator
        from gp3_ros.policy import load_policy
        from gp3_ros.prediction.cadence import advance_predictions
        from gp3_ros.prediction.routing import PredictionRouter

        p = self.params
        torch.set_num_threads(p.torch_threads)
        self.policy = load_policy(p.policy)
        c = self.policy.observation_config
        if p.observation_config and load_observation_config(p.observation_config) != c:
            raise ConfigError(f"planner_node: observation_config "
                              f"{p.observation_config} differs from the one policy {p.policy} "
                              "was trained with")
        self.ocfg = c
        self.geom = BevGeometry(c.bev)
        self.dt = c.prediction.stride_steps * 0.1
        self.gen = FutureMaskGenerator(c.future, c.bev, self.dt)
        self.n_future = self.gen.n_channels
        self.channel_names = [row[0] for row in channel_table_of(c)]
        self.n_context_past = len(self.channel_names) - self.n_future
        self.uses_prediction = self.policy.prediction != "none" and self.n_future > 0
        self.fallback = PredictionRouter.from_config(c.prediction, c.future, None)
        self.every = c.prediction.every_steps
        self._advance = advance_predictions
        self._fallback_pred: tuple[int, object] | None = None  # (ns, CV prediction)
        self.feed = StampSync(["ego", "objects"])  # the fallback's histories, every step
        self.pending: dict[int, dict] = {}  # ns -> inputs of a step not commanded yet
        self.commanded = -1  # stamp of the last command
        self.last_input = None  # monotonic time of the newest ego state / layers
        self.on_fallback = False
        self.stopped_for: int | None = None
        self._stop_sent = 0.0
        self.commands = 0
        self.fallback_steps = 0
        self.stops = 0
        self.episode = None
        self.pub = self.publisher(C.COMMAND)
        self.viz = self.publisher(C.VIZ_BEV) if p.publish_viz else None
        self._viz_count = 0
        self.subscribe(C.EGO_STATE, self._on_ego)
        self.subscribe(C.CONTEXT_PAST, self._on_layers)
        self.subscribe(C.FUTURE, self._on_future)
        self.subscribe(C.OBJECTS, self._on_objects)
        self.create_timer(1.0 / p.watchdog_hz, self._watchdog)
        self.create_timer(1.0, self._heartbeat)
        self.get_logger().info(f"policy {p.policy} (O_f: {self.policy.prediction})")

    # ------------------------------------------------------------------ inputs
    def _slot(self, ns: int) -> dict | None:
        if ns <= self.commanded:
            return None  # late: that step was commanded already
        return self.pending.setdefault(ns, {"since": time.monotonic()})

    def _on_ego(self, msg) -> None:
        try:
            ego, step, episode, ns = M.ego_from_msg(msg)
        except InputError as e:
            self.reject("ego state", e)
            return
        self.last_input = time.monotonic()
        self._feed("ego", ns, (ego, step, episode))
        slot = self._slot(ns)
        if slot is not None:
            slot["ego"] = (ego, step, episode)
            self._try(ns)

    def _on_layers(self, msg) -> None:
        g = self.geom
        try:
            layers, ns = M.layers_from_image(msg, self.n_context_past, g.height, g.width,
                                             "context/past layers")
        except InputError as e:
            self.reject("context/past layers", e)
            return
        self.last_input = time.monotonic()
        slot = self._slot(ns)
        if slot is not None:
            slot["layers"] = layers
            self._try(ns)

    def _on_future(self, msg) -> None:
        try:
            layers, ns = M.layers_from_image(msg, self.n_future, self.geom.height,
                                             self.geom.width, "future layers")
        except InputError as e:
            self.reject("future layers", e)
            return
        slot = self._slot(ns)
        if slot is not None:
            slot["future"] = layers
            if self.on_fallback:
                self.on_fallback = False
                self.diagnose("ok", "predictions are back", ns)
            self._try(ns)

    def _on_objects(self, msg) -> None:
        try:
            vehicles, pedestrians, ns = M.objects_from_msg(msg)
        except InputError as e:
            self.reject("objects", e)
            return
        self._feed("objects", ns, (vehicles, pedestrians))

    def _feed(self, key: str, ns: int, value) -> None:
        """Keep the fallback's track histories in step with the bridge (every step, in order)."""
        got = self.feed.put(key, ns, value)
        if got is None:
            return
        ego, step, episode = got["ego"]
        if step == 0 or episode != self.episode:
            self.fallback.reset()
            self._fallback_pred = None
            self.episode = episode
        self.fallback.push(*got["objects"])

    # ------------------------------------------------------------------ acting
    def _needs_future(self) -> bool:
        return self.n_future > 0

    def _try(self, ns: int, force_fallback: bool = False) -> None:
        slot = self.pending.get(ns)
        if slot is None or "ego" not in slot or "layers" not in slot:
            return
        future = slot.get("future")
        if future is None and self._needs_future():
            if not force_fallback:
                return
            future = self._fallback_future(ns, slot)
            if future is None:
                return
        self._act(ns, slot, future)

    def _fallback_future(self, ns: int, slot: dict):
        """Constant-velocity O_f of this step (the builder's cadence), or None to stop."""
        ego, step, episode = slot["ego"]
        if not self.uses_prediction:
            return np.zeros((self.n_future, self.geom.height, self.geom.width), np.uint8)
        if not self.params.prediction_fallback or self.feed.last_complete < ns:
            return None  # no fallback, or this step's objects are not in the histories yet
        if not self.on_fallback:
            self.on_fallback = True
            self.get_logger().warning("O_f missing: constant-velocity fallback")
        self.fallback_steps += 1
        self.diagnose("warn", f"O_f of stamp {ns} missing: constant-velocity fallback", ns,
                      fallback_steps=self.fallback_steps)
        last = self._fallback_pred
        if last is None or step % self.every == 0 or not 0 <= ns - last[0] < self.every * 1e8:
            self._fallback_pred = last = (ns, self.fallback.predict((ego.x, ego.y)))
        made, pred = last
        return self.gen.render(self._advance(pred, (ns - made) / 1e9, self.gen.config.steps), ego)

    def _act(self, ns: int, slot: dict, future) -> None:
        ego, step, episode = slot["ego"]
        parts = [slot["layers"]] + ([future] if future is not None else [])
        bev = np.concatenate(parts, axis=0)
        meas = M.measurements(ego)
        try:
            action = np.asarray(self.policy.act(bev, meas), np.float64)
        except InputError as e:
            self.reject("observation", e, ns)
            return
        self._command(ns, action)
        if self.viz is not None:
            self._viz_count += 1
            if self._viz_count % self.params.viz_every_steps == 0:
                self._publish_viz(bev, ns)

    def _command(self, ns: int, action: np.ndarray) -> None:
        self.pub.publish(M.command_to_msg(action, ns))
        self.commands += 1
        self.commanded = max(self.commanded, ns)
        self._drop_upto(ns)
        if self.stopped_for is not None:
            self.stopped_for = None
            self.diagnose("ok", "inputs are back: driving", ns)

    def _drop_upto(self, ns: int) -> None:
        for old in [t for t in self.pending if t <= ns]:
            del self.pending[old]

    def _publish_viz(self, bev: np.ndarray, ns: int) -> None:
        from gp3_ros.observation.render import composite

        p = self.ocfg.past
        values = {"green": p.green_value, "yellow": p.yellow_value, "red": p.red_value}
        if not p.stop_signs_channel:
            values["stop_sign"] = p.stop_sign_value
        self.viz.publish(M.rgb_image(composite(bev, self.channel_names, self.geom, values), ns))

    def _heartbeat(self) -> None:
        """1 Hz summary on /diagnostics (OK, or WARN while on the fallback / stopped)."""
        if self.last_input is None:
            return
        level = "warn" if (self.on_fallback or self.stopped_for is not None) else "ok"
        state = ("constant-velocity fallback" if self.on_fallback else
                 "safe stop" if self.stopped_for is not None else "driving")
        self.diagnose(level, f"planner: {state}", max(self.commanded, 0),
                      commands=self.commands, fallback_steps=self.fallback_steps,
                      stops=self.stops, rejected=self.rejected)

    # ------------------------------------------------------------------ watchdog
    def _watchdog(self) -> None:
        now = time.monotonic()
        p = self.params
        for ns in sorted(self.pending):
            slot = self.pending.get(ns)
            if slot is None:
                continue
            age = now - slot["since"]
            if "ego" in slot and "layers" in slot and age >= p.prediction_wait_s:
                self._try(ns, force_fallback=True)
            elif self.on_fallback and "ego" in slot and "layers" in slot and \
                    age >= FALLBACK_GRACE_S:
                self._try(ns, force_fallback=True)
        if self.last_input is None:
            return  # nothing has started yet
        stale = now - self.last_input > p.input_timeout_s
        overdue = [ns for ns, s in self.pending.items() if now - s["since"] > p.input_timeout_s]
        if stale or overdue:
            ns = max(overdue) if overdue else self.commanded
            if self.stopped_for == ns and now - self._stop_sent < p.input_timeout_s:
                return
            what = ("no ego state / layers for "
                    f"{now - self.last_input:.2f} s" if stale else
                    f"inputs of stamp {ns} incomplete for {p.input_timeout_s} s "
                    f"(have: {sorted(k for k in self.pending[ns] if k != 'since')})")
            self.stops += 1
            self.stopped_for = ns
            self._stop_sent = now
            self.get_logger().warning(f"safe stop: {what}")
            self.diagnose("error", f"safe stop: {what}", max(ns, 0), stops=self.stops)
            self.pub.publish(M.command_to_msg(M.STOP_ACTION, max(ns, 0)))
            if overdue:
                self.commanded = max(self.commanded, ns)
                self._drop_upto(ns)


main = node_main(PlannerNode, "planner_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
