"""The decoder's native fused LSTM cell (gp3_ros.prediction.graph.native) and its fallback."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gp3_ros.prediction.graph import native
from gp3_ros.prediction.graph.fast import _torch_cell

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _forced(monkeypatch):
    """The native passes on any CPU (``auto`` leaves them off where the loops are scalar),
    built anew."""
    monkeypatch.setenv("GP3_NATIVE", "1")
    monkeypatch.setattr(native, "_STATE", {})


def test_auto_uses_the_native_passes_only_where_their_loops_are_vectorised(monkeypatch):
    """``GP3_NATIVE`` unset: on with AVX-512 or AVX2 + FMA, off where the C loops would be
    scalar (measured slower than PyTorch's operations), unless forced with ``1``."""
    assert native.vector_cpu("fpu sse2 avx512f avx512bw") and native.vector_cpu("sse2 avx2 fma")
    assert not native.vector_cpu("fpu sse2 avx avx2") and not native.vector_cpu("sse2 avx fma")
    monkeypatch.delenv("GP3_NATIVE")
    monkeypatch.setattr(native, "cpu_flags", lambda: "fpu sse2 avx")
    assert native.library() is None and "neither AVX-512 nor AVX2" in native.status()
    monkeypatch.setattr(native, "_STATE", {})
    monkeypatch.setenv("GP3_NATIVE", "1")  # forced: built and loaded where a compiler is
    assert (native.library() is not None) == (native._compiler() is not None)


#: the source's three code paths, each built on any x86 CPU that can run it (gcc flags)
BUILDS = {"default": (), "avx2": ("-mno-avx512f",),
          "scalar": ("-mno-avx512f", "-mno-avx2", "-mno-fma")}


def test_torch_cell_runs_in_and_out_of_inference_mode():
    """The fallback cell's scratch buffers: one made under inference mode (the predictor's) is
    not reused outside it, where writing it would be an error."""
    g = torch.randn(5, 16)
    with torch.inference_mode():
        _torch_cell(g.clone(), torch.zeros(5, 4), 4, torch.empty(5, 4))
    c, h = torch.zeros(5, 4), torch.empty(5, 4)
    _torch_cell(g.clone(), c, 4, h)
    assert torch.isfinite(h).all() and not torch.equal(c, torch.zeros(5, 4))


def _lib(build: str = "default"):
    """The library as ``library()`` builds it for this CPU (AVX-512 or AVX2 intrinsics, or
    scalar), or built with the AVX2 or the scalar loops whatever the CPU has."""
    lib = native.library()
    if lib is None:  # no compiler on this machine: the fallback tests below still run
        pytest.skip(f"native cell not available: {native.status()}")
    if build == "default":
        return lib
    if build == "avx2" and not {"avx2", "fma"} <= set(native.cpu_flags().split()):
        pytest.skip("this CPU cannot run AVX2 + FMA code")
    return native.load(native._build(native._compiler(), BUILDS[build]))


@pytest.mark.parametrize("build", list(BUILDS))
@pytest.mark.parametrize("hid", [128, 40, 7])  # vector blocks only, blocks + tail, tail only
def test_native_cell_equals_the_torch_cell(hid, build):
    lib = _lib(build)
    g = torch.Generator().manual_seed(hid)
    rows = 37
    gates = torch.randn(rows, 4 * hid, generator=g) * 3
    gates[0, :4] = torch.tensor([60.0, -60.0, 95.0, -95.0])  # saturated gates stay finite
    c0 = torch.randn(rows, hid, generator=g)
    ref_c, ref_h = c0.clone(), torch.empty(rows, hid)
    _torch_cell(gates.clone(), ref_c, hid, ref_h)
    c, t_len = c0.clone(), 3
    outs = torch.full((rows, t_len * hid), 7.0)  # h written into one step of a strided buffer
    hb = torch.empty(rows, hid, dtype=torch.bfloat16)
    native.lstm_cell(lib, gates, c, outs[:, hid:2 * hid], hb)
    assert torch.allclose(c, ref_c, atol=2e-6) and torch.allclose(outs[:, hid:2 * hid], ref_h,
                                                                  atol=2e-6)
    assert torch.all(outs[:, :hid] == 7.0) and torch.all(outs[:, 2 * hid:] == 7.0)
    assert torch.equal(hb, outs[:, hid:2 * hid].to(torch.bfloat16))  # round to nearest even
    # bf16 gates added to the float32 ones: the same as adding them first
    extra = (torch.randn(rows, 4 * hid, generator=g)).to(torch.bfloat16)
    c2, h2 = c0.clone(), torch.empty(rows, hid)
    native.lstm_cell(lib, gates, c2, h2, gates_bf16=extra)
    ref_c2, ref_h2 = c0.clone(), torch.empty(rows, hid)
    _torch_cell(gates + extra.float(), ref_c2, hid, ref_h2)
    assert torch.allclose(c2, ref_c2, atol=2e-6) and torch.allclose(h2, ref_h2, atol=2e-6)
    with pytest.raises(ValueError):
        native.lstm_cell(lib, gates.double(), c2, h2)


@pytest.mark.slow
@pytest.mark.parametrize("build", list(BUILDS))
def test_decoder_with_and_without_the_native_cell_agree(monkeypatch, build):
    """The fast predictor with the native passes (each of the source's code paths) equals its
    PyTorch fallback (fp32: to float32 rounding; bf16: the same bf16 products, so nearly the
    same)."""
    from dataclasses import replace

    from gp3_ros.benchmarks.predictor import make_scene
    from gp3_ros.prediction.graph import load_predictor_config
    from gp3_ros.prediction.graph.model import GraphTrajectron
    from gp3_ros.prediction.graph.predictor import GraphPredictor, ModelRunner

    monkeypatch.setitem(native._STATE, "lib", _lib(build))
    cfg = load_predictor_config()
    torch.manual_seed(0)
    veh = ModelRunner(GraphTrajectron(cfg.vehicle.model), "vehicle")
    ped = ModelRunner(GraphTrajectron(cfg.pedestrian.model), "pedestrian")
    with torch.no_grad():
        for r in (veh, ped):  # leave the constant-velocity start: outputs that depend on h
            r.model.head.weight.mul_(20.0)
            r.model.head.bias.normal_(0, 0.3)
    veh, ped = ModelRunner(veh.model, "vehicle"), ModelRunner(ped.model, "pedestrian")
    scene = make_scene(12, 9, seed=1)
    for precision, tol in (("fp32", 1e-5), ("bf16", 1e-3)):
        c = replace(cfg, inference=replace(cfg.inference, decoder_precision=precision))
        gp = GraphPredictor(veh, ped, c)
        a = gp.predict(scene)
        with monkeypatch.context() as m:
            m.setitem(native._STATE, "lib", None)
            b = gp.predict(scene)
        assert np.allclose(a.xy, b.xy, atol=tol) and np.allclose(a.sigma, b.sigma, atol=tol)
        assert not np.allclose(a.xy, gp.fallback.predict(scene).xy, atol=1e-2)


def test_no_compiler_or_disabled_falls_back_cleanly(monkeypatch, tmp_path):
    monkeypatch.setenv("GP3_CACHE", str(tmp_path))
    for env, why in ((("GP3_NATIVE", "0"), "GP3_NATIVE=0"), (("CC", "/nonexistent/cc"), None)):
        with monkeypatch.context() as m:
            m.setattr(native, "_STATE", {})
            m.setenv(*env)
            if env[0] == "CC":
                m.setenv("PATH", str(tmp_path))  # neither cc nor gcc on PATH
            assert native.library() is None
            assert native.status().startswith("fallback (")
            if why:
                assert why in native.status()
            else:
                assert "no C compiler" in native.status()
    # a compiler that fails: the error is kept, no library
    bad = tmp_path / "badcc"
    bad.write_text("#!/bin/sh\necho 'bad cc 1.0'\n[ \"$1\" = --version ] && exit 0\nexit 1\n")
    bad.chmod(0o755)
    with monkeypatch.context() as m:
        m.setattr(native, "_STATE", {})
        m.setenv("CC", str(bad))
        assert native.library() is None and "failed" in native.status()
        assert not list(tmp_path.glob("native/*/*.so"))
