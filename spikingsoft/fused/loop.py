"""The task's inner loop (controller -> substep -> destruction and target checks) for many substeps in one call.

`FusedLoop.run(ls, prep, target, k)` gives what k calls of `spikingsoft.task.control_substep` give, to round-off,
from the C++ transcription in `snake_loop.cpp`: the torch code stays the readable reference and the tests compare
the two (and PyElastica). The batch is split into contiguous ranges stepped by `threads` worker threads (the
library releases the GIL), each rod group keeping its state in L1 for all k substeps, so threads meet once per
call rather than once per substep.

CPU only; float32 or float64; the friction plane as `SnakeConfig` builds it (normal +z, no static friction) or no
ground; the dts, torque and cpg controllers. `unsupported_reason` says what else is not covered.
"""

from __future__ import annotations

import ctypes
import math
from concurrent.futures import ThreadPoolExecutor

import torch
from torch import Tensor

from ..controllers import Controller
from ..controllers.cpg import CPGController
from ..controllers.dts import DTSController
from ..controllers.torque import TorqueController
from ..loop_state import LoopState
from ..physics import RodState, Snake
from .build import load

CONTROLLER_KIND = {TorqueController: 0, DTSController: 1, CPGController: 2}


class _Params(ctypes.Structure):
    _fields_ = [(k, ctypes.c_int64) for k in ("N", "m", "n", "B", "substeps", "controller", "has_plane",
                                                       "freeze_reached")] + [
        (k, ctypes.c_double) for k in ("dt", "damp_v", "plane_k", "plane_nu", "mu_f", "mu_b", "mu_s", "slip_tol",
                                       "surface_tol", "origin_z", "dil_lo", "dil_hi", "success_r2")
    ] + [("c", ctypes.c_double * 8), ("rod", ctypes.c_void_p)]


class _Buffers(ctypes.Structure):
    _fields_ = [("x", ctypes.c_void_p), ("v", ctypes.c_void_p), ("Q", ctypes.c_void_p), ("w", ctypes.c_void_p),
                ("ctrl", ctypes.c_void_p * 4), ("prep", ctypes.c_void_p * 2), ("target", ctypes.c_void_p),
                ("destroyed", ctypes.c_void_p), ("reached", ctypes.c_void_p), ("active", ctypes.c_void_p),
                ("silent", ctypes.c_void_p), ("torque", ctypes.c_void_p),
                ("effort", ctypes.c_void_p), ("work", ctypes.c_void_p)]


def unsupported_reason(snake: Snake, controller: Controller) -> str | None:
    """Why the fused loop cannot run this snake and controller (None if it can)."""
    if snake.device.type != "cpu":
        return f"it runs on the CPU only (device is {snake.device})"
    if snake.dtype not in (torch.float32, torch.float64):
        return f"dtype {snake.dtype} is not float32 or float64"
    if type(controller) not in CONTROLLER_KIND:
        return f"controller {controller.name!r} has no fused version"
    plane = snake.params.plane
    if plane is not None:
        if tuple(plane.normal) != (0.0, 0.0, 1.0) or plane.origin[:2] != (0.0, 0.0):
            return "the friction plane is not the x-y plane with normal +z"
        if any(c != 0.0 for c in plane.static_mu):
            return "static friction is not fused (snake.static_mu must be 0)"
    if snake.cfg.nodes < 3:
        return "a segment needs at least 3 elements"
    return None


def _pack_rod(snake: Snake) -> Tensor:
    """The rod constants in the order `snake_loop.cpp` (Loop::Loop) reads them, in the snake's dtype."""
    r, sp = snake.params.rod, snake.params
    parts = [r.mass, r.volume, r.rest_lengths, r.rest_voronoi_lengths, r.inertia, r.inv_inertia, r.shear, r.bend,
             sp.damp_w, sp.gravity_forces]
    return torch.cat([t.reshape(-1) for t in parts]).to(snake.dtype).contiguous()


def _ptr(t: Tensor) -> int:
    return t.data_ptr()


