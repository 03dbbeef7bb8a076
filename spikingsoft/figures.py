"""Draw the paper's Figs. 2 and 3 (the DTS neuron), Fig. 4 (training curves) and Figs. 5 and 6 (episodes of the
shipped policies as after-images) as PNGs, and the README's GIF.

    python -m spikingsoft.figures [--out docs] [--seconds S]              Figs. 2 and 3
    python -m spikingsoft.figures figure4 RUN_OR_FOLDER [...] [--by method|size|both] [--out docs] [--smooth K]
    python -m spikingsoft.figures figure5 [--out docs] [--every S]        Fig. 5: dts_3x3 on targets around the start
    python -m spikingsoft.figures figure6 [--out docs] [--every S]        Fig. 6: cpg, vanilla (±0.1, ±50), dts on
                                                                          (9, -4) and (12.5, 5)
    python -m spikingsoft.figures gif [--policy dts_3x3] [--target X Y] [--out docs/dts_3x3.gif]

    dts_figure3.png  the sine-input example (Fig. 3): input, weighted input, membrane potential, thresholds, spikes
    dts_figure2.png  the car on a spring driven by one neuron (Fig. 2 b and c): phase portraits q vs q̇ from
                     several initial states (blue dots), the late-time cycle in black, and q(t)
    figure4_method.png  training episode reward against frames, mean ± std across seeds, one curve per controller
                        (snake 3x3 runs only)
    figure4_size.png    the same, one curve per snake size (dts runs only)
    figure5.png         dts_3x3 on FIG5_TARGETS: top views (first row) and diagonal views (second row)
    figure6.png         the shipped cpg_3x3, torque_3x3, torque50_3x3 and dts_3x3 (rows) on (9, -4) and (12.5, 5),
                        each a top view and a diagonal view (columns)

Figs. 5 and 6 play the shipped policies (`pretrained/`) as evaluate.py does (50 s, deterministic) and draw each
episode with `spikingsoft.render.afterimages`: the body every `--every` s (default 2), fading from faint to the
opaque last pose (the touch, or 50 s), over the head's path and the target at its true radius (0.25 m), the ring
the training disk (radius 8 m around (4, 0)).

Figs. 2 and 3 come from `spikingsoft.controllers.dts_examples`; Fig. 4 from training run folders (any folder
holding checkpoint.pt below the given paths; its identity says controller and snake, its CSV logs the curve).
matplotlib draws off-screen (Agg).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402  (after the backend choice)

import numpy as np  # noqa: E402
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
from .controllers import method_name  # noqa: E402
from .errors import USER_ERRORS, ConfigError  # noqa: E402
from .evaluate_cmd import point_text  # noqa: E402
from .files import save_figure  # noqa: E402
from .training import checkpoint as ckpt_io  # noqa: E402
from .training.logs import read_scalars  # noqa: E402
from .video import outcome_text as outcome  # noqa: E402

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
    save_figure(fig, path, dpi=120)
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
    save_figure(fig, path, dpi=110)
    return path


# --- Fig. 4: training curves -----------------------------------------------------------------------------------

METHOD_SNAKE = "3x3"
"""Fig. 4 left compares controllers on the paper's standard snake (segments x nodes)."""
SIZE_CONTROLLER = "dts"
"""Fig. 4 right compares snake sizes under the SpikingSoft (DTS) controller."""
METHOD_ORDER = ("dts", "torque", "torque50", "cpg")
"""Fig. 4 left's controllers in the order of Table I's rows (results/tables_joint.py), so a row has one colour in both
of Table I's figures."""
GRID_POINTS = 200
GROUPINGS = {"method": ("method", "snake", METHOD_SNAKE, "by controller (snake 3x3)"),
             "size": ("snake", "controller", SIZE_CONTROLLER, "by snake size, segments x nodes (dts controller)")}
"""by -> (identity key grouped on, identity key filtered on, the value kept, title words); a method is a controller
and the settings that make it one of its own (`controllers.method_name`: "torque50" for vanilla torque at ±50)."""


class Curve(NamedTuple):
    """One group's curve on a common grid: frames (count), mean and std (population, ddof=0) of the smoothed
    episode reward across seeds, the number of seeds, and each seed's final frame count."""

    frames: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n_seeds: int
    ends: tuple[float, ...]


