"""Rerun recordings of evaluated episodes: one `.rrd` file per episode, one recording (explicit id) in each.

Entities, on the `sim_time` timeline (seconds), at the rates evaluate.py's `record_every` (`trace_every`) and
`record_signals_every` (`signal_every`) set:

| entity | archetype | rate |
|---|---|---|
| `world/snake/body` | LineStrips3D: the centreline, drawn with the rod's radius | every `trace_every` substeps |
| `world/snake/nodes` | Points3D, small markers on the body (one static radius) | same |
| `world/snake/head_path` | LineStrips3D: the head's path so far, a point every 0.1 s plus the head | every 0.5 s |
| `world/target` | Ellipsoids3D, the target's radius (static) | |
| `signals/membrane`, `signals/u_n`, `signals/u_p` (dts) | Scalars, per segment | every `signal_every` substeps |
| `signals/spikes` (dts) | SeriesPoints at ±1, NaN where silent | same |
| `signals/torque` | Scalars, N·m per segment | same |
| `signals/cpg_extensor`, `signals/cpg_flexor` (cpg) | Scalars | same |
| `signals/head_distance`, `signals/reward` | Scalars | every env step |
| `episode` | TextLog: target, outcome | static |

The head path is re-sent whole at each update, so its cost grows with (duration / `HEAD_PATH_EVERY`) x (duration /
`HEAD_PATH_SPACING`): about 25 000 points for 50 s, against 12.5 M when it was re-sent at every body frame.

A blueprint saved in the file opens the 3D view beside the time series, each plot's Y range fitted to its signal
(`panel_ranges`). One episode per file, because the viewer (rerun 0.41) loads only one recording of a file that
holds several (the others are "not loaded"), while it lists every recording of several files opened together
(`rerun DIR/recording_*.rrd`). The viewer keeps one blueprint per application id, shared by the recordings open
at once, so a `Recorder` gives every file of a run the same blueprint, its ranges covering all the run's recorded
episodes; `write_episode` on its own embeds one fitted to its episode. Whole episodes are sent with
`send_columns`. Each file is written under a temporary name and renamed into place: a recording file is complete or
absent.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .files import put_bytes, write_atomic

from .render import SNAKE_RADIUS  # the rod's radius, m: the body is drawn this thick, the target this size

APP_ID = "spikingsoft"
NODE_MARKER = 0.08
"""Radius of the node markers, m (smaller than the rod, so the body stays visible)."""
HEAD_PATH_EVERY = 0.5
"""Seconds between updates of the head path (one env step at the default 2 Hz)."""
HEAD_PATH_SPACING = 0.1
"""Seconds between the head path's points (the current head is always its last point)."""
SPIKE_RANGE = (-1.2, 1.2)
BODY_CHUNK_ROWS = 200
"""Body frames per chunk of `world/snake/body`: `rerun rrd verify` takes time quadratic in a LineStrips3D chunk's
rows (4.4 s for one chunk of 5000 frames, 0.1 s in chunks of 100)."""

_EPS = 1e-6


def head_path(t: np.ndarray, head: np.ndarray, every: float = HEAD_PATH_EVERY,
              spacing: float = HEAD_PATH_SPACING) -> tuple[np.ndarray, list[np.ndarray]]:
    """The head's path so far at a few of the body frames: (frame indices (R,), R strips (n_r, 3)).

    t (T,) are the body frames' times, head (T, 3) the head's positions. The path is updated at the last frame of
    each `every`-second interval (so at the episode's last frame); its points are the first frame and the last frame
    of each `spacing`-second interval before the update, then the head at the update."""
    t = np.asarray(t, dtype=np.float64)
    if len(t) == 0:
        return np.zeros(0, dtype=np.int64), []
    rows = np.flatnonzero(np.diff(np.ceil(t / every - _EPS), append=np.inf) != 0)
    keep = np.flatnonzero(np.diff(np.ceil(t / spacing - _EPS), append=np.inf) != 0)
    keep = np.union1d([0], keep)
    strips = [np.concatenate((head[keep[keep < r]], head[r:r + 1])) for r in rows]
    return rows, strips


# --- the plots' Y ranges -----------------------------------------------------------------------------------------
_SIGNALS = ("membrane", "u_n", "u_p", "spikes", "torque", "cpg_extensor", "cpg_flexor", "head_distance", "reward")


def signal_extremes(ep: dict) -> dict[str, tuple[float, float]]:
    """The finite min and max of each signal of an episode trace that has any finite value."""
    out = {}
    for key in _SIGNALS:
        if key in ep:
            v = np.asarray(ep[key], dtype=np.float64).ravel()
            v = v[np.isfinite(v)]
            if v.size:
                out[key] = (float(v.min()), float(v.max()))
    return out


