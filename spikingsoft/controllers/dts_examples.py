"""The paper's two DTS-neuron examples: the sine-input illustration (Fig. 3) and the car on a spring (Fig. 2).

Fig. 3 feeds one neuron a sine q(t) while the thresholds switch at 1 s and at 1.5 s:
    0   <= t < 1   s: u_n = -0.1,   u_p = 0.1     (opposite signs: the input *triggers* spikes of both signs)
    1   <= t < 1.5 s: u_n = 0.025,  u_p = 0.125   (both positive: +1 every step until the input *stops* it)
    1.5 <= t < 2   s: u_n = -0.125, u_p = -0.025  (both negative: the mirror case, -1 every step)
with C_q = 10, τ = 0.1 s, dt = 1e-3 s, so the weighted input (dt/τ)·C_q·q = 0.1·q lives on the thresholds' scale.

Fig. 2 closes the loop through a mechanical oscillator: a car of mass m on a spring k and a damper d, whose
position q is the input of one DTS neuron and whose driving force is the neuron's output C_t·o. The paper gives
no numbers for it; `FIG2` holds the ones chosen here (see its docstring for what they give and how they were found).

All functions are pure torch; shapes are given as (T,) for time series and (T, K) for K trajectories.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from .dts_neuron import dts_step, simulate

# ----------------------------------------------------------------------------------------------------------------
# Fig. 3: one neuron, sine input, three threshold phases
# ----------------------------------------------------------------------------------------------------------------

FIG3_C_Q = 10.0
"""Input gain C_q of Fig. 3 (per unit of q)."""
FIG3_TAU = 0.1
"""Membrane time constant τ of Fig. 3, s."""
FIG3_DT = 1e-3
"""Sampling interval dt of Fig. 3, s."""
FIG3_FREQUENCY = 0.75
"""Sine frequency, Hz. At 0.75 Hz the 0-1 s window holds a positive and a negative lobe (spikes of both signs);
in 1-1.5 s the sine rises from -1 through 0.25, so the +1 train runs for most of the window and stops at
t* = 4/3 + asin(0.25)/(1.5π) ≈ 1.38695 s when 0.1·q exceeds u_n = 0.025; in 1.5-2 s the sine stays positive,
so the weighted input stays above u_p = -0.025 and the neuron emits -1 on every step."""
FIG3_PHASES = ((0.0, 1.0, -0.1, 0.1), (1.0, 1.5, 0.025, 0.125), (1.5, 2.0, -0.125, -0.025))
"""(start s, end s, u_n, u_p) for the three threshold phases of Fig. 3."""


def figure3_inputs(dt: float = FIG3_DT, seconds: float = 2.0, frequency: float = FIG3_FREQUENCY,
                   amplitude: float = 1.0, dtype: torch.dtype = torch.float64
                   ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Time axis, sine input and threshold schedules of Fig. 3.

    Returns (t, q, u_n, u_p), each of shape (T,) with T = round(seconds/dt): t_k = k·dt in s, q_k =
    amplitude·sin(2π·frequency·t_k) (dimensionless, like a deformation in rad), and the thresholds of
    `FIG3_PHASES` (phase boundaries are taken on the step index, k < round(1/dt) etc., so they are exact).
    Beyond the last phase's end the last phase's thresholds are kept.
    """
    n = int(round(seconds / dt))
    k = torch.arange(n, dtype=dtype)
    t = k * dt
    q = amplitude * torch.sin(2.0 * math.pi * frequency * t)
    u_n = torch.empty(n, dtype=dtype)
    u_p = torch.empty(n, dtype=dtype)
    for start, _end, lo, hi in FIG3_PHASES:
        first = int(round(start / dt))
        u_n[first:] = lo
        u_p[first:] = hi
    return t, q, u_n, u_p


def figure3_example(dt: float = FIG3_DT, seconds: float = 2.0, frequency: float = FIG3_FREQUENCY,
                    c_q: float = FIG3_C_Q, tau: float = FIG3_TAU) -> dict[str, Tensor]:
    """Run the Fig. 3 neuron. Returns t, q, weighted = (dt/τ)·C_q·q, u, o, u_n, u_p, each (T,).

    u is the membrane potential after the update of step k and o ∈ {-1, 0, +1} its output at that step.
    """
    t, q, u_n, u_p = figure3_inputs(dt, seconds, frequency)
    u, o = simulate(q, u_n, u_p, c_q, tau, dt)
    return {"t": t, "q": q, "weighted": (dt / tau) * c_q * q, "u": u, "o": o, "u_n": u_n, "u_p": u_p}