def find_runs(paths: list[str | Path]) -> list[Path]:
    """Run folders (those holding checkpoint.pt) at or below each path; a path with none exits in one sentence."""
    runs: list[Path] = []
    for given in paths:
        p = Path(given).expanduser()
        if p.is_file() and p.name == ckpt_io.FILENAME:
            found = [p.parent]
        elif p.is_dir():
            found = sorted(f.parent for f in p.rglob(ckpt_io.FILENAME) if f.is_file())
        else:
            raise SystemExit(f"error: {str(given)!r} is neither a folder nor a {ckpt_io.FILENAME}; give training "
                             "run folders or the folders above them.")
        if not found:
            raise SystemExit(f"error: no training runs under {str(given)!r}: no folder there holds "
                             f"{ckpt_io.FILENAME}.")
        runs += [r for r in found if r not in runs]
    return runs


def smoothed(values: np.ndarray, k: int) -> np.ndarray:
    """Trailing moving average over the last k logged values (fewer at the start)."""
    c = np.cumsum(np.concatenate(([0.0], values)))
    i = np.arange(1, len(values) + 1)
    lo = np.maximum(i - k, 0)
    return (c[i] - c[lo]) / (i - lo)


def _seed_curve(run: Path, smooth: int) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(frames, smoothed reward, final frames) of one run, or None (with a note) when it has no reward rows."""
    s = read_scalars(run)
    frames = dict(s.get("frames", []))
    rows = sorted((it, v) for it, v in s.get("episode_reward", []) if it in frames and math.isfinite(v))
    if not rows:
        print(f"note: skipping {run}: it logged no episode_reward with frames")
        return None
    x = np.array([frames[it] for it, _ in rows], dtype=float)
    y = smoothed(np.array([v for _, v in rows], dtype=float), smooth)
    return x, y, float(max(frames.values()))


def _group_order(by: str, key: str) -> tuple:
    if by == "method":
        return (METHOD_ORDER.index(key) if key in METHOD_ORDER else len(METHOD_ORDER), key)
    try:  # sizes by node count, then segments
        seg, nodes = (int(n) for n in key.split("x"))
        return (seg * nodes, seg, key)
    except ValueError:
        return (math.inf, 0, key)


def reward_curves(runs: list[Path], by: str, smooth: int = 10) -> dict[str, Curve]:
    """{group: Curve} for by = "method" (controller, snake 3x3 runs) or "size" (snake, dts runs).

    Each seed's smoothed episode reward is interpolated onto GRID_POINTS frames from 0 to the smallest final
    frame count in its group (held at its first value before the first logged point).
    """
    if by not in GROUPINGS:
        raise ConfigError(f"by={by!r} is not a Fig. 4 grouping; use one of {', '.join(GROUPINGS)}.")
    if smooth < 1:
        raise ConfigError(f"smooth={smooth} must be a whole number of iterations >= 1.")
    key, other, wanted, _ = GROUPINGS[by]
    seeds: dict[str, list[tuple[Path, object]]] = {}
    for run in runs:
        try:
            ck = ckpt_io.load(run)
        except ConfigError as e:
            print(f"note: skipping {run}: {e}")
            continue
        controller = ck.get("config", {}).get("controller") or {"name": ck["identity"]["controller"]}
        ident = {**ck["identity"], "method": method_name(controller)}
        if ident.get(other) != wanted:
            continue
        seeds.setdefault(str(ident.get(key)), []).append((run, ck.get("config", {}).get("seed")))
    out: dict[str, Curve] = {}
    for group in sorted(seeds, key=lambda g: _group_order(by, g)):
        ids = [seed for _, seed in seeds[group]]
        if len(set(ids)) < len(ids):
            print(f"note: {by} {group}: some runs share a seed ({ids}); each counts as one seed")
        curves = [c for c in (_seed_curve(run, smooth) for run, _ in seeds[group]) if c is not None]
        if not curves:
            continue
        ends = tuple(end for _, _, end in curves)
        grid = np.linspace(0.0, min(ends), GRID_POINTS)
        ys = np.stack([np.interp(grid, x, y) for x, y, _ in curves])
        out[group] = Curve(grid, ys.mean(axis=0), ys.std(axis=0), len(curves), ends)
    return out


def _mega(frames: float) -> str:
    return f"{frames / 1e6:.3g}M"


def _legend(group: str, c: Curve) -> str:
    label = f"{group} ({c.n_seeds} seed{'s' if c.n_seeds != 1 else ''}"
    if max(c.ends) > min(c.ends):
        label += f"; runs end at {_mega(min(c.ends))}-{_mega(max(c.ends))} frames, drawn to the shortest"
    return label + ")"


def _draw_curves(curves: dict[str, Curve], path: Path, by: str, smooth: int) -> Path:
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    for group, c in curves.items():
        (line,) = ax.plot(c.frames, c.mean, lw=1.6, label=_legend(group, c))
        if c.n_seeds > 1:
            ax.fill_between(c.frames, c.mean - c.std, c.mean + c.std, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("frames")
    ax.set_ylabel("training episode reward")
    ax.set_title(f"Training reward {GROUPINGS[by][3]}\nmean ± std across seeds, "
                 f"trailing moving average over {smooth} iterations", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path, dpi=110)
    return path


def draw_figure4(runs: list[Path], path: Path, by: str, smooth: int = 10) -> Path:
    """Fig. 4 left (by="method") or right (by="size") from run folders, as a PNG at `path`."""
    curves = reward_curves(runs, by, smooth)
    if not curves:
        raise ConfigError(f"none of the {len(runs)} runs gives a Fig. 4 curve by {by} "
                          f"({GROUPINGS[by][1]} {GROUPINGS[by][2]} with episode_reward logged).")
    return _draw_curves(curves, Path(path), by, smooth)


def figure4_main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="python -m spikingsoft.figures figure4",
                                     description="Fig. 4: training reward against frames, mean ± std across seeds.")
    parser.add_argument("runs", nargs="+", metavar="RUN_OR_FOLDER",
                        help="training run folders, or folders searched below for them (e.g. a multirun folder)")
    parser.add_argument("--by", choices=("method", "size", "both"), default="both",
                        help="curve per controller (snake 3x3), per snake size (dts), or both panels (default)")
    parser.add_argument("--out", default="docs", help="folder for the PNGs (created if missing; default: docs)")
    parser.add_argument("--smooth", type=int, default=10,
                        help="trailing moving average over this many logged iterations (default 10)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        runs = find_runs(args.runs)
        out = Path(args.out)
        wrote = 0
        for by in (("method", "size") if args.by == "both" else (args.by,)):
            curves = reward_curves(runs, by, args.smooth)
            if not curves:
                print(f"note: no {GROUPINGS[by][1]} {GROUPINGS[by][2]} runs with episode_reward: "
                      f"figure4_{by}.png not drawn")
                continue
            out.mkdir(parents=True, exist_ok=True)
            print(f"wrote {_draw_curves(curves, out / f'figure4_{by}.png', by, args.smooth)}")
            wrote += 1
        if not wrote:
            kinds = " or ".join(f"{GROUPINGS[by][1]} {GROUPINGS[by][2]}"
                                for by in (("method", "size") if args.by == "both" else (args.by,)))
            raise ConfigError(f"none of the {len(runs)} runs under {', '.join(map(repr, args.runs))} gives a "
                              f"Fig. 4 curve: a curve needs {kinds} runs that logged episode_reward (a finished "
                              "episode).")
    except USER_ERRORS as e:
        raise SystemExit(f"error: {e}") from None


def read_success_curves(csv_path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """run -> (frames, success rate), sorted by frames, of a `python -m spikingsoft.paper curve` CSV (run, frames,
    success_rate, ...); each run (one training seed) is a curve of its own."""
    import csv

    runs: dict[str, list[tuple[int, float]]] = {}
    for r in csv.DictReader(open(csv_path)):
        runs.setdefault(r["run"], []).append((int(r["frames"]), float(r["success_rate"])))
    if not runs:
        raise ConfigError(f"{str(csv_path)!r} holds no (run, frames, success_rate) rows.")
    out = {}
    for run, rows in runs.items():
        f, v = zip(*sorted(rows))
        out[run] = (np.asarray(f, dtype=float), np.asarray(v))
    return out


def draw_success(groups: dict[str, list[Path]], path: Path, title: str) -> Path:
    """Success against frames, one colour per group (label -> curve CSVs): each run (seed) thin, the mean over
    the group's runs at the frames all of them reached bold."""
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    for label, files in groups.items():
        curves = [c for f in files for c in read_success_curves(f).values()]
        common = sorted(set.intersection(*(set(f.tolist()) for f, _ in curves)))
        (line,) = ax.plot([], [])
        for f, v in curves:
            ax.plot(f, 100 * v, lw=0.8, alpha=0.5, color=line.get_color(), marker=".")
        if common:
            mean = [np.mean([v[list(f).index(x)] for f, v in curves]) for x in common]
            ax.plot(common, 100 * np.asarray(mean), lw=2, color=line.get_color(), marker="o",
                    label=f"{label} ({len(curves)} seed{'s' if len(curves) != 1 else ''}, mean bold)")
    ax.set_xlabel("frames")
    ax.set_ylabel("success rate (%)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path, dpi=110)
    return path


def success_main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="python -m spikingsoft.figures success",
                                     description="Success rate against training frames, one line per group.")
    parser.add_argument("groups", nargs="+", metavar="LABEL=CSV[,CSV...]",
                        help="a label and its curve CSVs (python -m spikingsoft.paper curve; each run a seed)")
    parser.add_argument("--out", required=True, help="the PNG to write")
    parser.add_argument("--title", default="Success on the evaluation targets against training frames")
    args = parser.parse_args(argv)
    try:
        groups = {}
        for g in args.groups:
            label, sep, files = g.partition("=")
            if not sep or not files:
                raise ConfigError(f"{g!r} is not LABEL=CSV[,CSV...].")
            groups[label] = [Path(f) for f in files.split(",")]
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        print(f"wrote {draw_success(groups, out, args.title)}")
    except (ConfigError, FileNotFoundError, KeyError) as e:
        raise SystemExit(f"error: {e}") from None


