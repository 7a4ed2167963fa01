"""The GP3Net observation O = [O_c; O_p; O_f; O_m], built from WorldStates; used by env and ROS.

Call pattern (the gymnasium env does exactly this; the ROS sim_bridge_node draws O_c and O_p
with :meth:`ObservationBuilder.context_past_layers`, the future_mask_node O_f with the same
FutureMaskGenerator and :func:`gp3_ros.prediction.cadence.advance_predictions`)::

    builder = make_observation_builder("town01")          # or ObservationBuilder(cfg, smap, pred)
    builder.reset()
    builder.update(state)                                  # every 0.1 s step
    obs = builder.build()                                  # Observation(bev, measurements, ...)
    obs = builder.build(predictions)                       # O_f from predictions made elsewhere

``update`` keeps a ring buffer of the past frames O_p needs (k frames, ``stride_steps`` apart;
before k frames exist the oldest frame is repeated, as Roach does) and feeds the
:class:`~gp3_ros.prediction.routing.PredictionRouter` (per-class track histories, range filter, one
batch per predictor); a builder made with ``track_history=False`` keeps no histories and only
renders (O_f from the predictions passed in: the ROS bridge, whose O_p it draws). The builder
renders; when to predict is the :class:`~gp3_ros.prediction.cadence.PredictionScheduler`'s call
(the cadence ``prediction.every_steps`` and its lag ``prediction.lag_steps``), used when ``build`` gets no ``predictions``; predictions passed in are
drawn as they are (made for the current state); the FutureMaskGenerator draws O_f. ``build`` draws
everything in the CURRENT ego frame (past agents included), so the CNN sees motion relative to
where the ego is now. Pure numpy + OpenCV: the same state sequence gives the same observation bit
for bit.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from gp3_ros.core.config import load_config, param, section
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.state import (LIGHT_GREEN, LIGHT_RED, LIGHT_YELLOW,
                                AgentArray, StopLines, WorldState)
from gp3_ros.observation.bev import (BevConfig, BevGeometry, crop_static,
                                     RouteCache, cv2_thickness, draw_route, fill_fixed, fixed_px,
                                     polylines_by_state)
from gp3_ros.observation.future_masks import FutureConfig, FutureMaskGenerator
from gp3_ros.observation.measurements import (MEASUREMENT_NAMES,  # noqa: F401
                                              MEASUREMENTS_SPACE, measurements)
from gp3_ros.observation.static_map import LAYER_BITS, StaticMap, StaticMapConfig
from gp3_ros.prediction.baselines import KinematicBaselineConfig
from gp3_ros.prediction.cadence import PredictionScheduler, check_cadence
from gp3_ros.prediction.interface import PredictedTrajectories
from gp3_ros.prediction.routing import (PREDICTOR_NAMES, PredictionRouter,  # noqa: F401
                                        concat_predictions, resolve_predictor)
from gp3_ros.world.towns import get_town

_concat_predictions = concat_predictions  # the name older callers import


@dataclass
class ContextConfig:
    route_width_m: float = param(3.0, "drawn width of the mission route polyline (m)",
                                 lo=0.1, hi=20.0)
    lane_solid_value: int = param(255, "lane-boundary channel value of solid boundaries", lo=1,
                                  hi=255)
    lane_broken_value: int = param(127, "lane-boundary channel value of broken boundaries", lo=1,
                                   hi=255)
    sidewalks: bool = param(False, "add a sidewalk/crossing channel to O_c (not in the paper)")


@dataclass
class PastConfig:
    frames: int = param(4, "k: past frames in O_p (now included)", lo=1, hi=32)
    stride_steps: int = param(4, "simulation steps between past frames (4 x 0.1 s = 0.4 s)",
                              lo=1, hi=100)
    vehicle_min_size_m: float = param(1.0, "vehicle boxes are drawn at least this long/wide (m)",
                                      lo=0.0, hi=10.0)
    pedestrian_min_size_m: float = param(1.0, "pedestrian boxes at least this size (m): visible",
                                         lo=0.0, hi=10.0)
    stop_line_width_m: float = param(1.0, "drawn width of light and stop-sign lines (m)",
                                     lo=0.1, hi=10.0)
    green_value: int = param(80, "lights channel value of a green light", lo=1, hi=255)
    yellow_value: int = param(170, "lights channel value of a yellow light", lo=1, hi=255)
    red_value: int = param(255, "lights channel value of a red light", lo=1, hi=255)
    stop_sign_value: int = param(210, "lights channel value of a stop-sign line", lo=1, hi=255)
    stop_signs_channel: bool = param(False, "stop signs get their own channel per frame instead "
                                     "of sharing the lights channel")

    def validate(self) -> None:
        vals = [self.green_value, self.yellow_value, self.red_value]
        if not self.stop_signs_channel:
            vals.append(self.stop_sign_value)
        if len(set(vals)) != len(vals):
            raise ConfigError(f"past light values {vals} must be distinct (green, yellow, red, "
                              f"stop sign)")


@dataclass
class PredictionConfig:
    history_length: int = param(8, "observed positions per agent fed to the predictor (3.2 s)",
                                lo=1, hi=64)
    stride_steps: int = param(4, "simulation steps between history samples (0.4 s)", lo=1, hi=100)
    range_m: float = param(50.0, "only agents within this distance of the ego are predicted (m)",
                           lo=1.0, hi=10000.0)
    every_steps: int = param(4, "predict every this many 0.1 s steps (4 = 0.4 s, the cadence of "
                             "the predictor's inputs; 1 = every step); in between the last "
                             "prediction is interpolated in time", lo=1, hi=100)
    lag_steps: int = param(0, "O_f of a step draws the prediction of the cadence step at or "
                           "before this many steps earlier, advanced to now (0: a prediction "
                           "step draws its own fresh prediction, what the shipped policies were "
                           "trained on; 1: the previous one, 0.1 s older, so that the stack "
                           "predicts off the command's critical path)", lo=0, hi=100)
    baseline: KinematicBaselineConfig = section(
        KinematicBaselineConfig, "constant-velocity predictor (default and fallback)")


@dataclass
class ObservationConfig:
    bev: BevConfig = section(BevConfig, "crop geometry")
    static_map: StaticMapConfig = section(StaticMapConfig, "static map rasterisation")
    context: ContextConfig = section(ContextConfig, "O_c context masks")
    past: PastConfig = section(PastConfig, "O_p past masks")
    future: FutureConfig = section(FutureConfig, "O_f future occupancy masks")
    prediction: PredictionConfig = section(PredictionConfig, "trajectory prediction input")

    def validate(self) -> None:
        if self.future.steps > self.prediction.baseline.horizon:
            raise ConfigError(f"future.steps = {self.future.steps} exceeds "
                              f"prediction.baseline.horizon = {self.prediction.baseline.horizon}")
        check_cadence(self.prediction.every_steps, self.future.steps,
                      self.prediction.baseline.horizon, 0.1, self.prediction.stride_steps * 0.1,
                      self.prediction.lag_steps)


def load_observation_config(path: str | Path | None = None) -> ObservationConfig:
    return load_config(ObservationConfig, path, "observation.yaml")


@dataclass
class Observation:
    bev: np.ndarray  # (C, H, W) uint8
    measurements: np.ndarray  # (5,) float32: throttle, brake, steer, vx, vy
    channels: list[str]

    def as_dict(self) -> dict[str, np.ndarray]:
        """The gymnasium Dict-space sample."""
        return {"bev": self.bev, "measurements": self.measurements}


@dataclass
class _Frame:
    """What O_p needs of one past step, world frame, corners precomputed once."""

    veh_xy: np.ndarray
    veh_corners: np.ndarray  # (N, 4, 2)
    ped_xy: np.ndarray
    ped_corners: np.ndarray
    lights: StopLines
    stop_signs: StopLines


def _world_corners(a: AgentArray, min_size: float) -> np.ndarray:
    """(N, 4, 2) world-frame box corners (front-left, front-right, rear-right, rear-left)."""
    n = len(a)
    if n == 0:
        return np.zeros((0, 4, 2))
    hl = np.maximum(a.length, min_size) * 0.5
    hw = np.maximum(a.width, min_size) * 0.5
    c, s = np.cos(a.yaw), np.sin(a.yaw)
    f = np.stack([c * hl, s * hl], axis=1)[:, None, :]  # (N, 1, 2) half length along yaw
    left = np.stack([-s * hw, c * hw], axis=1)[:, None, :]  # half width to the left
    return a.xy[:, None, :] + _SIGN_F * f + _SIGN_L * left


_SIGN_F = np.array([1.0, 1.0, -1.0, -1.0])[None, :, None]
_SIGN_L = np.array([1.0, -1.0, -1.0, 1.0])[None, :, None]


def _same_lines(new: StopLines, old: StopLines | None) -> StopLines | None:
    """``old`` if it holds the same segments (shared so that build() can draw them once)."""
    if old is not None and old.segments.shape == new.segments.shape and \
            np.array_equal(old.segments, new.segments):
        return old
    return None


def channel_table_of(config: ObservationConfig) -> list[tuple[str, str, str, str]]:
    """Rows (name, group O_c/O_p/O_f, source, value range) of the observation ``config`` makes,
    in channel order (no map needed: the ROS nodes name the channels of the layers they get)."""
    c = config
    future = FutureMaskGenerator(c.future, c.bev, c.prediction.stride_steps * 0.1)
    k, stride = c.past.frames, c.past.stride_steps
    rows = [("road", "O_c", "static map: vehicle lanes + junction areas (sumolib)", "{0, 255}"),
            ("route", "O_c", f"WorldState.route_xy, {c.context.route_width_m:g} m wide",
             "{0, 255}"),
            ("lane_boundaries", "O_c", "static map: solid (road edge, centre line) / broken "
             "(between same-direction lanes)",
             f"{{0, {c.context.lane_broken_value} broken, "
             f"{c.context.lane_solid_value} solid}}")]
    if c.context.sidewalks:
        rows.append(("sidewalks", "O_c", "static map: sidewalks, walking areas, crossings",
                     "{0, 255}"))
    times = [-(k - 1 - j) * stride * 0.1 for j in range(k)]  # oldest -> now
    lab = [f"t{t:+.1f}s" if t else "t0" for t in times]
    p = c.past
    lights_range = (f"{{0, {p.green_value} green, {p.yellow_value} yellow, {p.red_value} red"
                    + ("" if p.stop_signs_channel else f", {p.stop_sign_value} stop sign")
                    + "}")
    rows += [(f"vehicles_{t}", "O_p", "WorldState.vehicles boxes", "{0, 255}") for t in lab]
    rows += [(f"pedestrians_{t}", "O_p", f"WorldState.pedestrians boxes (>= "
              f"{p.pedestrian_min_size_m:g} m)", "{0, 255}") for t in lab]
    rows += [(f"lights_{t}", "O_p", "WorldState.lights stop lines" +
              ("" if p.stop_signs_channel else " + stop_signs"), lights_range) for t in lab]
    if p.stop_signs_channel:
        rows += [(f"stop_signs_{t}", "O_p", "WorldState.stop_signs lines",
                  f"{{0, {p.stop_sign_value}}}") for t in lab]
    who = "+".join(c.future.classes)
    for name in future.channel_names():
        rows.append((name, "O_f", f"predicted {who} positions, Gaussian sigma_px = max("
                     f"{c.future.sigma_floor_px:g}, sigma_m*{c.bev.px_per_m:g}*"
                     f"{c.future.sigma_scale:g})", "0..255 (peak 255 at the predicted pixel)"))
    return rows


class ObservationBuilder:
    """Builds O from a stream of WorldStates (see module docstring)."""

    def __init__(self, config: ObservationConfig | None = None, static_map: StaticMap | None = None,
                 predictor: Any = None, track_history: bool = True):
        self.config = config or ObservationConfig()
        c = self.config
        if static_map is None:
            raise InputError("ObservationBuilder needs a StaticMap (StaticMap.from_net or "
                             "make_observation_builder)")
        if abs(static_map.px_per_m - c.bev.px_per_m) > 1e-9:
            raise ConfigError(f"bev.px_per_m = {c.bev.px_per_m} differs from the static map's "
                              f"{static_map.px_per_m}")
        self.static_map = static_map
        self.geom = BevGeometry(c.bev)
        self.future = FutureMaskGenerator(c.future, c.bev, c.prediction.stride_steps * 0.1)
        # the track histories the builder predicts from (None: it only renders)
        self.router = (PredictionRouter.from_config(c.prediction, c.future, predictor)
                       if track_history else None)
        self._steps = 0  # updates since the last reset
        self._frames: deque[_Frame] = deque(maxlen=(c.past.frames - 1) * c.past.stride_steps + 1)
        self._state: WorldState | None = None
        # when to predict and which prediction O_f draws: the one cadence
        # (prediction.every_steps, prediction.lag_steps), in core
        self.scheduler = PredictionScheduler(c.prediction.every_steps, c.future.steps,
                                             lag_steps=c.prediction.lag_steps)
        self._route_cache = RouteCache(c.context.route_width_m)
        ppm = c.bev.px_per_m
        self._line_px = cv2_thickness(c.past.stop_line_width_m * ppm)
        self._route_px = cv2_thickness(c.context.route_width_m * ppm)
        self._light_values = {LIGHT_GREEN: c.past.green_value, LIGHT_YELLOW: c.past.yellow_value,
                              LIGHT_RED: c.past.red_value}
        self._lut_road = self._lut(lambda v: 255 if v >> LAYER_BITS["road"] & 1 else 0)
        sv, bv = c.context.lane_solid_value, c.context.lane_broken_value
        self._lut_lane = self._lut(lambda v: sv if v >> LAYER_BITS["lane_solid"] & 1 else
                                   (bv if v >> LAYER_BITS["lane_broken"] & 1 else 0))
        self._lut_side = self._lut(lambda v: 255 if (v >> LAYER_BITS["sidewalk"] & 1 or
                                                     v >> LAYER_BITS["crossing"] & 1) else 0)
        self._table = self._make_table()
        self.channels = [row[0] for row in self._table]
        self.timings: dict[str, float] | None = None  # set to {} to accumulate seconds per part

    # ------------------------------------------------------------------------------ set-up
    @staticmethod
    def _lut(fn) -> np.ndarray:
        return np.array([fn(v) for v in range(256)], np.uint8)

    def _make_table(self) -> list[tuple[str, str, str, str]]:
        return channel_table_of(self.config)

    def channel_table(self) -> list[tuple[str, str, str, str]]:
        """Rows (name, group O_c/O_p/O_f, source, value range), in channel order."""
        return list(self._table)

    @property
    def n_channels(self) -> int:
        return len(self._table)

    def observation_space(self):
        """The gymnasium Dict space of :meth:`Observation.as_dict`."""
        h, w = self.geom.height, self.geom.width
        return spaces.Dict({
            "bev": spaces.Box(0, 255, (self.n_channels, h, w), np.uint8),
            "measurements": MEASUREMENTS_SPACE,
        })

    # ------------------------------------------------------------------------------ stream
    def reset(self) -> None:
        """Forget the past (new episode)."""
        self._frames.clear()
        if self.router is not None:
            self.router.reset()
        self._steps = 0
        self._state = None
        self.scheduler.reset()

    def update(self, state: WorldState) -> None:
        """Record one 0.1 s step (copies what it keeps: the caller may reuse its arrays)."""
        p = self.config.past
        v, ped = state.vehicles, state.pedestrians
        prev = self._frames[-1] if self._frames else None
        # Stop lines are static in practice: share the previous frame's arrays when the geometry
        # (and the colours) did not change, so that build() can draw each distinct set once.
        lights = _same_lines(state.lights, prev.lights if prev else None)
        if lights is None or not np.array_equal(lights.state, state.lights.state):
            seg = lights.segments if lights is not None else state.lights.segments.copy()
            lights = StopLines(seg, state.lights.state.astype(np.int8, copy=True))
        # Stop signs the ego obeyed come as LIGHT_GREEN (WorldState.stop_signs) and are not drawn.
        stops = _same_lines(state.stop_signs, prev.stop_signs if prev else None)
        if stops is None or not np.array_equal(stops.state, state.stop_signs.state):
            seg = stops.segments if stops is not None else state.stop_signs.segments.copy()
            stops = StopLines(seg, state.stop_signs.state.astype(np.int8, copy=True))
        self._frames.append(_Frame(
            v.xy.copy(), _world_corners(v, p.vehicle_min_size_m),
            ped.xy.copy(), _world_corners(ped, p.pedestrian_min_size_m), lights, stops))
        if self.router is not None:
            self.router.push(v, ped)
        self._steps += 1
        # The ego is a small dataclass: keep a copy. The route is compared by content when drawn.
        self._state = WorldState(state.time, state.town, dataclasses.replace(state.ego),
                                 v, ped, state.lights, state.stop_signs, state.route_xy)

    def _tick(self, part: str, t0: float) -> float:
        t1 = time.perf_counter()
        if self.timings is not None:
            self.timings[part] = self.timings.get(part, 0.0) + (t1 - t0)
        return t1

    @property
    def step(self) -> int:
        """Steps since the last reset (0 = the reset state)."""
        return self._steps - 1

    def predict(self) -> PredictedTrajectories:
        """Fresh predictions for the agents within ``prediction.range_m`` of the ego now (all
        classes), with :class:`~gp3_ros.prediction.routing.PredictionRouter`."""
        if self.router is None:
            raise InputError("this ObservationBuilder keeps no track histories "
                             "(track_history=False): pass the predictions to build()")
        st = self._state
        return self.router.predict((st.ego.x, st.ego.y))

    def cadenced_prediction(self) -> PredictedTrajectories:
        """What O_f draws now, as the :class:`~gp3_ros.prediction.cadence.PredictionScheduler`
        decides: a fresh prediction on the cadence's steps, else the last one advanced to now."""
        return self.scheduler.prediction_for(self.step, self.predict)

    @property
    def last_prediction(self) -> tuple[int, PredictedTrajectories] | None:
        """(step it was made at, the prediction) of the last fresh prediction, if any."""
        return self.scheduler.last

    def build(self, predictions: PredictedTrajectories | None = None) -> Observation:
        """The observation for the last ``update``d state; O_f from ``predictions`` (made for
        this state) when given, else from the builder's own cadenced prediction."""
        if self._state is None:
            raise InputError("ObservationBuilder.build() called before update(state)")
        ego = self._state.ego
        bev = np.zeros((self.n_channels, self.geom.height, self.geom.width), np.uint8)
        m = self.geom.world_to_crop(ego.x, ego.y, ego.yaw)
        t0 = self._draw_context_past(bev, m)
        nf = self.future.n_channels
        if nf:
            pred = self.cadenced_prediction() if predictions is None else predictions
            t0 = self._tick("prediction", t0)
            if len(pred):
                self.future.stamp(bev[self.n_channels - nf:], self.future.points(pred, m))
            t0 = self._tick("future_masks", t0)
        return Observation(bev, measurements(ego), list(self.channels))

    def context_past_layers(self) -> np.ndarray:
        """O_c and O_p of the last ``update``d state: the first ``n_channels - future
        channels`` channels of :meth:`build`, bit for bit (what the ROS bridge publishes)."""
        if self._state is None:
            raise InputError("ObservationBuilder.context_past_layers() called before "
                             "update(state)")
        ego = self._state.ego
        n = self.n_channels - self.future.n_channels
        bev = np.zeros((n, self.geom.height, self.geom.width), np.uint8)
        self._draw_context_past(bev, self.geom.world_to_crop(ego.x, ego.y, ego.yaw))
        return bev

    def _draw_context_past(self, bev: np.ndarray, m: np.ndarray) -> float:
        """Draw O_c and O_p into the first channels of ``bev``; returns the tick time."""
        st = self._state
        c = self.config
        geom = self.geom
        ego = st.ego
        t0 = time.perf_counter()
        center = np.array([ego.x, ego.y])
        radius = geom.radius_m

        # O_c ---------------------------------------------------------------------------
        packed = crop_static(self.static_map, geom, m)
        # cv2: loaded on first use, not when this module is imported
        import cv2

        cv2.LUT(packed, self._lut_road, dst=bev[0])
        cv2.LUT(packed, self._lut_lane, dst=bev[2])
        ch = 3
        if c.context.sidewalks:
            cv2.LUT(packed, self._lut_side, dst=bev[3])
            ch = 4
        t0 = self._tick("context_crop", t0)
        draw_route(bev[1], np.asarray(st.route_xy, float).reshape(-1, 2), m, self._route_cache,
                   self._route_px, center, radius)

        # O_p ---------------------------------------------------------------------------
        # Every box of every past frame and both classes in one transform and one fixed-point
        # conversion, then one fillConvexPoly per box; stop lines: one polylines call per colour
        # and distinct frame.
        k, stride = c.past.frames, c.past.stride_steps
        n = len(self._frames)
        frames = [self._frames[max(0, n - 1 - (k - 1 - j) * stride)] for j in range(k)]
        boxes = [f.veh_corners for f in frames] + [f.ped_corners for f in frames]
        centres = [f.veh_xy for f in frames] + [f.ped_xy for f in frames]
        counts = np.array([len(x) for x in centres])
        if counts.sum():
            xy = np.concatenate(centres)
            d = xy - center
            near = (d[:, 0] ** 2 + d[:, 1] ** 2) <= (radius + 10.0) ** 2
            if near.any():
                px = fixed_px(np.concatenate(boxes) @ m[:, :2].T + m[:, 2])
                ends = np.cumsum(counts)
                for g in np.flatnonzero(counts):
                    sl = slice(ends[g] - counts[g], ends[g])
                    sel = px[sl][near[sl]]
                    if sel.shape[0]:
                        # g < k: vehicles of frame g; else pedestrians of frame g - k
                        fill_fixed(bev[ch + g], sel)
        self._draw_lines(bev, ch, frames, m, center, radius + 10.0)
        return self._tick("dynamic_layers", t0)

    def _draw_lines(self, bev: np.ndarray, ch: int, frames: list[_Frame], m: np.ndarray,
                    center: np.ndarray, cull_radius: float) -> None:
        """Light and stop-sign lines of every frame. Frames that share the same line set (the
        usual case: lights only change colour now and then) are drawn once and copied."""
        c = self.config
        k = len(frames)
        done: dict[tuple[int, int], int] = {}  # (id lights, id stops) -> channel drawn
        for j, f in enumerate(frames):
            light_ch = ch + 2 * k + j
            stop_ch = ch + 3 * k + j if c.past.stop_signs_channel else light_ch
            key = (id(f.lights), id(f.stop_signs))
            if key in done and not c.past.stop_signs_channel:
                np.copyto(bev[light_ch], bev[done[key]])
                continue
            done[key] = light_ch
            self._draw_line_set(bev[light_ch], f.lights, self._light_values, m, center,
                                cull_radius)
            self._draw_line_set(bev[stop_ch], f.stop_signs, {LIGHT_RED: c.past.stop_sign_value},
                                m, center, cull_radius)

    def _draw_line_set(self, img: np.ndarray, lines: StopLines, values: dict[int, int],
                       m: np.ndarray, center: np.ndarray, cull_radius: float) -> None:
        if len(lines) == 0:
            return
        d = lines.segments[:, 0] - center
        near = (d[:, 0] ** 2 + d[:, 1] ** 2) <= cull_radius ** 2
        if near.any():
            px = fixed_px(lines.segments[near] @ m[:, :2].T + m[:, 2])
            polylines_by_state(img, px, lines.state[near], self._line_px, values)

    def build_from_state(self, state: WorldState) -> Observation:
        """One-shot observation of one state (resets the builder: no past, CV from one frame)."""
        self.reset()
        self.update(state)
        return self.build()