class FusedLoop:
    """Runs `control_substep` k times per call for one snake, controller and success radius."""

    def __init__(self, snake: Snake, controller: Controller, success_radius: float, freeze_reached: bool = True):
        reason = unsupported_reason(snake, controller)
        if reason:
            raise ValueError(f"the fused loop cannot run this configuration: {reason}")
        self.lib = load()
        self.fn = self.lib.spikingsoft_loop_f32 if snake.dtype == torch.float32 else self.lib.spikingsoft_loop_f64
        self.lanes = 64 // torch.empty((), dtype=snake.dtype).element_size()  # a multiple of any SIMD width here
        self.snake, self.controller = snake, controller
        self._rod = _pack_rod(snake)
        cfg, sp = snake.cfg, snake.params
        p = _Params()
        p.N, p.m, p.n = cfg.n_elements, cfg.segments, cfg.nodes
        p.controller = CONTROLLER_KIND[type(controller)]
        p.dt, p.damp_v = sp.dt, sp.damp_v
        p.dil_lo, p.dil_hi = sp.dilatation_bounds
        p.success_r2 = success_radius**2
        p.freeze_reached = int(freeze_reached)
        plane = sp.plane
        p.has_plane = plane is not None
        if plane is not None:
            p.plane_k, p.plane_nu = plane.k, plane.nu
            p.mu_f, p.mu_b, p.mu_s = plane.kinetic_mu
            p.slip_tol, p.surface_tol, p.origin_z = plane.slip_velocity_tol, plane.surface_tol, plane.origin[2]
        c = controller
        if isinstance(c, DTSController):
            dtt = c.dt / c.tau
            consts = [1.0 - dtt, dtt * c.c_q, c.c_t]
        elif isinstance(c, CPGController):
            consts = [c.c_t * c.amplitude, c.mutual_inhibition, c.self_inhibition, c.tau_r, c.tau_a, c.w_ahead,
                      c.w_behind, c.dt]
        else:
            consts = []
        for i, v in enumerate(consts):
            p.c[i] = v
        p.rod = _ptr(self._rod)
        self.params = p
        self._pool: ThreadPoolExecutor | None = None
        self._pool_size = 0

    def _ranges(self, B: int, threads: int) -> list[tuple[int, int]]:
        """[lo, hi) batch ranges, one per thread, aligned to the SIMD groups."""
        groups = math.ceil(B / self.lanes)
        k = max(1, min(threads, groups))
        cuts = [min(B, round(groups * i / k) * self.lanes) for i in range(k + 1)]
        return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]

    def run(self, ls, prep: tuple[Tensor, ...], target: Tensor, substeps: int, threads: int | None = None):
        """ls: a `LoopState` (batch last), prep the controller's per-step constants, target (2, B).

        Returns the LoopState after `substeps` substeps; the inputs are not modified (the outputs are new tensors).
        """
        dtype = self.snake.dtype
        own = lambda t: t.to(dtype).contiguous().clone()
        rod = RodState(*(own(t) for t in ls.rod))
        ctrl = tuple(own(t) for t in ls.ctrl)
        prep = tuple(t.to(dtype).contiguous() for t in prep)
        target = target.to(dtype).contiguous()
        destroyed, reached = ls.destroyed.clone().contiguous(), ls.reached.clone().contiguous()
        active, silent, torque = own(ls.active), own(ls.silent), own(ls.torque)
        effort, work = own(ls.effort), own(ls.work)
        B = rod.x.shape[-1]
        for t in (*rod, *ctrl, *prep, target, active, silent, torque, effort, work):
            assert t.shape[-1] == B and t.dtype == dtype
        io = _Buffers()
        io.x, io.v, io.Q, io.w = (_ptr(t) for t in rod)
        for i, t in enumerate(ctrl):
            io.ctrl[i] = _ptr(t)
        for i, t in enumerate(prep[:2]):
            io.prep[i] = _ptr(t)
        io.target, io.destroyed, io.reached = _ptr(target), _ptr(destroyed), _ptr(reached)
        io.active, io.silent, io.torque = _ptr(active), _ptr(silent), _ptr(torque)
        io.effort, io.work = _ptr(effort), _ptr(work)
        p = _Params.from_buffer_copy(self.params)
        p.B, p.substeps = B, substeps
        threads = torch.get_num_threads() if threads is None else threads
        ranges = self._ranges(B, threads)
        pp, pio = ctypes.byref(p), ctypes.byref(io)
        if len(ranges) == 1:
            codes = [self.fn(pp, pio, *ranges[0])]
        else:
            if self._pool is None or self._pool_size != len(ranges):
                if self._pool is not None:
                    self._pool.shutdown()
                self._pool = ThreadPoolExecutor(len(ranges), thread_name_prefix="spikingsoft-loop")
                self._pool_size = len(ranges)
            codes = list(self._pool.map(lambda r: self.fn(pp, pio, *r), ranges))
        if any(codes):
            raise RuntimeError(f"the fused loop refused its arguments (codes {codes})")
        return LoopState(rod, ctrl, destroyed, reached, active, silent, torque, effort, work)