# --- Figs. 5 and 6: episodes of the shipped policies ----------------------------------------------------------------
FIG6_TARGETS = ((9.0, -4.0), (12.5, 5.0))
"""The paper's two targets of Fig. 6, m."""
FIG6_POLICIES = (("cpg_3x3", "CPG"), ("torque_3x3", "vanilla RL, |Γ| ≤ 0.1 N·m"),
                 ("torque50_3x3", "vanilla RL, |Γ| ≤ 50 N·m\n(the paper's bound)"), ("dts_3x3", "SpikingSoft"))
"""(shipped policy, row label), the paper's rows (CPG, vanilla, SpikingSoft) and vanilla at the paper's bound."""
FIG5_TARGETS = ((10.0, 3.0), (4.0, -6.0), (-2.0, 5.0), (-3.0, -2.0))
"""Fig. 5's targets, m: ahead, to the right, to the left behind, behind the start (all inside the training disk)."""
AFTERIMAGE_EVERY = 2.0
"""s between the after-images of Figs. 5 and 6."""
PANEL_PX = 420


def episode_extent(eps: list[dict], margin: float = 1.5) -> tuple[float, float, float, float]:
    """The square ground box of a figure's panels: the training disk, the targets, the start bodies, the paths."""
    from .render import scene_extent

    pts = [np.asarray(ep["node_positions"])[:, 0, :2] for ep in eps]
    pts += [np.asarray(ep["node_positions"])[0, :, :2] for ep in eps] + [np.asarray(ep["target"])[None] for ep in eps]
    return scene_extent(np.concatenate(pts), margin=margin)