# ----------------------------------------------------------------------------------------------------------------
# Fig. 2: a car on a spring and a damper, driven by one DTS neuron
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MassSpringDamper:
    """A car of mass m on a spring k and a damper d, driven by the force C_t·o of one DTS neuron reading q.

        m q̈ = -k q - d q̇ + C_t o,    o from `dts_step` with input q (gain C_q, time constant τ)

    Units: q in m, m in kg, k in N/m, d in N·s/m, C_t in N per spike, C_q in 1/m, τ and dt in s. Only k/m,
    d/m, C_t/m and C_q·C_t matter (q scales as 1/C_q), so m = 1 kg and C_q = 10/m (as in Fig. 3) lose nothing.
    """

    m: float = 1.0
    k: float = 3.0
    d: float = 2.5
    c_q: float = 10.0
    c_t: float = 200.0
    tau: float = 0.5
    dt: float = 1e-3

    def reset_position(self, u: float) -> float:
        """The position q at which the reset potential (dt/τ)·C_q·q equals u, m.

        Case b (u_n = -0.1, u_p = -0.025): above reset_position(u_p) = -1.25 m a reset potential exceeds u_p, so
        the neuron pushes with -C_t on every step; below it, it fires +1 at a rate growing with |q|.
        """
        return u * self.tau / (self.dt * self.c_q)

    def dead_zone(self, u_p: float) -> float:
        """Thresholds ±u_p (case c: 0.0025): |q| < u_p/C_q never fires (u's steady state C_q·q stays inside), m."""
        return u_p / self.c_q


FIG2 = MassSpringDamper()
"""Parameters chosen for Fig. 2: m = 1 kg, k = 3 N/m, d = 2.5 N·s/m, C_q = 10 /m, C_t = 200 N, τ = 0.5 s, dt = 1 ms.

Found by a numerical search over k/m ∈ [0.1, 100] /s², d/m ∈ [0.03, 8] /s, C_t·C_q/m ∈ [30, 12000] and
τ ∈ [0.01, 5] s (throw-away scripts, not in the package). With them both threshold cases settle within ~15 s,
from rest or from far out, onto a self-sustained oscillation of ~0.2 s period (165-200 steps, not a chattering
fixed point):
  case b  around q ≈ -1.32 m, straddling reset_position(u_p) = -1.25 m, half peak-to-peak ≈ 0.13 m;
  case c  around q = 0, half peak-to-peak ≈ 0.04 m (≈ 160 dead zones; inside the rate-coded range |q| < 0.125 m).
The attractor is a thin band, not one curve. The loop locks onto one of many neighbouring spike patterns
(case c: distinct periodic orbits with different spike counts per cycle; case b: cycles that differ from one to
the next), so over 200 random initial states (`cycle_stats` over 20-30 s) the late values spread over
  case b  amplitude 0.125-0.134 m (median 0.133, -6 %/+0.3 %), period 0.192-0.200 s (median 0.197, ±2 %);
  case c  amplitude 0.033-0.046 m (median 0.040, -17 %/+15 %), period 0.166-0.174 s (median 0.171, -3 %/+2 %);
against amplitudes of 0.09-1.1 m (b) and 0.033-0.19 m (c) at 0.5-2.5 s. No parameters in the searched range
narrowed case c's amplitude band below about ±7 %; lower damping widened it. Case b needs
C_t > k·|reset_position(u_p)|, else a stable equilibrium at q = -C_t/k (o = -1 on every step) absorbs everything;
C_t·dt/d sets the amplitude scale. Case c also keeps the rest state (|q| inside the dead zone, small q̇) as a
second, trivial attractor.
"""

FIG2_CASES: dict[str, tuple[float, float]] = {"b": (-0.1, -0.025), "c": (-0.0025, 0.0025)}
"""(u_n, u_p) of the paper's Fig. 2 b and c."""

FIG2_INITIAL_STATES: dict[str, tuple[tuple[float, float], ...]] = {
    "b": ((0.0, 0.0), (-1.3, 0.0), (1.5, 0.0), (-3.5, 0.0), (0.0, -12.0), (-1.0, 10.0)),
    "c": ((0.005, 0.0), (0.0, 0.2), (0.3, 0.0), (-0.15, 0.0), (0.0, -6.0), (0.1, 4.0)),
}
"""(q0 m, q̇0 m/s) per case: at rest or near the cycle's centre, and well outside the cycle in q or q̇."""


