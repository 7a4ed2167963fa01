"""The decoder's fused LSTM cell as a small C library, built by gcc on first use.

The C source (``gp3cell.c`` beside this module, installed with it as package data) has no
PyTorch headers, so it compiles in about a second with the system's C
compiler (``cc`` / ``gcc``, or ``$CC``) into ``<cache_dir>/native/<hash>/libgp3cell.so``, where
the hash covers the source, the flags, the compiler's version and this CPU's flags (so a cache
shared between machines never loads a library built for another CPU). It is called through
``ctypes`` on the tensors' data pointers (float32, contiguous rows). Where it cannot be built or
loaded (no compiler, a read-only cache, ``GP3_NATIVE=0``), :func:`library` returns None and the
fast path keeps PyTorch's element-wise operations: the same function (checked to 1e-5 by
``test_predictor_native``), slower. The loops are AVX-512 intrinsics where the CPU has them,
AVX2 + FMA intrinsics (8 lanes) where it has those (an AMD EPYC: 13.8 against 22.8 ms a scene
for PyTorch's operations), and scalar otherwise; scalar they measured slower than PyTorch's
operations (25.9 against 16.9 ms on that EPYC), so on a CPU with neither the library is not
used unless ``GP3_NATIVE=1``.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import torch

from gp3_ros.core.cpu import cpu_flags
from gp3_ros.core.files import write_atomic
from gp3_ros.core.paths import cache_dir

#: the C source, shipped beside this module as package data (setup.py ``package_data``)
SOURCE_FILE = Path(__file__).with_name("gp3cell.c")

# no -ffast-math: gcc 12 links crtfastmath.o into shared objects too, which would switch the whole
# process to flush-to-zero on load
FLAGS = ["-O3", "-march=native", "-mprefer-vector-width=512", "-fno-math-errno", "-fPIC",
         "-shared"]
_LOCK = threading.Lock()
_STATE: dict = {}  # "lib": the loaded library or None, "error": why not


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _build(cc: str, extra_flags: tuple[str, ...] = ()) -> Path:
    """The library built from :data:`SOURCE_FILE` (cached by source, flags, compiler and CPU);
    ``extra_flags`` after :data:`FLAGS` (the tests build each intrinsic path with them)."""
    flags = [*FLAGS, *extra_flags]
    src = SOURCE_FILE.read_bytes()
    ver = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout
    key = hashlib.sha256(src + " ".join(flags).encode() + ver.encode()
                         + cpu_flags().encode()).hexdigest()[:16]
    lib = cache_dir() / "native" / key / "libgp3cell.so"
    if lib.is_file():
        return lib
    with tempfile.TemporaryDirectory(prefix="gp3cell.") as tmp:
        built = Path(tmp) / "libgp3cell.so"
        r = subprocess.run([cc, *flags, "-o", str(built), str(SOURCE_FILE), "-lm"],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            raise OSError(f"{cc} failed: {r.stderr.strip()[-500:]}")
        write_atomic(lib, built.read_bytes())  # concurrent builders each write their own temp
    return lib


def vector_cpu(flags: str) -> bool:
    """Whether the C loops are vectorised on a CPU with these ``/proc/cpuinfo`` flags: AVX-512,
    or AVX2 with FMA (the two intrinsic paths of ``gp3cell.c``)."""
    f = set(flags.split())
    return "avx512f" in f or {"avx2", "fma"} <= f


def load(path) -> ctypes.CDLL:
    """The built library at ``path`` with its functions' signatures."""
    lib = ctypes.CDLL(str(path))
    f = lib.gp3_lstm_cell
    f.restype = None
    f.argtypes = [ctypes.c_long, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p,
                  ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p,
                  ctypes.c_long]
    f = lib.gp3_dec_start
    f.restype = None
    f.argtypes = [ctypes.c_long] * 4 + [ctypes.c_void_p] * 8
    f = lib.gp3_scene_inputs
    f.restype = None
    f.argtypes = ([ctypes.c_long] * 4 + [ctypes.c_void_p] * 7
                  + [ctypes.c_float, ctypes.c_int, ctypes.c_float, ctypes.c_float]
                  + [ctypes.c_void_p] * 5)
    f = lib.gp3_finish
    f.restype = None
    f.argtypes = [ctypes.c_long] * 3 + [ctypes.c_int] + [ctypes.c_void_p] * 8
    f = lib.gp3_head_post
    f.restype = None
    f.argtypes = ([ctypes.c_long] * 3 + [ctypes.c_void_p] * 3 + [ctypes.c_float] * 3
                  + [ctypes.c_void_p] * 2)
    return lib