def draw_episodes(grid: list[list[tuple[dict, str]]], row_labels: list[str], path: Path, title: str,
                  every: float = AFTERIMAGE_EVERY) -> Path:
    """A figure of after-image panels: grid[r][c] = (episode trace, 'top' or 'diagonal'), every panel on the same
    ground box; top views with axes in metres, each panel titled with its target and outcome."""
    from .render import afterimages, diagonal_camera, top_camera
    from .video import episode_end

    eps = [ep for row in grid for ep, _ in row]
    extent = episode_extent(eps)
    cams = {"top": top_camera(extent, PANEL_PX, PANEL_PX), "diagonal": diagonal_camera(extent, PANEL_PX)}
    rows, cols = len(grid), max(len(r) for r in grid)
    fig = Figure(figsize=(3.2 * cols, 3.35 * rows + 0.5), layout="constrained")
    axes = np.atleast_2d(fig.subplots(rows, cols, squeeze=False))
    for r, row in enumerate(grid):
        for c, (ep, view) in enumerate(row):
            ax = axes[r, c]
            img = afterimages(cams[view], ep["node_positions"], ep["body_time"], episode_end(ep), ep["target"],
                              every=every)
            if view == "top":
                ax.imshow(img, extent=extent, interpolation="antialiased")
                ax.tick_params(labelsize=7)
            else:
                ax.imshow(img, interpolation="antialiased")
                ax.set_xticks([])
                ax.set_yticks([])
            ax.set_title(f"{point_text(ep['target'])}, {view}: {outcome(ep)}", fontsize=8)
        axes[r, 0].set_ylabel(row_labels[r], fontsize=9)
        for c in range(len(row), cols):
            axes[r, c].axis("off")
    fig.suptitle(title, fontsize=10)
    save_figure(fig, path, dpi=110)
    return path


def _episodes_of(policy: str, targets) -> list[dict]:
    from .evaluate_cmd import traced_episodes

    return traced_episodes(policy, [tuple(t) for t in targets])[1]