def mass_spring_damper(x0: Tensor, v0: Tensor, u_n: float | Tensor, u_p: float | Tensor,
                       system: MassSpringDamper = FIG2, seconds: float = 30.0, return_spikes: bool = False
                       ) -> tuple[Tensor, Tensor] | tuple[Tensor, Tensor, Tensor]:
    """Simulate K cars (one per initial state), each driven by its own DTS neuron, by semi-implicit Euler.

    x0, v0: initial position (m) and velocity (m/s), shape (K,); u_n, u_p: thresholds (floats or broadcastable
    to (K,)). The neuron starts at u = 0, o = 0. Step k (dt = system.dt):
        (u, o) = dts_step(u, o, x^k, ...)            the neuron reads the position q^k = x^k
        v^{k+1} = v^k + dt·(-k x^k - d v^k + C_t o)/m
        x^{k+1} = x^k + dt·v^{k+1}
    Returns x, v of shape (T+1, K) with T = round(seconds/dt) (row 0 the initial state), and with
    return_spikes also o (T+1, K), the output that drove step k in row k (row T is zero).
    """
    s = system
    x = x0.clone()
    v = torch.as_tensor(v0, dtype=x.dtype).clone()
    u_n = torch.as_tensor(u_n, dtype=x.dtype)
    u_p = torch.as_tensor(u_p, dtype=x.dtype)
    n = int(round(seconds / s.dt))
    xs = torch.empty((n + 1,) + x.shape, dtype=x.dtype)
    vs = torch.empty_like(xs)
    os_ = torch.zeros_like(xs)
    xs[0], vs[0] = x, v
    u = torch.zeros_like(x)
    o = torch.zeros_like(x)
    dt, dt_over_tau = s.dt, s.dt / s.tau
    km, dm, cm = s.k / s.m, s.d / s.m, s.c_t / s.m
    for i in range(n):
        u, o = dts_step(u, o, x, u_n, u_p, s.c_q, dt_over_tau)
        v = v + dt * (cm * o - km * x - dm * v)
        x = x + dt * v
        xs[i + 1], vs[i + 1], os_[i] = x, v, o
    return (xs, vs, os_) if return_spikes else (xs, vs)


def cycle_stats(x: Tensor, dt: float) -> tuple[Tensor, Tensor, Tensor]:
    """Amplitude, period and centre of oscillations x (W, K) over a window of W samples dt apart.

    amplitude: half the peak-to-peak range (m); centre: the range's midpoint (m); period (s): the mean spacing of
    upward crossings of centre + amplitude/10, each counted only after the signal went below centre - amplitude/10
    (a hysteresis band, so one crossing is one cycle even when cycles differ in size); NaN where fewer than 3.
    """
    hi, lo = x.amax(0), x.amin(0)
    amp, centre = (hi - lo) / 2, (hi + lo) / 2
    f = (x - centre) / amp.clamp_min(torch.finfo(x.dtype).tiny)
    state = torch.where(f > 0.1, 1, torch.where(f < -0.1, -1, 0))
    idx = torch.arange(x.shape[0]).unsqueeze(1).expand_as(state)
    last = torch.where(state != 0, idx, torch.zeros_like(idx)).cummax(0).values
    held = torch.gather(state, 0, last)  # the last non-zero state: hysteresis memory
    up = (held[:-1] == -1) & (held[1:] == 1)
    count = up.sum(0)
    steps = torch.arange(1, x.shape[0]).unsqueeze(1).expand_as(up)
    first = torch.where(up, steps, torch.full_like(steps, x.shape[0])).amin(0)
    final = torch.where(up, steps, torch.full_like(steps, -1)).amax(0)
    period = (final - first).to(x.dtype) * dt / (count - 1).clamp_min(1).to(x.dtype)
    period = torch.where(count >= 3, period, torch.full_like(period, float("nan")))
    return amp, period, centre


def figure2_example(case: str, system: MassSpringDamper = FIG2, seconds: float = 30.0
                    ) -> tuple[Tensor, Tensor, Tensor]:
    """Trajectories of Fig. 2 b or c from `FIG2_INITIAL_STATES`: x, v (T+1, K) and the initial states (K, 2)."""
    u_n, u_p = FIG2_CASES[case]
    starts = torch.tensor(FIG2_INITIAL_STATES[case], dtype=torch.float64)
    x, v = mass_spring_damper(starts[:, 0], starts[:, 1], u_n, u_p, system, seconds)
    return x, v, starts
