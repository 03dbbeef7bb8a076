"""Render a Rerun recording headless and save it as a PNG:  python docs/screenshot.py FILE.rrd OUT.png [--time S]

Opens the file in a headless viewer (`rerun --headless`, driven through `rerun.experimental.ViewerClient`; needs a
Vulkan adapter, e.g. Debian's `mesa-vulkan-drivers` for the llvmpipe software rasterizer), waits until it has loaded,
moves the time cursor to `--time` seconds of `sim_time` (default: the end of the recording), and saves the whole
viewer. The file's own blueprint (recording.py: 3D view beside the plots, Y ranges fitted) is kept, with three
changes for a still picture: the 3D camera is framed on the head's path so far, the body and the target (read from
the file), the plots' legends are hidden (they cover the data in panels this small), and the top panel (menu,
software-rasterizer badge) is hidden and the blank band it leaves cropped off.

The viewer turns its log messages into notification toasts over the plots ("Software rasterizer detected", the
adapter, "Listening for gRPC connections"); it is started with RUST_LOG=off so that it logs nothing and shows no
toast. `rerun --headless --screenshot-to` is not used: it takes its picture before the file has loaded.

The file must hold one recorded episode (evaluate.py writes one file per episode): the viewer loads only one
recording of a file that holds several (e.g. made by `rerun rrd merge`), so the script refuses such a file.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

TIMELINE = "sim_time"
VIEW_DIRECTION = np.array([0.0, -1.0, 1.4])
"""From where the 3D camera looks at the scene (the recording's default: from -y, above)."""
ZOOM = 1.0
"""The camera's distance against the one a 55-degree vertical field of view needs to hold the scene (smaller:
closer)."""
VIEW_SHARE = 0.6
"""The 3D view's share of the viewer's width (recording.py's blueprint: column_shares 3:2)."""
TOP_BAND = 37
"""Height, in points, of the blank band the hidden top panel leaves (the headless window's title-bar area): the
viewer is made this much taller and the band cropped off, so the PNG has the size asked for."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rerun_exe() -> str:
    exe = Path(sys.executable).parent / "rerun"
    return str(exe) if exe.exists() else "rerun"


def scene_bounds(rrd: str, t: float | None) -> np.ndarray | None:
    """(2, 3) min and max over the head's path up to time t (the whole recording, if None), the body at t and the
    target's sphere: what the 3D view shows at t."""
    from rerun.chunk import RrdReader

    pts, heads, last, last_t = [], [], None, -1
    t_ns = None if t is None else int(round(t * 1e9))
    for ch in RrdReader(rrd).stream():
        path = ch.entity_path
        if path not in ("/world/snake/nodes", "/world/target") or ch.is_empty:
            continue
        rb = ch.to_record_batch()
        names = rb.schema.names
        if path == "/world/target" and "Ellipsoids3D:centers" in names:
            c = np.array(rb.column("Ellipsoids3D:centers").to_pylist()[0], dtype=float).reshape(-1, 3)
            h = np.array(rb.column("Ellipsoids3D:half_sizes").to_pylist()[0], dtype=float).reshape(-1, 3)
            pts += [c - h, c + h]
        elif path == "/world/snake/nodes" and "Points3D:positions" in names:
            times = rb.column(TIMELINE).cast("int64").to_numpy()
            rows = rb.column("Points3D:positions").to_pylist()
            for ti, row in zip(times, rows):
                if row and (t_ns is None or ti <= t_ns):
                    nodes = np.array(row, dtype=float).reshape(-1, 3)
                    heads.append(nodes[0])
                    if ti >= last_t:
                        last_t, last = ti, nodes
    if last is not None:
        pts += [np.array(heads), last]
    if not pts:
        return None
    p = np.concatenate(pts)
    return np.stack((p.min(0), p.max(0)))


def _frame_camera(bounds: np.ndarray, aspect: float, fov_y: float = np.radians(55.0)) -> dict:
    """EyeControls3D fields that look at the bounds' centre from VIEW_DIRECTION, far enough to hold them."""
    lo, hi = bounds
    centre = (lo + hi) / 2
    centre[2] = 0.0
    half = np.maximum((hi - lo) / 2, 1.0) + 0.5  # a margin, m
    d = VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION)
    # the scene's half width across the view and half depth foreshortened into the view's height
    need_w = half[0] / np.tan(fov_y / 2) / aspect
    need_h = (half[1] * abs(d[2]) + half[2] * abs(d[1])) / np.tan(fov_y / 2)
    dist = ZOOM * max(need_w, need_h, 3.0)
    return {"position": (centre + dist * d).tolist(), "look_target": centre.tolist(), "eye_up": [0.0, 0.0, 1.0]}