def library():
    """The loaded ``ctypes`` library, or None (then the caller uses PyTorch's operations)."""
    with _LOCK:
        if "lib" in _STATE:
            return _STATE["lib"]
        lib, err = None, None
        mode = os.environ.get("GP3_NATIVE", "auto")
        if mode == "0":
            err = "disabled by GP3_NATIVE=0"
        elif mode != "1" and not vector_cpu(cpu_flags()):
            # measured on an AVX2-only AMD EPYC (2026-12-20): the scalar C loops made the
            # predictor slower than PyTorch's own operations (25.9 against 16.9 ms a scene)
            err = ("neither AVX-512 nor AVX2 + FMA on this CPU, where the scalar loops measured "
                   "slower than PyTorch's operations (GP3_NATIVE=1 forces the native passes)")
        else:
            cc = _compiler()
            if cc is None:
                err = "no C compiler (cc, gcc or $CC) on PATH"
            else:
                try:
                    lib = load(_build(cc))
                except (OSError, subprocess.SubprocessError, AttributeError) as e:
                    lib, err = None, f"{type(e).__name__}: {e}"
        _STATE["lib"], _STATE["error"] = lib, err
        return lib


def status() -> str:
    """'native' or why the fallback is used (for the benchmark report)."""
    return "native" if library() is not None else f"fallback ({_STATE.get('error')})"


def lstm_cell(lib, gates, c, h_out=None, h_bf16=None, gates_bf16=None) -> None:
    """One fused cell step over ``rows`` rows (see ``gp3cell.c``). ``gates`` (rows, 4h) and ``c``
    (rows, h) contiguous float32, gates in the order (i, f, o, g); ``gates_bf16`` None or a
    contiguous bfloat16 (rows, 4h) added to ``gates``; ``h_out`` None or a float32 (rows, h) and
    ``h_bf16`` None or a bfloat16 (rows, h), each with unit column stride and a uniform row
    stride, receive h."""
    rows, hid = c.shape[0], c.shape[1]
    for t, dt in ((gates, torch.float32), (c, torch.float32), (h_out, torch.float32),
                  (h_bf16, torch.bfloat16), (gates_bf16, torch.bfloat16)):
        if t is not None and (t.dtype != dt or t.shape[0] != rows or t.stride(-1) != 1):
            raise ValueError(f"lstm_cell: bad tensor {tuple(t.shape)} {t.dtype}")
    if not (gates.is_contiguous() and c.is_contiguous()
            and (gates_bf16 is None or gates_bf16.is_contiguous())):
        raise ValueError("lstm_cell: gates, c and gates_bf16 must be contiguous")
    lib.gp3_lstm_cell(rows, hid, gates.data_ptr(),
                      0 if gates_bf16 is None else gates_bf16.data_ptr(), c.data_ptr(),
                      0 if h_out is None else h_out.data_ptr(),
                      0 if h_out is None else h_out.stride(0),
                      0 if h_bf16 is None else h_bf16.data_ptr(),
                      0 if h_bf16 is None else h_bf16.stride(0))


def _check(name: str, t: torch.Tensor, dtype: torch.dtype, numel: int) -> None:
    if t.dtype != dtype or not t.is_contiguous() or t.numel() < numel:
        raise ValueError(f"{name}: bad tensor {tuple(t.shape)} {t.dtype} (need {numel} "
                         f"contiguous {dtype})")


def dec_start(lib, a, wz, idx, v_now, k: int, gin, h, c, v0) -> None:
    """The decoder start of one model into its rows of the stacked buffers (see ``gp3cell.c``):
    ``a`` (B, 6h), ``wz`` (Z, 6h), ``idx`` (B, k) int64 (top z), ``v_now`` (B, 2); ``gin``
    (n, 4h), ``h`` / ``c`` (n, h), ``v0`` (n, 2) with n >= B k (rows past B k are zeroed)."""
    b, w = a.shape
    hid = w // 6
    n = gin.shape[0]
    if n < b * k or idx.shape != (b, k) or int(idx.max()) >= wz.shape[0] or int(idx.min()) < 0:
        raise ValueError(f"dec_start: {n} rows for {b} x {k}, or z index out of range")
    for name, t, dt, m in (("a", a, torch.float32, b * w), ("wz", wz, torch.float32, w),
                           ("idx", idx, torch.int64, b * k),
                           ("v_now", v_now, torch.float32, 2 * b),
                           ("gin", gin, torch.float32, n * 4 * hid),
                           ("h", h, torch.float32, n * hid), ("c", c, torch.float32, n * hid),
                           ("v0", v0, torch.float32, 2 * n)):
        _check(f"dec_start {name}", t, dt, m)
    lib.gp3_dec_start(b, k, hid, n, a.data_ptr(), wz.data_ptr(), idx.data_ptr(),
                      v_now.data_ptr(), gin.data_ptr(), h.data_ptr(), c.data_ptr(),
                      v0.data_ptr())


