"""Build and load the fused C++ loop (`snake_loop.cpp`) with the system's C++ compiler, once per source and ISA.

The library is compiled against torch's headers (ATen's `Vectorized` with its Sleef vector maths, the same
functions inductor's CPU kernels call) for the widest instruction set torch reports for this CPU, and linked to
torch's own libraries. It is cached under `$SPIKINGSOFT_CACHE` (default `~/.cache/spikingsoft`), named by a hash
of the source, the flags and the compiler, and written atomically, so parallel jobs can build it at once. A build
takes a few seconds.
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

SOURCE = Path(__file__).with_name("snake_loop.cpp")
ARITHMETIC = 2
"""The version of the kernel's arithmetic, raised whenever a change to `snake_loop.cpp` moves its results at
round-off: 1 up to 2026-12-18 (ω's damping factor as pow(b, e)), 2 since (as exp(e log b): 1.35-1.39x the env
steps per second at 64 snakes). The rod is chaotic: a one-ulp change turns a third of a spiking policy's
evaluation episodes into others, with success rates over 1000 targets the same to within their noise
(results/round_off/). Evaluations record this version (`TargetReaching.physics`), so a committed evaluation is
replayed episode for episode only under the arithmetic that made it (tests/test_results.py)."""

_ISA_FLAGS = {
    "AVX512": ["-mavx512f", "-mavx512dq", "-mavx512vl", "-mavx512bw", "-mfma", "-DCPU_CAPABILITY_AVX512"],
    "AVX2": ["-mavx2", "-mfma", "-DCPU_CAPABILITY_AVX2"],
}
_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_error: str | None = None


class BuildError(RuntimeError):
    """The fused loop could not be built or loaded here (no compiler, or it failed); the message says why."""


def _compiler() -> str:
    for name in (os.environ.get("CXX"), "g++", "c++", "clang++"):
        if name and shutil.which(name):
            return name
    raise BuildError("no C++ compiler found (set CXX or install g++)")


def _flags() -> tuple[list[str], str]:
    import torch

    cap = torch.backends.cpu.get_cpu_capability()
    isa = _ISA_FLAGS.get(cap, [])
    return ["-O3", "-std=c++17", "-shared", "-fPIC", "-ffp-contract=off", "-DNDEBUG", *isa,
            f"-DCPU_CAPABILITY={cap if isa else 'DEFAULT'}"], cap


def cache_dir() -> Path:
    return Path(os.environ.get("SPIKINGSOFT_CACHE", Path.home() / ".cache" / "spikingsoft"))


def library_path() -> Path:
    """Where the library for this source, compiler and ISA lives (built or not)."""
    import torch

    flags, cap = _flags()
    key = hashlib.sha256(SOURCE.read_bytes() + " ".join(flags).encode() + _compiler().encode()
                         + torch.__version__.encode()).hexdigest()[:16]
    return cache_dir() / f"snake_loop-{cap.lower()}-{key}.so"


def build() -> Path:
    """Compile the library if it is not cached; returns its path. Raises BuildError with the compiler's output."""
    from torch.utils.cpp_extension import TORCH_LIB_PATH, include_paths

    out = library_path()
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    flags, _ = _flags()
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=out.parent)
    os.close(fd)
    cmd = [_compiler(), *flags, *(f"-I{p}" for p in include_paths()), str(SOURCE), "-o", tmp,
           f"-L{TORCH_LIB_PATH}", "-ltorch_cpu", "-lc10", f"-Wl,-rpath,{TORCH_LIB_PATH}"]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise BuildError(f"compiling {SOURCE.name} failed:\n{r.stderr[-2000:]}")
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def load() -> ctypes.CDLL:
    """The loaded library (built on first use), with its functions' signatures declared."""
    global _lib, _error
    with _lock:
        if _lib is not None:
            return _lib
        if _error is not None:
            raise BuildError(_error)
        try:
            lib = ctypes.CDLL(str(build()))
        except (BuildError, OSError) as e:
            _error = str(e)
            raise BuildError(_error) from None
        for name in ("spikingsoft_loop_f32", "spikingsoft_loop_f64"):
            fn = getattr(lib, name)
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64]
        lib.spikingsoft_lanes_f32.restype = ctypes.c_int
        _lib = lib
        return lib
