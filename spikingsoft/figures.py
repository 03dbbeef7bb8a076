"""Draw the paper's DTS-neuron figures: `python -m spikingsoft.figures [--out docs]`.

    dts_figure3.png  the sine-input example (Fig. 3): input, weighted input, membrane potential, thresholds, spikes
    dts_figure2.png  the car on a spring driven by one neuron (Fig. 2 b and c): phase portraits q vs q̇ from
                     several initial states (blue dots), the late-time cycle in black, and q(t)

The numbers come from `spikingsoft.controllers.dts_examples`; matplotlib draws off-screen (Agg).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402  (after the backend choice)

import torch  # noqa: E402

from .controllers.dts_examples import (  # noqa: E402
    FIG2,
    FIG2_CASES,
    FIG3_C_Q,
    FIG3_DT,
    FIG3_FREQUENCY,
    FIG3_PHASES,
    FIG3_TAU,
    cycle_stats,
    figure2_example,
    figure3_example,
)

PHASE_LABELS = ("triggers: $u_n<0<u_p$", "stops: $0<u_n<u_p$", "mirror: $u_n<u_p<0$")


def draw_figure3(path: Path) -> Path:
    """Fig. 3: one DTS neuron (C_q = 10, τ = 0.1 s, dt = 1 ms) fed a sine for 2 s under three threshold phases."""
    r = {k: v.numpy() for k, v in figure3_example().items()}
    t = r["t"]
    fig = Figure(figsize=(11, 8), layout="constrained")
    ax_q, ax_u, ax_o = fig.subplots(3, 1, sharex=True, height_ratios=(1, 2.2, 1))
    shades = ("#f2f2f2", "#e6eef8", "#f8ece6")
    for ax in (ax_q, ax_u, ax_o):
        for (start, end, _lo, _hi), shade in zip(FIG3_PHASES, shades):
            ax.axvspan(start, end, color=shade, zorder=0)
        ax.grid(alpha=0.3)

    ax_q.plot(t, r["q"], color="tab:orange", lw=1.5, label="input $q$")
    ax_q.set_ylabel("$q$")
    ax_q.legend(loc="upper right", fontsize=9)
    fig.suptitle(f"DTS neuron, sine input ({FIG3_FREQUENCY:g} Hz): $C_q$ = {FIG3_C_Q:g}, "
                 f"$\\tau$ = {FIG3_TAU:g} s, dt = {FIG3_DT:g} s")
    for (start, end, _lo, _hi), label in zip(FIG3_PHASES, PHASE_LABELS):
        ax_q.text((start + end) / 2, 1.12, label, ha="center", va="bottom", fontsize=9,
                  transform=ax_q.get_xaxis_transform())

    ax_u.plot(t, r["weighted"], color="tab:red", lw=2.4, label=r"weighted input $\frac{dt}{\tau}C_q q$")
    ax_u.plot(t, r["u"], color="black", lw=0.7, label="membrane potential $u$")  # on top: where u equals the input
    ax_u.step(t, r["u_p"], where="post", color="tab:blue", ls="--", lw=1.2, label="$u_p$")
    ax_u.step(t, r["u_n"], where="post", color="tab:green", ls="--", lw=1.2, label="$u_n$")
    t_stop = 4 / 3 + math.asin(0.25) / (1.5 * math.pi)
    ax_u.axvline(t_stop, color="gray", ls=":", lw=1)
    ax_u.annotate("weighted input\ncrosses $u_n$:\n+1 train stops", (t_stop, 0.025), (t_stop - 0.32, 0.16),
                  fontsize=8, arrowprops=dict(arrowstyle="->", color="gray"))
    ax_u.set_ylabel("potential")
    ax_u.set_ylim(-0.23, 0.23)
    ax_u.legend(loc="lower left", fontsize=8, ncol=3)

    o = r["o"]
    pos, neg = o > 0, o < 0
    ax_o.vlines(t[pos], 0, 1, color="tab:red", lw=0.6, label="+1 spikes")
    ax_o.vlines(t[neg], -1, 0, color="tab:blue", lw=0.6, label="-1 spikes")
    ax_o.set_ylim(-1.3, 1.3)
    ax_o.set_yticks([-1, 0, 1])
    ax_o.set_ylabel("output $o$")
    ax_o.set_xlabel("time (s)")
    ax_o.set_xlim(t[0], t[-1] + FIG3_DT)
    ax_o.legend(loc="lower left", fontsize=8, ncol=2)
    fig.savefig(path, dpi=120)
    return path


def draw_figure2(path: Path, seconds: float = 30.0) -> Path:
    """Fig. 2 b and c: phase portraits of the DTS-driven mass-spring-damper from several initial states."""
    fig = Figure(figsize=(12, 8.5), layout="constrained")
    axes = fig.subplots(2, 2, height_ratios=(2, 1))
    s = FIG2
    colors = ("tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:cyan", "tab:olive")
    late = int(round(5.0 / s.dt))
    for col, case in enumerate("bc"):
        u_n, u_p = FIG2_CASES[case]
        x, v, starts = figure2_example(case, seconds=seconds)
        amp, period, centre = cycle_stats(x[-late:], s.dt)
        ax, ax_t = axes[0, col], axes[1, col]
        t = torch.arange(x.shape[0], dtype=x.dtype) * s.dt
        shown = int(round(min(seconds, 10.0) / s.dt)) + 1
        for j in range(x.shape[1]):
            c = colors[j % len(colors)]
            ax.plot(x[:, j], v[:, j], color=c, lw=0.5, alpha=0.8)
            ax_t.plot(t[:shown], x[:shown, j], color=c, lw=0.7)
        ax.plot(x[-late:, 0], v[-late:, 0], color="black", lw=1.6, label="late-time cycle (last 5 s)")
        inset = ax.inset_axes((0.1, 0.06, 0.27, 0.27))  # the last 5 s of every trajectory, zoomed in
        for j in range(x.shape[1]):
            inset.plot(x[-late:, j], v[-late:, j], color=colors[j % len(colors)], lw=0.5)
        inset.set_title("last 5 s, all starts", fontsize=7, pad=2)
        inset.tick_params(labelsize=6)
        inset.locator_params(nbins=4)
        ax.plot(starts[:, 0], starts[:, 1], "o", color="tab:blue", ms=6, label="initial states", zorder=5)
        ax.set_title(f"{case}: $u_n$ = {u_n:g}, $u_p$ = {u_p:g}   (amplitude {float(amp.median()):.3f} m, "
                     f"period {float(period.median()):.3f} s)", fontsize=10)
        ax.set_xlabel("position $q$ (m)")
        ax.set_ylabel(r"velocity $\dot q$ (m/s)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        ax_t.set_xlabel("time (s)")
        ax_t.set_ylabel("$q$ (m)")
        ax_t.grid(alpha=0.3)
        if case == "b":  # above this position a reset potential exceeds u_p: the neuron pushes with -C_t every step
            ax_t.axhline(s.reset_position(u_p), color="gray", ls=":", lw=1)
            ax.axvline(s.reset_position(u_p), color="gray", ls=":", lw=1)
    fig.suptitle(f"Mass-spring-damper driven by one DTS neuron: m = {s.m:g} kg, k = {s.k:g} N/m, d = {s.d:g} N s/m, "
                 f"$C_q$ = {s.c_q:g} /m, $C_t$ = {s.c_t:g} N, $\\tau$ = {s.tau:g} s, dt = {s.dt:g} s", fontsize=11)
    fig.savefig(path, dpi=110)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m spikingsoft.figures", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs", help="folder for the PNGs (created if missing; default: docs)")
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated time for Fig. 2, s (default 30)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for p in (draw_figure3(out / "dts_figure3.png"), draw_figure2(out / "dts_figure2.png", args.seconds)):
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