def _merge_extremes(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, (lo, hi) in b.items():
        out[k] = (min(lo, out[k][0]), max(hi, out[k][1])) if k in out else (lo, hi)
    return out


def _padded(lo: float, hi: float, margin: float = 0.05) -> tuple[float, float]:
    pad = margin * (hi - lo) if hi > lo else margin * max(abs(hi), 1.0)
    return lo - pad, hi + pad


def panel_ranges(*episodes: dict, extremes: dict | None = None) -> dict[str, tuple[float, float]]:
    """Y ranges (lo, hi) of the time-series panels that hold the signals of all the given episode traces (or of
    `signal_extremes` already taken), keyed by panel: `head_distance` [0, 1.05 max], `reward` [min, max] + 5%,
    `torque` +-1.1 max|torque|, `membrane_and_thresholds` (membrane, u_n, u_p) and `cpg` [min, max] + 5%, `spikes`
    [-1.2, 1.2]. A panel whose signals are absent (or all non-finite) gets no range (the viewer fits it)."""
    ext = dict(extremes or {})
    for ep in episodes:
        ext = _merge_extremes(ext, signal_extremes(ep))
    out: dict[str, tuple[float, float]] = {}

    def union(keys):
        got = [ext[k] for k in keys if k in ext]
        return (min(g[0] for g in got), max(g[1] for g in got)) if got else None

    if "head_distance" in ext:
        hi = max(ext["head_distance"][1], 0.0)
        out["head_distance"] = (0.0, 1.05 * hi if hi > 0 else 1.0)
    if "reward" in ext:
        out["reward"] = _padded(*ext["reward"])
    if "torque" in ext:
        a = max(abs(ext["torque"][0]), abs(ext["torque"][1]))
        a = 1.1 * a if a > 0 else 1.0
        out["torque"] = (-a, a)
    if (m := union(("membrane", "u_n", "u_p"))) is not None:
        out["membrane_and_thresholds"] = _padded(*m)
    if "spikes" in ext:
        out["spikes"] = SPIKE_RANGE
    if (c := union(("cpg_extensor", "cpg_flexor"))) is not None:
        out["cpg"] = _padded(*c)
    return out


def _blueprint(rrb, controller: str, ranges: dict[str, tuple[float, float]] | None = None):
    """The layout: the 3D view beside one plot per signal group; `ranges` (panel_ranges) fix the plots' Y axes."""
    ranges = ranges or {}

    def axis(key):
        return rrb.ScalarAxis(range=ranges[key]) if key in ranges else None

    series = ["signals/torque", "signals/head_distance", "signals/reward"]
    if controller == "dts":
        series = ["signals/membrane_and_thresholds", "signals/spikes"] + series
    elif controller == "cpg":
        series = ["signals/cpg"] + series
    views = []
    for s in series:
        key = s.split("/")[-1]
        name = key.replace("_", " ")
        if key == "membrane_and_thresholds":
            views.append(rrb.TimeSeriesView(name="membrane potential and thresholds", origin="signals",
                                            contents=["signals/membrane/**", "signals/u_n/**", "signals/u_p/**"],
                                            axis_y=axis(key)))
        elif key == "cpg":
            views.append(rrb.TimeSeriesView(name="cpg", origin="signals",
                                            contents=["signals/cpg_extensor/**", "signals/cpg_flexor/**"],
                                            axis_y=axis(key)))
        else:
            views.append(rrb.TimeSeriesView(name=name, origin=s, axis_y=axis(key)))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="snake", origin="world", eye_controls=rrb.EyeControls3D(
                position=[4.0, -11.0, 11.0], look_target=[4.0, 0.0, 0.0], eye_up=[0.0, 0.0, 1.0])),
            rrb.Vertical(*views), column_shares=[3, 2]),
        collapse_panels=True,
    )


def write_episode(path: str | Path, ep: dict, recording_id: str,
                  ranges: dict[str, tuple[float, float]] | None = None) -> Path:
    """One episode trace (evaluation._episode_trace) as one recording in its own .rrd file, written atomically and
    checked by Rerun's reader (files.write_atomic, verify_rrd), with a default blueprint whose plot ranges are
    `ranges` (panel_ranges; default: fitted to this episode)."""
    data = episode_rrd(ep, recording_id, ranges)
    return write_atomic(path, lambda tmp: put_bytes(tmp, data), verify=verify_rrd)