def _edit_blueprint(bp: dict, camera: dict | None) -> dict:
    views = {k: v["ViewBlueprint"] for k, v in bp.items() if "ViewBlueprint" in v}
    for key, view in views.items():
        if view.get("class_identifier") == "3D" and camera is not None:
            bp.setdefault(f"{key}/EyeControls3D", {}).setdefault("EyeControls3D", {}).update(camera)
        if view.get("class_identifier") == "TimeSeries":
            bp[f"{key}/PlotLegend"] = {"PlotLegend": {"visible": False}}
    return bp


def _save_cropped(png: bytes, out: str) -> None:
    """Write the PNG without the blank rows at its top (the hidden top panel's band)."""
    import io

    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    a = np.asarray(img)
    inner = a[:, 8:-8].astype(np.int16)
    flat = (inner.max(axis=(1, 2)) - inner.min(axis=(1, 2))) <= 2
    top = 8
    while top < a.shape[0] // 4 and flat[top]:
        top += 1
    img = img.crop((0, top if top > 8 else 0, img.width, img.height))
    img.save(out, optimize=True)


def screenshot(rrd: str, out: str, t: float | None = None, size: tuple[int, int] = (1600, 900),
               timeout: float = 60.0) -> float:
    """Render `rrd` at sim_time `t` seconds (None: its end) into the PNG `out`; returns the time shown."""
    os.environ["RERUN_ANALYTICS"] = "0"
    from rerun.experimental import ViewerClient

    rrd = str(Path(rrd).resolve())
    from rerun.chunk import RrdReader

    stores = [e for e in RrdReader(rrd).recordings() if e.kind == "recording"]
    if len(stores) != 1:
        raise ValueError(f"{rrd} holds {len(stores)} recorded episodes; a screenshot needs a file of one "
                         "(evaluate.py record=1 writes one per episode), since the viewer loads only one of them")
    port = _free_port()
    env = {**os.environ, "RERUN_ANALYTICS": "0", "RERUN_APP_ONLY": "true", "RUST_LOG": "off"}
    cmd = [_rerun_exe(), "--headless", "--window-size", f"{size[0]}x{size[1] + TOP_BAND}", "--port", str(port),
           "--hide-welcome-screen", "--threads", "1"]
    viewer = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    deadline = time.monotonic() + timeout
    try:
        while True:
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                client.get_state()
                break
            except Exception:
                if viewer.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the headless viewer did not start ({' '.join(cmd)})") from None
                time.sleep(0.2)
        store = client.open(rrd).store_ids
        if not store:
            raise RuntimeError(f"no recording in {rrd}")
        while True:
            state = client.get_state()
            rec = next((r for r in state.recordings if r.store_id == store[0]), None)
            tl = next((x for x in rec.timelines if x.name == TIMELINE), None) if rec else None
            if not state.loading and tl is not None and tl.end is not None:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"{rrd} did not load in {timeout:g} s")
            time.sleep(0.2)
        t = tl.end / 1e9 if t is None else t
        bounds = scene_bounds(rrd, t)
        bp = client.get_blueprint(store_id=store[0])
        client.set_blueprint(_edit_blueprint(bp.blueprint, None if bounds is None else
                                             _frame_camera(bounds, aspect=size[0] * VIEW_SHARE / size[1])),
                             store_id=store[0])
        client.run_command("ui.toggle_top_panel")
        client.set_time(TIMELINE, duration=t, play_state="paused", recording=store[0])
        client.take_screenshot()  # let the layout settle (panels animate when they open or close)
        time.sleep(0.5)
        _save_cropped(client.take_screenshot(), out)
        return t
    finally:
        try:
            os.killpg(viewer.pid, signal.SIGTERM)
            viewer.wait(timeout=10)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(viewer.pid, signal.SIGKILL)
            viewer.wait()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("rrd", help="a .rrd file (recording.py's layout)")
    ap.add_argument("out", help="the PNG to write")
    ap.add_argument("--time", type=float, default=None, help="sim_time in seconds (default: the recording's end)")
    ap.add_argument("--size", default="1600x900", help="viewer size in logical points, WIDTHxHEIGHT")
    a = ap.parse_args(argv)
    w, h = (int(v) for v in a.size.lower().split("x"))
    try:
        t = screenshot(a.rrd, a.out, a.time, (w, h))
    except ValueError as e:
        sys.exit(str(e))
    print(f"{a.out}: {a.rrd} at {TIMELINE} = {t:.3f} s, {w}x{h}")


if __name__ == "__main__":
    main()
