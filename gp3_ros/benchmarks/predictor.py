"""``gp3 bench predictor``: graph-predictor inference for one scene on one core.

The scene: 50 vehicles and 30 pedestrians with full 8-step histories (vehicles on a few parallel
lanes and crossing streets, pedestrians walking near each other, so that edges exist), predicted
with :class:`GraphPredictor` (the shipped weights, or freshly initialised models of the shipped
config when the weights are missing: same cost). ``torch.set_num_threads(1)`` and inference
mode. Reports the median ``ms_per_scene`` over repeats, its 90th percentile, and constant
velocity on the same scene for reference, and ``cpu_ms_per_scene`` (process CPU time: less
sensitive than wall time to other jobs sharing the core). ``reference_ms_per_scene`` is the
same prediction through the reference (unoptimised) path of ``model.py``, timed interleaved
with the fast path in the same run so that the two compare under the same load;
``fp32_ms_per_scene`` the fast path with the float32 decoder (``decoder_precision: fp32``),
interleaved too. ``decoder_precision`` (what ``auto`` resolved to on this CPU) and
``native_cell`` (the fused C cell, or why the PyTorch fallback runs) say which path was timed;
``--variants`` adds the four fast-path variants (fp32 / bf16 decoder x native / PyTorch cell)
timed in turns, process CPU time (the comparison that survives a shared machine);
``--baseline-rev REV`` the fast path of an earlier git revision beside this tree's, in turns
(the before / after of a change under the same load); ``--floor`` the decoder's dense products
alone (``decoder_products``: their CPU time, FLOPs and rate), the part of the figure that only a
smaller model or faster arithmetic lowers. Target: under 5 ms.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gp3_ros.benchmarks.report import add_report_args, finish
from gp3_ros.cli.common import non_negative_int, positive_int, seed_int
from gp3_ros.core.errors import InputError
from gp3_ros.core.state import PEDESTRIAN, VEHICLE
from gp3_ros.prediction.baselines import ConstantVelocityPredictor
from gp3_ros.prediction.interface import AgentHistories


def register(sub) -> None:
    p = sub.add_parser("predictor", help="graph predictor inference, one scene, one core",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--vehicles", type=non_negative_int, default=50, help="vehicles in the scene (default 50)")
    p.add_argument("--pedestrians", type=non_negative_int, default=30,
                   help="pedestrians in the scene (default 30)")
    p.add_argument("--repeats", type=positive_int, default=200, help="timed predictions (default 200)")
    p.add_argument("--seed", type=seed_int, default=0, help="scene seed (default 0)")
    p.add_argument("--variants", action="store_true",
                   help="also time the four fast-path variants (fp32 / bf16 decoder x native / "
                        "PyTorch cell) interleaved, process CPU time: 'variants_cpu_ms'")
    p.add_argument("--baseline-rev", default=None, metavar="REV",
                   help="also time the fast path of git revision REV (its graph/fast.py and "
                        "graph/predictor.py, loaded from git into temporary modules, on the same "
                        "models) interleaved with this tree's, process CPU time: 'baseline_rev'")
    p.add_argument("--floor", action="store_true",
                   help="also time the decoder's dense products alone (the recurrent and head "
                        "products of the scene, fp32, the same calls as the fast path): the "
                        "part no fast path of this model size goes under, 'decoder_products'")
    add_report_args(p)
    p.set_defaults(func=run)


def make_scene(n_veh: int, n_ped: int, seed: int = 0, h: int = 8, dt: float = 0.4):
    """A synthetic but plausible scene as AgentHistories (vehicles first)."""
    rng = np.random.default_rng(seed)
    t = np.arange(h - 1, -1, -1)[None, :, None] * dt  # seconds before now
    lane = rng.integers(0, 4, n_veh)
    heading = np.where(lane < 2, 0.0, np.pi / 2)[:, None]
    speed = rng.uniform(3, 14, (n_veh, 1))
    d = np.concatenate([np.cos(heading), np.sin(heading)], 1) * speed
    now = np.where(lane[:, None] < 2, np.stack([rng.uniform(-60, 60, n_veh), 3.5 * lane], 1),
                   np.stack([3.5 * (lane - 2), rng.uniform(-60, 60, n_veh)], 1))
    veh = now[:, None] - d[:, None] * t
    p_now = rng.uniform(-15, 15, (n_ped, 2)) + np.array([10.0, 10.0])
    p_dir = rng.uniform(-np.pi, np.pi, n_ped)
    p_v = rng.uniform(0.5, 1.8, (n_ped, 1)) * np.stack([np.cos(p_dir), np.sin(p_dir)], 1)
    ped = p_now[:, None] - p_v[:, None] * t
    xy = np.concatenate([veh, ped]) + rng.normal(0, 0.02, (n_veh + n_ped, h, 2))
    cls = np.concatenate([np.full(n_veh, VEHICLE), np.full(n_ped, PEDESTRIAN)]).astype(np.uint8)
    return AgentHistories(np.arange(n_veh + n_ped, dtype=np.int64), cls, xy,
                          np.ones((n_veh + n_ped, h), bool), dt)


def build_predictor():
    """GraphPredictor with the shipped weights; fresh models of the config where missing."""
    # torch (via gp3_ros.prediction): loaded on first use, not at import
    from gp3_ros.prediction.graph import load_predictor_config
    from gp3_ros.prediction.graph.model import GraphTrajectron
    from gp3_ros.prediction.graph.predictor import GraphPredictor, ModelRunner

    cfg = load_predictor_config()
    runners, source = {}, {}
    for name in ("vehicle", "pedestrian"):
        try:
            runners[name] = ModelRunner.from_file(getattr(cfg.inference, f"{name}_weights"))
            source[name] = "shipped"
        except InputError:
            runners[name] = ModelRunner(GraphTrajectron(cfg.for_class(name).model), name)
            source[name] = "untrained (weights missing)"
    return GraphPredictor(runners["vehicle"], runners["pedestrian"], cfg), source


def _products_floor(gp, scene, repeats: int) -> dict:
    """Median process CPU ms of the decoder's dense products alone for ``scene``: per horizon
    step the stacked recurrent ``baddbmm`` (models x rows x hidden -> 4 hidden) and once the
    output head's (rows x horizon x hidden -> 5 K), fp32, at the shapes
    :func:`.graph.fast.decode_joint` uses (rows = targets x inference modes, padded to the
    largest model); their FLOPs and the rate reached."""
    # torch: loaded on first use, not when this module is imported
    import torch

    rows = [int((scene.agent_class == c).sum()) * gp.runners[c].cfg.inference_modes
            for c in (VEHICLE, PEDESTRIAN) if c in gp.runners and (scene.agent_class == c).any()]
    if not rows:
        return {}
    cfg = next(iter(gp.runners.values())).cfg
    hid, t_len, kk = cfg.decoder_hidden, cfg.horizon, cfg.gmm_components
    g_n, n = len(rows), max(rows)
    gen = torch.Generator().manual_seed(0)
    gin, h = torch.randn(g_n, n, 4 * hid, generator=gen), torch.randn(g_n, n, hid, generator=gen)
    w_hh = torch.randn(g_n, hid, 4 * hid, generator=gen) * 0.05
    outs = torch.randn(g_n, n * t_len, hid, generator=gen)
    head_w, head_b = torch.randn(g_n, hid, 5 * kk, generator=gen), torch.zeros(g_n, 1, 5 * kk)
    g, p = torch.empty(g_n, n, 4 * hid), torch.empty(g_n, n * t_len, 5 * kk)

    def products():
        for _ in range(t_len):
            torch.baddbmm(gin, h, w_hh, out=g)
        torch.baddbmm(head_b, outs, head_w, out=p)

    times = []
    with torch.inference_mode():
        for _ in range(10):
            products()
        for _ in range(repeats):
            c0 = time.process_time()
            products()
            times.append(time.process_time() - c0)
    flops = 2 * g_n * n * hid * (t_len * 4 * hid + t_len * 5 * kk)
    ms = float(np.median(times) * 1e3)
    return {"cpu_ms": ms, "cpu_ms_p10": float(np.percentile(times, 10) * 1e3),
            "mflop": flops / 1e6, "gflop_per_s": flops / (ms * 1e-3) / 1e9,
            "shapes": {"models": g_n, "rows": n, "hidden": hid, "horizon": t_len,
                       "head_outputs": 5 * kk}}


def _variants(gp, scene, repeats: int) -> dict:
    """Median process CPU ms of the fast path with the fp32 / bf16 decoder and the native /
    PyTorch cell, the four taking turns on the same models (and max abs xy vs the reference)."""
    # torch: loaded on first use, not when this module is imported
    import torch

    from gp3_ros.prediction.graph import native
    from gp3_ros.prediction.graph.predictor import GraphPredictor

    veh, ped = gp.runners.get(VEHICLE), gp.runners.get(PEDESTRIAN)
    lib = native.library()
    ref = GraphPredictor(veh, ped, gp.config, reference=True).predict(scene)
    variants = {}
    for prec in ("fp32", "bf16"):
        for cell in ("native", "torch"):
            if cell == "native" and lib is None:
                continue
            p = GraphPredictor(veh, ped, gp.config)
            p.precision = prec
            variants[f"{prec}/{cell}"] = (p, lib if cell == "native" else None)
    saved = native._STATE.get("lib")
    times = {k: [] for k in variants}
    err = {}
    try:
        with torch.inference_mode():
            for k, (p, lb) in variants.items():
                native._STATE["lib"] = lb
                for _ in range(5):
                    out = p.predict(scene)
                err[k] = float(np.abs(out.xy - ref.xy).max())
            for _ in range(repeats):
                for k, (p, lb) in variants.items():
                    native._STATE["lib"] = lb
                    c0 = time.process_time()
                    p.predict(scene)
                    times[k].append(time.process_time() - c0)
    finally:
        native._STATE["lib"] = saved
    return {k: {"cpu_ms": float(np.median(v) * 1e3), "cpu_ms_p10": float(np.percentile(v, 10) * 1e3),
                "max_abs_xy_vs_reference_m": err[k]} for k, v in times.items()}


def _baseline_rev(gp, scene, rev: str, repeats: int) -> dict:
    """Median process CPU ms of this tree's fast path and of revision ``rev``'s (its
    ``fast.py`` and ``predictor.py`` from ``git show``, the rest of the package shared), taking
    turns (A, B, B, A, ...) on the same models and scene, and the max abs xy between the two."""
    # torch: loaded on first use, not when this module is imported
    import torch

    root = Path(__file__).resolve().parents[2]
    tag = "".join(ch for ch in rev if ch.isalnum())[:12] or "rev"
    names = {"fast": f"_gp3_bench_fast_{tag}", "predictor": f"_gp3_bench_predictor_{tag}"}
    mods = {}
    with tempfile.TemporaryDirectory() as tmp:
        for key in ("fast", "predictor"):
            r = subprocess.run(["git", "-C", str(root), "show",
                                f"{rev}:gp3_ros/prediction/graph/{key}.py"],
                               capture_output=True, text=True)
            if r.returncode != 0:
                raise InputError(f"--baseline-rev = {rev!r}: git show failed: "
                                 f"{r.stderr.strip()[:200]}")
            src = r.stdout.replace("gp3_ros.prediction.graph.fast", names["fast"])
            path = Path(tmp) / f"{names[key]}.py"
            path.write_text(src)
            spec = importlib.util.spec_from_file_location(names[key], path)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[names[key]] = mod
            spec.loader.exec_module(mod)
            mods[key] = mod
    old_p = mods["predictor"]
    runners = {c: old_p.ModelRunner(gp.runners[c].model, gp.runners[c].agent_class)
               for c in (VEHICLE, PEDESTRIAN) if c in gp.runners}
    old = old_p.GraphPredictor(runners.get(VEHICLE), runners.get(PEDESTRIAN), gp.config)
    old.precision = gp.precision
    times = {"this_tree": [], "baseline": []}
    with torch.inference_mode():
        a, b = gp.predict(scene), old.predict(scene)
        for _ in range(5):
            gp.predict(scene)
            old.predict(scene)
        for i in range(repeats):
            order = (("this_tree", gp), ("baseline", old))
            for name, p in (order if i % 2 == 0 else order[::-1]):
                c0 = time.process_time()
                p.predict(scene)
                times[name].append(time.process_time() - c0)
    med = {k: float(np.median(v) * 1e3) for k, v in times.items()}
    return {"rev": rev, "this_tree_cpu_ms": med["this_tree"], "baseline_cpu_ms": med["baseline"],
            "ratio": med["this_tree"] / med["baseline"],
            "max_abs_xy_this_tree_vs_baseline_m": float(np.abs(a.xy - b.xy).max()),
            "decoder_precision": gp.precision}


def run(args) -> int:
    # torch: loaded on first use, not when this module is imported
    import torch

    if args.repeats < 1 or args.vehicles < 0 or args.pedestrians < 0:
        raise InputError("--repeats must be >= 1 and the agent counts >= 0")
    torch.set_num_threads(1)
    gp, source = build_predictor()
    scene = make_scene(args.vehicles, args.pedestrians, args.seed)
    cv = ConstantVelocityPredictor()
    from gp3_ros.prediction.graph.predictor import GraphPredictor

    from gp3_ros.prediction.graph import native

    ref = GraphPredictor(gp.runners.get(VEHICLE), gp.runners.get(PEDESTRIAN), gp.config,
                         reference=True)
    f32 = GraphPredictor(gp.runners.get(VEHICLE), gp.runners.get(PEDESTRIAN), gp.config)
    f32.precision = "fp32"
    with torch.inference_mode():
        for _ in range(10):
            gp.predict(scene)
            ref.predict(scene)
            f32.predict(scene)
        times, cpu, ref_t, f32_t = [], [], [], []
        for i in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            gp.predict(scene)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            if i % 4 == 0:  # a quarter as many reference runs, interleaved
                t0 = time.perf_counter()
                ref.predict(scene)
                ref_t.append(time.perf_counter() - t0)
            if i % 2 == 0:  # half as many fp32-decoder runs, interleaved
                t0 = time.perf_counter()
                f32.predict(scene)
                f32_t.append(time.perf_counter() - t0)
    cv_t = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        cv.predict(scene)
        cv_t.append(time.perf_counter() - t0)
    if getattr(args, "variants", False):
        figures_v = _variants(gp, scene, args.repeats)
    if getattr(args, "baseline_rev", None):
        figures_b = _baseline_rev(gp, scene, args.baseline_rev, args.repeats)
    if getattr(args, "floor", False):
        figures_f = _products_floor(gp, scene, args.repeats)
    ms = np.asarray(times) * 1e3
    figures = {"ms_per_scene": float(np.median(ms)), "ms_p90": float(np.percentile(ms, 90)),
               "cpu_ms_per_scene": float(np.median(cpu) * 1e3),
               "agents": len(scene), "vehicles": args.vehicles, "pedestrians": args.pedestrians,
               "modes": gp.modes, "constant_velocity_ms": float(np.median(cv_t) * 1e3),
               "reference_ms_per_scene": float(np.median(ref_t) * 1e3),
               "fp32_ms_per_scene": float(np.median(f32_t) * 1e3),
               "decoder_precision": gp.precision, "native_cell": native.status(),
               "weights": source, "threads": torch.get_num_threads(), "target_ms": 5.0}
    if getattr(args, "variants", False):
        figures["variants_cpu_ms"] = figures_v
    if getattr(args, "baseline_rev", None):
        figures["baseline_rev"] = figures_b
    if getattr(args, "floor", False):
        figures["decoder_products"] = figures_f
    lines = [f"graph predictor: {figures['ms_per_scene']:.2f} ms per scene of {len(scene)} "
             f"agents (p90 {figures['ms_p90']:.2f} ms; decoder {gp.precision}, cell "
             f"{native.status()}; fp32 decoder {figures['fp32_ms_per_scene']:.2f} ms; "
             f"reference path {figures['reference_ms_per_scene']:.2f} ms; constant velocity "
             f"{figures['constant_velocity_ms']:.3f} ms); weights {source}"]
    return finish(args, "predictor", figures, lines)
