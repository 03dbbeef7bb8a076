"""Rerun recordings of evaluated episodes: one `.rrd` file per run, one recording (explicit id) per episode.

Entities, on the `sim_time` timeline (seconds):

| entity | archetype | rate |
|---|---|---|
| `world/snake/body` | LineStrips3D: the centreline, drawn with the rod's radius | every `trace_every` substeps |
| `world/snake/nodes` | Points3D, small markers on the body | same |
| `world/snake/head_path` | LineStrips3D: the head's path so far | same |
| `world/target` | Ellipsoids3D, the target's radius (static) | |
| `signals/membrane`, `signals/u_n`, `signals/u_p` (dts) | Scalars, one series per segment | every substep |
| `signals/spikes` (dts) | SeriesPoints at ±1, NaN where silent | every substep |
| `signals/torque` | Scalars, N·m per segment | every substep |
| `signals/cpg_extensor`, `signals/cpg_flexor` (cpg) | Scalars | every substep |
| `signals/head_distance`, `signals/reward` | Scalars | every env step |
| `episode` | TextLog: target, outcome | static |

A blueprint saved in the file opens the 3D view beside the time series. Whole episodes are sent with
`send_columns`. Episodes are written to temporary files and merged into the final file by `rerun rrd merge`, then
renamed into place: a recording file is complete or absent.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

APP_ID = "spikingsoft"
SNAKE_RADIUS = 0.25
"""The rod's radius, m: the body is drawn this thick, the target this size."""
NODE_MARKER = 0.08
"""Radius of the node markers, m (smaller than the rod, so the body stays visible)."""


def _blueprint(rrb, controller: str):
    series = ["signals/torque", "signals/head_distance", "signals/reward"]
    if controller == "dts":
        series = ["signals/membrane_and_thresholds", "signals/spikes"] + series
    elif controller == "cpg":
        series = ["signals/cpg"] + series
    views = []
    for s in series:
        name = s.split("/")[-1].replace("_", " ")
        if s == "signals/membrane_and_thresholds":
            views.append(rrb.TimeSeriesView(name="membrane potential and thresholds", origin="signals",
                                            contents=["signals/membrane/**", "signals/u_n/**", "signals/u_p/**"]))
        elif s == "signals/cpg":
            views.append(rrb.TimeSeriesView(name="cpg", origin="signals",
                                            contents=["signals/cpg_extensor/**", "signals/cpg_flexor/**"]))
        else:
            views.append(rrb.TimeSeriesView(name=name, origin=s))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="snake", origin="world", eye_controls=rrb.EyeControls3D(
                position=[4.0, -11.0, 11.0], look_target=[4.0, 0.0, 0.0], eye_up=[0.0, 0.0, 1.0])),
            rrb.Vertical(*views), column_shares=[3, 2]),
        collapse_panels=True,
    )


def write_episode(path: str | Path, ep: dict, recording_id: str) -> None:
    """One episode trace (evaluation._episode_trace) as one recording in its own .rrd file."""
    import rerun as rr
    import rerun.blueprint as rrb

    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    rec.save(str(path), default_blueprint=_blueprint(rrb, ep["controller"]))
    m = ep["torque"].shape[1]
    seg_names = [f"segment {s}" for s in range(m)]
    t_body = rr.TimeColumn("sim_time", duration=ep["body_time"])
    x = ep["node_positions"]  # (T, N+1, 3)
    T, n_nodes = x.shape[:2]
    rec.log("world/snake/body", rr.LineStrips3D.from_fields(radii=[SNAKE_RADIUS], colors=[[90, 110, 220]]),
            static=True)
    rec.send_columns("world/snake/body", indexes=[t_body], columns=rr.LineStrips3D.columns(strips=list(x)))
    rec.send_columns("world/snake/nodes", indexes=[t_body],
                     columns=rr.Points3D.columns(positions=x.reshape(-1, 3),
                                                 radii=np.full(T * n_nodes, NODE_MARKER)).partition(
                         np.full(T, n_nodes)))
    head = x[:, 0]
    rec.send_columns("world/snake/head_path", indexes=[t_body],
                     columns=rr.LineStrips3D.columns(strips=[head[: i + 1] for i in range(T)]))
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
    rec.disconnect()


def rerun_cli() -> list[str]:
    """The rerun command that ships with rerun-sdk (next to this interpreter, or `python -m rerun`)."""
    exe = Path(sys.executable).parent / "rerun"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "rerun"]


class Recorder:
    """Collects episodes, then writes them into one .rrd file (atomically) with `close()`."""

    def __init__(self, path: str | Path, label: str):
        self.path = Path(path)
        self.label = label
        self.tmp = Path(tempfile.mkdtemp(prefix=".rrd_", dir=self.path.parent))
        self.parts: list[Path] = []

    def add(self, index: int, ep: dict) -> None:
        part = self.tmp / f"episode_{index:05d}.rrd"
        write_episode(part, ep, recording_id=f"{self.label}_episode_{index:05d}")
        self.parts.append(part)

    def close(self) -> Path | None:
        try:
            if not self.parts:
                return None
            out = self.tmp / "merged.rrd"
            env = {**os.environ, "RERUN_ANALYTICS": "0", "RUST_LOG": "warn"}
            r = subprocess.run([*rerun_cli(), "rrd", "merge", *map(str, self.parts), "-o", str(out)],
                               capture_output=True, text=True, env=env)
            if r.returncode != 0:
                raise RuntimeError(f"rerun rrd merge failed: {r.stderr.strip()[-500:]}")
            os.replace(out, self.path)
            return self.path
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)