def draw_figure6(path: Path, every: float = AFTERIMAGE_EVERY) -> tuple[Path, list[str]]:
    """Fig. 6: each of FIG6_POLICIES on FIG6_TARGETS (top and diagonal view each); returns the path and one line
    per episode ('dts_3x3 (12.5, 5): touched at 26.87 s')."""
    grid, lines = [], []
    for name, _ in FIG6_POLICIES:
        eps = _episodes_of(name, FIG6_TARGETS)
        grid.append([(ep, view) for ep in eps for view in ("top", "diagonal")])
        lines += [f"{name} {point_text(ep['target'])}: {outcome(ep)}" for ep in eps]
    title = (f"Fig. 6: the shipped 3x3 policies on the paper's targets, after-images every {every:g} s (the ring: "
             "the training targets' disk)")
    return draw_episodes(grid, [label for _, label in FIG6_POLICIES], path, title, every), lines


def draw_figure5(path: Path, policy: str = "dts_3x3", every: float = AFTERIMAGE_EVERY) -> tuple[Path, list[str]]:
    """Fig. 5: `policy` on FIG5_TARGETS, top views above diagonal views; returns the path and one line per episode."""
    eps = _episodes_of(policy, FIG5_TARGETS)
    grid = [[(ep, "top") for ep in eps], [(ep, "diagonal") for ep in eps]]
    title = f"Fig. 5: the shipped {policy} (SpikingSoft) on targets around the start, after-images every {every:g} s"
    return draw_episodes(grid, ["top view", "diagonal view"], path, title, every), \
        [f"{policy} {point_text(ep['target'])}: {outcome(ep)}" for ep in eps]


def episodes_main(which: str, argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog=f"python -m spikingsoft.figures {which}",
                                     description=f"Fig. {which[-1]} from the shipped policies (module docstring).")
    parser.add_argument("--out", default="docs", help="folder for the PNG (created if missing; default: docs)")
    parser.add_argument("--every", type=float, default=AFTERIMAGE_EVERY,
                        help=f"seconds between after-images (default {AFTERIMAGE_EVERY:g})")
    args = parser.parse_args(argv)
    try:
        if not args.every > 0:
            raise ConfigError(f"--every {args.every:g} is not valid: it must be a positive number of seconds.")
        torch.set_num_threads(min(2, torch.get_num_threads()))
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        draw = draw_figure5 if which == "figure5" else draw_figure6
        path, lines = draw(out / f"{which}.png", every=args.every)
        print("\n".join(lines))
        print(f"wrote {path}")
    except USER_ERRORS as e:
        raise SystemExit(f"error: {e}") from None


GIF_TARGET = (12.5, 5.0)
"""The README GIF's target: Fig. 6's, outside the training disk, which only SpikingSoft reaches in the paper."""


def gif_main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="python -m spikingsoft.figures gif",
                                     description="An animated GIF of a shipped policy's episode (the README's).")
    parser.add_argument("--policy", default="dts_3x3", help="a shipped policy, run folder or checkpoint")
    parser.add_argument("--target", nargs=2, type=float, default=GIF_TARGET, metavar=("X", "Y"))
    parser.add_argument("--out", default="docs/dts_3x3.gif", help="the GIF to write")
    parser.add_argument("--width", type=int, default=360)
    parser.add_argument("--rate", type=float, default=5.0, help="frames per second of sim time (default 5)")
    parser.add_argument("--speed", type=float, default=3.0, help="playback speed over sim time (default 3)")
    args = parser.parse_args(argv)
    try:
        from .video import episode_frames, write_gif

        torch.set_num_threads(min(2, torch.get_num_threads()))
        (ep,) = _episodes_of(args.policy, [tuple(args.target)])
        title = f"{Path(str(args.policy)).name}, target {point_text(args.target)}"
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        path, n = write_gif(out, episode_frames(ep, args.width, args.rate, title, supersample=2),
                            fps=args.rate * args.speed)
        print(f"{Path(str(args.policy)).name} {point_text(args.target)}: {outcome(ep)}\nwrote {path} ({n} frames)")
    except USER_ERRORS as e:
        raise SystemExit(f"error: {e}") from None


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["figure4"]:
        return figure4_main(argv[1:])
    if argv[:1] in (["figure5"], ["figure6"]):
        return episodes_main(argv[0], argv[1:])
    if argv[:1] == ["gif"]:
        return gif_main(argv[1:])
    if argv[:1] == ["success"]:
        return success_main(argv[1:])
    parser = argparse.ArgumentParser(prog="python -m spikingsoft.figures", description=__doc__.splitlines()[0],
                                     epilog="Fig. 4 (training curves): python -m spikingsoft.figures figure4 -h; Figs. 5 "
                                            "and 6: figure5 -h, figure6 -h; the README's GIF: gif -h; success "
                                            "against frames: python -m spikingsoft.figures success -h")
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