def make_observation_builder(town_or_net_path: str | Path, config: ObservationConfig | str | Path |
                             None = None, predictor: Any = None,
                             track_history: bool = True) -> ObservationBuilder:
    """A builder for a town name (``gp3_ros.world.towns``), a ``Town`` or a ``.net.xml`` path.

    ``predictor``: None (constant velocity), a predictor object, a per-class dict, or a name of
    the one vocabulary (:func:`gp3_ros.prediction.routing.resolve_predictor`): ``"graph"`` (the
    learned GraphPredictor with its shipped weights), ``"cv"`` or ``"none"``.
    ``track_history=False``: no track histories, the builder only renders (the ROS bridge).
    """
    if config is None or isinstance(config, (str, Path)):
        config = load_observation_config(config)
    predictor = resolve_predictor(predictor)
    if hasattr(town_or_net_path, "net_path"):  # a gp3_ros.world.towns.Town
        town_or_net_path = town_or_net_path.net_path
    p = Path(town_or_net_path)
    if p.suffix == ".xml" or p.is_file():
        net = p
    else:
        net = get_town(str(town_or_net_path)).net_path
    smap = StaticMap.from_net(net, config.static_map, px_per_m=config.bev.px_per_m)
    return ObservationBuilder(config, smap, predictor, track_history)