def head_post(lib, p, v0, kk: int, ls_min: float, ls_max: float, dt: float, mu, sig,
              bias=None) -> None:
    """The ``mode`` point estimate from the output head (see ``gp3cell.c``): ``p`` (rows, T, 5K)
    (plus ``bias`` (5K,) when given), ``v0`` (rows, 2); writes ``mu`` (rows, T, 2) and ``sig``
    (rows, T)."""
    rows, t_len = p.shape[0], p.shape[1]
    if p.dim() != 3 or p.shape[2] != 5 * kk:
        raise ValueError(f"head_post: head output {tuple(p.shape)} is not (rows, T, {5 * kk})")
    for name, t, m in (("p", p, rows * t_len * 5 * kk), ("v0", v0, 2 * rows),
                       ("mu", mu, rows * t_len * 2), ("sig", sig, rows * t_len),
                       ("bias", p if bias is None else bias, 5 * kk)):
        _check(f"head_post {name}", t, torch.float32, m)
    lib.gp3_head_post(rows, t_len, kk, p.data_ptr(), 0 if bias is None else bias.data_ptr(),
                      v0.data_ptr(), ls_min, ls_max, dt, mu.data_ptr(), sig.data_ptr())


def scene_inputs(lib, st, node_valid, nb_valid, mask, nb_type, lut, scale, radius: float,
                 heading_normalise: bool, min_speed: float, dt: float, n_types: int) -> tuple:
    """The scene-graph inputs of ``B`` targets over ``K`` shared candidates (see ``gp3cell.c``):
    ``st`` (B + K, H, 6) float32 states (targets first), ``node_valid`` (B, H) / ``nb_valid``
    (K, H) / ``mask`` (B, K) or None bool, ``nb_type`` (K,) int64 edge types, ``lut``
    (2^H, H) float32, ``scale`` (6,). Returns new tensors ``rot`` (B, 2, 2), ``node_in``
    (B, H, 7), ``edges`` (B, E, H, 12), ``edge_any`` (B, E), ``v_now`` (B, 2)."""
    b, h = node_valid.shape
    k = nb_valid.shape[0]
    e = n_types
    if (st.shape != (b + k, h, 6) or nb_valid.shape != (k, h) or nb_type.shape != (k,)
            or lut.shape != (2 ** h, h) or (mask is not None and mask.shape != (b, k))):
        raise ValueError(f"scene_inputs: inconsistent shapes st {tuple(st.shape)}, "
                         f"{b} targets, {k} candidates, H {h}")
    for name, t, dt_ in (("st", st, torch.float32), ("node_valid", node_valid, torch.bool),
                         ("nb_valid", nb_valid, torch.bool), ("nb_type", nb_type, torch.int64),
                         ("lut", lut, torch.float32), ("scale", scale, torch.float32)):
        _check(f"scene_inputs {name}", t, dt_, t.numel())
    if mask is not None:
        _check("scene_inputs mask", mask, torch.bool, b * k)
    rot = torch.empty(b, 2, 2)
    node_in = torch.empty(b, h, 7)
    edges = torch.empty(b, e, h, 12)
    edge_any = torch.empty(b, e)
    v_now = torch.empty(b, 2)
    lib.gp3_scene_inputs(b, k, h, e, st.data_ptr(), node_valid.data_ptr(), nb_valid.data_ptr(),
                         0 if mask is None else mask.data_ptr(), nb_type.data_ptr(),
                         lut.data_ptr(), scale.data_ptr(), radius, int(heading_normalise),
                         min_speed, dt, rot.data_ptr(), node_in.data_ptr(), edges.data_ptr(),
                         edge_any.data_ptr(), v_now.data_ptr())
    return rot, node_in, edges, edge_any, v_now


def finish(lib, mu, sig, log_p, origin, rot, expected: bool) -> tuple:
    """The modes' combination and world frame (see ``gp3cell.c``): ``mu`` (B, k, T, 2), ``sig``
    (B, k, T), ``log_p`` (B, k), ``origin`` (B, 2), ``rot`` (B, 2, 2) float32. Returns new
    float32 numpy arrays ``(ml_xy (B, T, 2), ml_sigma (B, T), mode_xy (B, k, T, 2), mode_sigma
    (B, k, T), mode_prob (B, k))`` (``mode_sigma`` is ``sig`` itself)."""
    b, k, t_len = sig.shape
    if mu.shape != (b, k, t_len, 2) or log_p.shape != (b, k) or origin.shape != (b, 2) \
            or rot.shape != (b, 2, 2):
        raise ValueError(f"finish: inconsistent shapes mu {tuple(mu.shape)}, sig "
                         f"{tuple(sig.shape)}, log_p {tuple(log_p.shape)}")
    for name, t in (("mu", mu), ("sig", sig), ("log_p", log_p), ("origin", origin),
                    ("rot", rot)):
        _check(f"finish {name}", t, torch.float32, t.numel())
    world = torch.empty(b, k + 1, t_len, 2)
    ml_sig = torch.empty(b, t_len)
    prob = torch.empty(b, k)
    lib.gp3_finish(b, k, t_len, int(expected), mu.data_ptr(), sig.data_ptr(), log_p.data_ptr(),
                   origin.data_ptr(), rot.data_ptr(), world.data_ptr(), ml_sig.data_ptr(),
                   prob.data_ptr())
    w = world.numpy()
    return w[:, 0], ml_sig.numpy(), w[:, 1:], sig.numpy(), prob.numpy()