def episode_rrd(ep: dict, recording_id: str, ranges: dict[str, tuple[float, float]] | None = None) -> bytes:
    """The .rrd bytes of one episode's recording (write_episode), encoded in memory: Rerun's own file writer does
    not raise when the disk fills (and once hung in disconnect() after its writer thread failed on a file size
    limit), so the bytes are written by `files.put_bytes`, whose errors keep their errno."""
    import rerun as rr
    import rerun.blueprint as rrb

    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    stream = rec.binary_stream()
    rec.send_blueprint(_blueprint(rrb, ep["controller"], ranges or panel_ranges(ep)), make_active=False,
                       make_default=True)
    m = ep["torque"].shape[1]
    seg_names = [f"segment {s}" for s in range(m)]
    t_body = ep["body_time"]
    x = ep["node_positions"]  # (T, N+1, 3)
    T, n_nodes = x.shape[:2]
    rec.log("world/snake/body", rr.LineStrips3D.from_fields(radii=[SNAKE_RADIUS], colors=[[90, 110, 220]]),
            static=True)
    for a in range(0, T, BODY_CHUNK_ROWS):
        b = a + BODY_CHUNK_ROWS
        rec.send_columns("world/snake/body", indexes=[rr.TimeColumn("sim_time", duration=t_body[a:b])],
                         columns=rr.LineStrips3D.columns(strips=list(x[a:b])))
    rec.log("world/snake/nodes", rr.Points3D.from_fields(radii=[NODE_MARKER]), static=True)
    rec.send_columns("world/snake/nodes", indexes=[rr.TimeColumn("sim_time", duration=t_body)],
                     columns=rr.Points3D.columns(positions=x.reshape(-1, 3)).partition(np.full(T, n_nodes)))
    rows, strips = head_path(t_body, x[:, 0])
    if len(rows):
        rec.send_columns("world/snake/head_path", indexes=[rr.TimeColumn("sim_time", duration=t_body[rows])],
                         columns=rr.LineStrips3D.columns(strips=strips))
    tx, ty = ep["target"]
    rec.log("world/target", rr.Ellipsoids3D(centers=[[tx, ty, 0.0]], half_sizes=[[SNAKE_RADIUS] * 3],
                                             colors=[[220, 40, 40]], fill_mode="solid"), static=True)
    t_sub = rr.TimeColumn("sim_time", duration=ep["substep_time"])
    for key in ("membrane", "u_n", "u_p", "torque", "cpg_extensor", "cpg_flexor"):
        if key in ep:
            rec.log(f"signals/{key}", rr.SeriesLines(names=[f"{key} {s}" for s in seg_names]), static=True)
            rec.send_columns(f"signals/{key}", indexes=[t_sub], columns=rr.Scalars.columns(scalars=ep[key]))
    if "spikes" in ep:
        spikes = np.where(ep["spikes"] != 0, ep["spikes"], np.nan)
        rec.log("signals/spikes", rr.SeriesPoints(names=[f"spike {s}" for s in seg_names], marker_sizes=[2.0] * m),
                static=True)
        rec.send_columns("signals/spikes", indexes=[t_sub], columns=rr.Scalars.columns(scalars=spikes))
    t_step = rr.TimeColumn("sim_time", duration=ep["step_time"])
    for key in ("head_distance", "reward"):
        rec.send_columns(f"signals/{key}", indexes=[t_step], columns=rr.Scalars.columns(scalars=ep[key]))
    outcome = "touched the target" if ep["success"] else "did not reach the target"
    rec.log("episode", rr.TextLog(f"{recording_id}: target ({tx:.2f}, {ty:.2f}); {outcome}"), static=True)
    data = stream.read(flush=True) or b""
    rec.disconnect()
    return data + (stream.read(flush=False) or b"")  # whatever disconnect() still encoded (the footer, if late)


def rerun_cli() -> list[str]:
    """The rerun command that ships with rerun-sdk (next to this interpreter, or `python -m rerun`)."""
    exe = Path(sys.executable).parent / "rerun"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "rerun"]


def episode_file(label: str, index: int | None = None) -> str:
    """The file name of run `label`'s recorded episode `index` (its row in the evaluation), or with index None the
    glob of all of them: `recording_<label>_episode_<index, 5 digits>.rrd`. Its recording id is the name's middle."""
    return f"recording_{label}_episode_{'*' if index is None else f'{index:05d}'}.rrd"


class Recorder:
    """Collects a run's recorded episodes, then writes each into its own .rrd file in `folder` with `close()`,
    named by `episode_file`."""

    def __init__(self, folder: str | Path, label: str):
        self.folder = Path(folder)
        self.label = label
        self.episodes: list[tuple[int, dict]] = []
        self.extremes: dict[str, tuple[float, float]] = {}
        """The signals' extremes over the episodes so far: the blueprint's ranges cover them all."""

    def add(self, index: int, ep: dict) -> None:
        self.episodes.append((index, ep))
        self.extremes = _merge_extremes(self.extremes, signal_extremes(ep))

    def close(self) -> list[Path]:
        """Write the files (each atomically: a temporary name, checked by Rerun's reader, then renamed); returns their
        paths in episode order. A file that fails (e.g. a full disk: Rerun's writer does not raise, it leaves the
        file short of its footer) raises WriteError; the files written before it stay, each one whole."""
        ranges = panel_ranges(extremes=self.extremes)
        out = []
        episodes, self.episodes = sorted(self.episodes, key=lambda e: e[0]), []
        for index, ep in episodes:
            final = self.folder / episode_file(self.label, index)
            rid = final.stem.removeprefix("recording_")
            write_episode(final, ep, recording_id=rid, ranges=ranges)
            out.append(final)
        return out


def verify_rrd(path: str | Path) -> None:
    """Raise ValueError unless `path` is a whole .rrd: Rerun's own reader finds a recording and reads its footer's
    manifest (a file cut short, e.g. by a full disk, has no footer)."""
    import warnings

    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer/manifest": the store() below refuses it
            reader = RrdReader(path)
            if not reader.recordings():
                raise ValueError("it holds no recording")
            reader.store()
    except ValueError:
        raise
    except Exception as e:  # Rerun's RuntimeError for a damaged file
        raise ValueError(f"Rerun cannot read it back: {e}") from None
