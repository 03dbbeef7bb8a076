"""Pictures of the snake: one small numpy rasteriser behind the videos, the gymnasium and TorchRL frames and the
panels of Figures 5 and 6.

    cam = top_camera(scene_extent(targets, body_length), width=480)     # or diagonal_camera(...)
    art = Artist(cam)                                                   # the static layer: ground, grid, disk
    art.target(target_xy, success_radius)
    frame = art.frame(nodes, head_path=path, time=12.3, torque=gamma, torque_scale=0.1)   # (H, W, 3) uint8

Everything is in the lab frame (x, y on the ground, z up), metres. A `Camera` maps lab points (..., 3) to pixel
coordinates (column, row from the top-left corner) and a scale (px per metre at that point): `top_camera` is the
orthographic view from above (x to the right, y up), `diagonal_camera` a perspective view from above and behind
the start, looking at the scene's centre. Shapes are stamped as discs of integer pixels (a body element is a row
of discs along its centreline, radius the rod's), optionally supersampled (`supersample`) and box-filtered for
smooth edges; text comes from matplotlib's FreeType bindings (no figure, no Agg canvas). Measured on 2 cores
(README, "Throughput"; benchmarks/render_throughput.py): about 400-500 video frames/s of 480 px at 3x3 and 5x3, a
50 s episode's MP4 in 5-9 s; matplotlib's Agg, redrawing one reused figure, made 20-28 frames/s of the same
picture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .errors import ConfigError

SNAKE_RADIUS = 0.25
"""The rod's radius, m (conf/snake/physics.yaml), and the target's (env.success_radius): the body of a trace is drawn
this thick (the envs' live frames use their snake's own radius)."""
BACKGROUND = (0.97, 0.97, 0.95)
GRID = (0.86, 0.86, 0.84)
DISK = (0.62, 0.62, 0.60)
BODY = (0.50, 0.26, 0.72)
"""The paper's purple snake."""
HEAD = (0.22, 0.08, 0.36)
TARGET = (0.86, 0.16, 0.16)
"""The paper's red target."""
PATH = (0.15, 0.15, 0.15)
TEXT = (0.1, 0.1, 0.1)
POSITIVE, NEGATIVE = np.array((0.84, 0.19, 0.15)), np.array((0.16, 0.35, 0.80))
"""Torque colours: +Γ red, −Γ blue, zero white."""
GRID_SPACING = 2.0
"""m between grid lines on the ground."""


def check_pixels(v, name: str, lo: int = 16, hi: int = 4096, even: bool = False) -> int:
    """A picture size in pixels (render_size, pixels_size, video_size), refused in one sentence unless it is a whole
    number from lo to hi (and even, for H.264)."""
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi or (even and v % 2):
        raise ConfigError(f"{name}={v!r} is not valid: it must be {'an even' if even else 'a'} whole number of pixels "
                          f"from {lo} to {hi}.")
    return v


# --- cameras -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Camera:
    """Lab frame (m) -> pixels. `kind` 'top': orthographic from above over the ground box `extent` (x0, x1, y0,
    y1); 'diagonal': a pinhole at `eye` looking at `look_at`, z up, focal length `focal` px, `extent` the ground box
    it shows (its grid)."""

    kind: str
    width: int
    height: int
    extent: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0)
    eye: tuple[float, float, float] = (0.0, 0.0, 1.0)
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.0)
    focal: float = 1.0

    @property
    def scale(self) -> float:
        """Top view: px per metre."""
        return self.width / (self.extent[1] - self.extent[0])

    def _basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = np.subtract(self.look_at, self.eye)
        f = f / np.linalg.norm(f)
        r = np.cross(f, (0.0, 0.0, 1.0))
        r = r / np.linalg.norm(r)
        return r, np.cross(r, f), f

    def project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lab points (..., 3) (or (..., 2) on the ground, z = 0) -> (pixel (..., 2) as (column, row), px per metre
        at each point (...,))."""
        p = np.asarray(p, dtype=np.float64)
        if p.shape[-1] == 2:
            p = np.concatenate((p, np.zeros(p.shape[:-1] + (1,))), axis=-1)
        if self.kind == "top":
            x0, _, _, y1 = self.extent
            s = self.scale
            uv = np.stack(((p[..., 0] - x0) * s, (y1 - p[..., 1]) * s), axis=-1)
            return uv, np.full(p.shape[:-1], s)
        r, u, f = self._basis()
        d = p - np.asarray(self.eye)
        zc = np.maximum(d @ f, 1e-6)
        k = self.focal / zc
        uv = np.stack((self.width / 2 + k * (d @ r), self.height / 2 - k * (d @ u)), axis=-1)
        return uv, k


def scene_extent(points: np.ndarray, margin: float = 1.0, disk: tuple[float, float, float] | None = (4.0, 0.0, 8.0),
                 aspect: float | None = 1.0) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1), m: the box holding the ground points (k, 2) (targets, the start body, paths) and the
    target disk (cx, cy, radius), widened by `margin` and to the width/height ratio `aspect` (None: as it is)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    lo, hi = pts.min(0), pts.max(0)
    if disk is not None:
        cx, cy, rad = disk
        lo, hi = np.minimum(lo, (cx - rad, cy - rad)), np.maximum(hi, (cx + rad, cy + rad))
    lo, hi = lo - margin, hi + margin
    if aspect is not None:
        w, h = hi - lo
        if w / h < aspect:
            lo[0], hi[0] = lo[0] - (h * aspect - w) / 2, hi[0] + (h * aspect - w) / 2
        else:
            lo[1], hi[1] = lo[1] - (w / aspect - h) / 2, hi[1] + (w / aspect - h) / 2
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def top_camera(extent: tuple[float, float, float, float], width: int = 480, height: int | None = None) -> Camera:
    """The view from above over `extent` (x0, x1, y0, y1), m; `height` from the extent's aspect if None."""
    if height is None:
        height = int(round(width * (extent[3] - extent[2]) / (extent[1] - extent[0])))
    return Camera("top", width, height, extent=extent)


def diagonal_camera(extent: tuple[float, float, float, float], width: int = 480, height: int | None = None,
                    azimuth: float = -120.0, elevation: float = 40.0, fov: float = 42.0) -> Camera:
    """A perspective view of the ground box `extent` (x0, x1, y0, y1), m: the eye sits at `azimuth` degrees (from
    +x, counter-clockwise; -120: behind the start, to the right of the snake's path) and `elevation` degrees above
    the box's centre, far enough for the box to fill the `fov`-degree field of view."""
    height = width if height is None else height
    x0, x1, y0, y1 = extent
    c = np.array(((x0 + x1) / 2, (y0 + y1) / 2, 0.0))
    radius = 0.5 * math.hypot(x1 - x0, y1 - y0)
    dist = radius / math.tan(math.radians(fov) / 2) * 0.8
    a, e = math.radians(azimuth), math.radians(elevation)
    eye = c + dist * np.array((math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)))
    focal = (width / 2) / math.tan(math.radians(fov) / 2)
    return Camera("diagonal", width, height, extent=extent, eye=tuple(eye), look_at=tuple(c), focal=focal)


# --- rasterising --------------------------------------------------------------------------------------------------
@lru_cache(maxsize=512)
def _stencil(r4: int) -> tuple[np.ndarray, np.ndarray]:
    """The integer offsets (dy, dx) of a disc of radius r4 / 4 px."""
    r = r4 / 4
    n = int(math.ceil(r))
    yy, xx = np.mgrid[-n:n + 1, -n:n + 1]
    keep = xx * xx + yy * yy <= r * r + 0.25
    return yy[keep], xx[keep]


def densify(uv: np.ndarray, radius: np.ndarray, step: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Points along the polyline uv (k, 2), px, every `step` px or a third of the local radius (k,), whichever is
    larger, with the radius interpolated: discs there fill the polyline's capsule."""
    uv = np.asarray(uv, dtype=np.float64)
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), uv.shape[:1])
    if len(uv) < 2:
        return uv, radius
    seg = np.diff(uv, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    spacing = np.maximum(step, np.minimum(radius[:-1], radius[1:]) / 3)
    n = np.maximum(1, np.ceil(length / spacing).astype(np.int64))
    idx = np.repeat(np.arange(len(seg)), n)
    start = np.cumsum(n) - n
    t = (np.arange(idx.size) - np.repeat(start, n)) / np.repeat(n, n)
    pts = uv[idx] + seg[idx] * t[:, None]
    rad = radius[idx] + (radius[idx + 1] - radius[idx]) * t
    return np.concatenate((pts, uv[-1:])), np.concatenate((rad, radius[-1:]))


def _rgb(color) -> np.ndarray:
    """A colour (3,) in [0, 1] as uint8-scale floats (3,)."""
    return np.asarray(color, dtype=np.float32) * 255.0


def _blend(region: np.ndarray, color, alpha) -> np.ndarray:
    """uint8 pixels (..., 3) with `color` over them at opacity alpha (a number or an array broadcasting to them)."""
    return (region * (1.0 - alpha) + _rgb(color) * alpha + 0.5).astype(np.uint8)


class Canvas:
    """An (H, W, 3) uint8 picture, `supersample` times the output's size in each direction; colours are given as
    (r, g, b) in [0, 1]."""

    def __init__(self, width: int, height: int, supersample: int = 1, background=BACKGROUND):
        self.ss = int(supersample)
        self.W, self.H = width * self.ss, height * self.ss
        self.img = np.empty((self.H, self.W, 3), dtype=np.uint8)
        self.img[:] = np.round(_rgb(background)).astype(np.uint8)

    def copy(self) -> "Canvas":
        c = Canvas.__new__(Canvas)
        c.ss, c.W, c.H, c.img = self.ss, self.W, self.H, self.img.copy()
        return c

    def mask(self, uv: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """Flat indices of the pixels covered by discs at uv (k, 2) of radii (k,), output pixels (scaled here)."""
        uv = np.asarray(uv, dtype=np.float64) * self.ss
        r4 = np.maximum(1, np.round(np.broadcast_to(radius, uv.shape[:1]) * self.ss * 4)).astype(np.int64)
        out = []
        for rq in np.unique(r4):
            sel = r4 == rq
            dy, dx = _stencil(int(rq))
            c = np.round(uv[sel]).astype(np.int64)
            rows = c[:, 1:2] + dy[None]
            cols = c[:, 0:1] + dx[None]
            ok = (rows >= 0) & (rows < self.H) & (cols >= 0) & (cols < self.W)
            out.append((rows * self.W + cols)[ok])
        return np.unique(np.concatenate(out)) if out else np.zeros(0, dtype=np.int64)

    def paint(self, idx: np.ndarray, color, alpha: float = 1.0) -> None:
        """Blend `color` over the pixels at flat indices idx with opacity alpha."""
        flat = self.img.reshape(-1, 3)
        if alpha >= 1.0:
            flat[idx] = np.round(_rgb(color)).astype(np.uint8)
        else:
            flat[idx] = _blend(flat[idx], color, alpha)

    def discs(self, uv, radius, color, alpha: float = 1.0) -> None:
        self.paint(self.mask(uv, radius), color, alpha)

    def line(self, uv, radius, color, alpha: float = 1.0) -> None:
        """A polyline uv (k, 2) px of half-width `radius` px (scalar or (k,))."""
        pts, rad = densify(uv, radius, step=0.5 / self.ss)
        self.paint(self.mask(pts, rad), color, alpha)

    def rect(self, x0: float, y0: float, x1: float, y1: float, color, alpha: float = 1.0) -> None:
        """Fill the box of output pixels [x0, x1) x [y0, y1)."""
        s = self.ss
        a, b = max(0, int(round(min(x0, x1) * s))), min(self.W, int(round(max(x0, x1) * s)))
        c, d = max(0, int(round(min(y0, y1) * s))), min(self.H, int(round(max(y0, y1) * s)))
        if a < b and c < d:
            self.img[c:d, a:b] = _blend(self.img[c:d, a:b], color, alpha)

    def image(self, x: int, y: int, pixels: np.ndarray) -> None:
        """Paste an (h, w, 3) uint8 image with its top-left corner at output pixel (x, y)."""
        s = self.ss
        if s > 1:
            pixels = np.repeat(np.repeat(pixels, s, axis=0), s, axis=1)
        h, w = pixels.shape[:2]
        x, y = x * s, y * s
        h, w = min(h, self.H - y), min(w, self.W - x)
        if h > 0 and w > 0:
            self.img[y:y + h, x:x + w] = pixels[:h, :w]

    def text(self, s: str, x: float, y: float, size: float = 13.0, color=TEXT, anchor: str = "left") -> None:
        """`s` with its top-left (anchor 'left') or top-right ('right') corner at output pixel (x, y), `size` px."""
        alpha = text_bitmap(s, int(round(size * self.ss)))
        h, w = alpha.shape
        x0 = int(round(x * self.ss)) - (w if anchor == "right" else 0)
        y0 = int(round(y * self.ss))
        a, b = max(0, x0), min(self.W, x0 + w)
        c, d = max(0, y0), min(self.H, y0 + h)
        if a < b and c < d:
            self.img[c:d, a:b] = _blend(self.img[c:d, a:b], color, alpha[c - y0:d - y0, a - x0:b - x0, None])

    def to_uint8(self) -> np.ndarray:
        """(H / ss, W / ss, 3) uint8, box-filtered from the supersampled picture (a copy)."""
        if self.ss == 1:
            return self.img.copy()
        s = self.ss
        acc = np.zeros((self.H // s, self.W // s, 3), dtype=np.uint16)
        for i in range(s):
            for j in range(s):
                acc += self.img[i::s, j::s]
        return ((acc + (s * s) // 2) // (s * s)).astype(np.uint8)


@lru_cache(maxsize=8)
def _font(size_px: int):
    from matplotlib import font_manager
    from matplotlib.ft2font import FT2Font

    font = FT2Font(font_manager.findfont("DejaVu Sans Mono"))
    return font


@lru_cache(maxsize=4096)
def text_bitmap(s: str, size_px: int) -> np.ndarray:
    """(h, w) float32 coverage in [0, 1] of `s` set in DejaVu Sans Mono at `size_px` pixels."""
    font = _font(size_px)
    font.set_size(size_px, 72)
    font.set_text(s, 0.0)
    font.draw_glyphs_to_bitmap()
    a = np.asarray(font.get_image(), dtype=np.float32) / 255.0
    return a if a.size else np.zeros((1, 1), dtype=np.float32)


# --- the scene -----------------------------------------------------------------------------------------------------
def torque_colors(torque: np.ndarray, scale: float) -> np.ndarray:
    """(..., 3) colours of torques (...) in N·m: white at 0, red at +scale, blue at -scale (clipped)."""
    v = np.clip(np.asarray(torque, dtype=np.float64) / max(scale, 1e-12), -1, 1)[..., None]
    white = np.ones(3)
    return np.where(v >= 0, white + v * (POSITIVE - white), white - v * (NEGATIVE - white)).astype(np.float32)


@dataclass
class Artist:
    """Draws scenes for one camera: a static layer (ground, grid, the training disk, the target) drawn once, then
    bodies, paths and read-outs over copies of it.

    `disk` (cx, cy, radius), m: the training targets' disk, drawn as a thin ring (None: none). `supersample`: the
    canvas's factor (2 gives smooth edges at about 3x the cost)."""

    camera: Camera
    disk: tuple[float, float, float] | None = (4.0, 0.0, 8.0)
    supersample: int = 1
    radius: float = SNAKE_RADIUS
    base: Canvas = field(init=False)

    def __post_init__(self) -> None:
        cam = self.camera
        self.base = Canvas(cam.width, cam.height, self.supersample)
        self._ground()

    def _ground(self) -> None:
        cam, c = self.camera, self.base
        if cam.kind == "top":
            x0, x1, y0, y1 = cam.extent
            s = cam.scale
            for gx in np.arange(math.ceil(x0 / GRID_SPACING), math.floor(x1 / GRID_SPACING) + 1) * GRID_SPACING:
                u = (gx - x0) * s
                c.rect(u - 0.5, 0, u + 0.5, cam.height, GRID if gx else DISK, 1.0 if gx else 0.5)
            for gy in np.arange(math.ceil(y0 / GRID_SPACING), math.floor(y1 / GRID_SPACING) + 1) * GRID_SPACING:
                v = (y1 - gy) * s
                c.rect(0, v - 0.5, cam.width, v + 0.5, GRID if gy else DISK, 1.0 if gy else 0.5)
        else:
            x0, x1, y0, y1 = cam.extent
            gx = np.arange(math.floor(x0 / GRID_SPACING), math.ceil(x1 / GRID_SPACING) + 1) * GRID_SPACING
            gy = np.arange(math.floor(y0 / GRID_SPACING), math.ceil(y1 / GRID_SPACING) + 1) * GRID_SPACING
            ty, tx = np.linspace(gy[0], gy[-1], 48), np.linspace(gx[0], gx[-1], 48)
            for g in gx:
                c.line(cam.project(np.stack((np.full_like(ty, g), ty), -1))[0], 0.5, GRID if g else DISK)
            for g in gy:
                c.line(cam.project(np.stack((tx, np.full_like(tx, g)), -1))[0], 0.5, GRID if g else DISK)
        if self.disk is not None:
            cx, cy, rad = self.disk
            a = np.linspace(0, 2 * math.pi, 241)
            ring = np.stack((cx + rad * np.cos(a), cy + rad * np.sin(a)), -1)
            uv, _ = cam.project(ring)
            idx = c.mask(*densify(uv, 0.6, step=0.5 / c.ss))
            c.paint(idx, DISK, 0.8)

    def target(self, xy, radius: float, color=TARGET) -> None:
        """The target, a disc (top) or sphere (diagonal) of its true radius `radius`, m, on the static layer."""
        self.target_on(self.base, xy, radius, color)

    def target_on(self, canvas: Canvas, xy, radius: float, color=TARGET) -> None:
        """The target on `canvas` (see `target`)."""
        self.discs_m(canvas, np.array([[xy[0], xy[1], 0.0]]), radius, color)

    def discs_m(self, canvas: Canvas, p: np.ndarray, radius_m: float, color, alpha: float = 1.0) -> None:
        uv, k = self.camera.project(p)
        canvas.discs(uv, np.maximum(0.6, radius_m * k), color, alpha)

    def body(self, canvas: Canvas, nodes: np.ndarray, alpha: float = 1.0, color=BODY, head: bool = True) -> None:
        """A body: the centreline nodes (N+1, 3) as a tube of the rod's radius, node 0 (the head) darker."""
        uv, k = self.camera.project(nodes)
        canvas.line(uv, np.maximum(0.8, self.radius * k), color, alpha)
        if head:
            canvas.discs(uv[:1], np.maximum(0.8, 0.6 * self.radius * k[:1]), HEAD, alpha)

    def path(self, canvas: Canvas, xy: np.ndarray, color=PATH, width: float = 0.8, alpha: float = 1.0) -> None:
        """The head's path: ground points (k, 2) as a thin line."""
        if len(xy) >= 2:
            uv, _ = self.camera.project(np.asarray(xy)[:, :2])
            canvas.line(uv, width, color, alpha)

    def torque_bars(self, canvas: Canvas, torque: np.ndarray, scale: float, x: float, y: float, w: float = 10.0,
                    h: float = 36.0) -> None:
        """One vertical bar per segment (torques (m,), N·m, full height at `scale`), the first at output pixel
        (x, y) (top-left of its box), growing up for +Γ and down for -Γ from the box's middle."""
        mid = y + h / 2
        for s, g in enumerate(np.asarray(torque, dtype=np.float64)):
            bx = x + s * (w + 3)
            canvas.rect(bx, y, bx + w, y + h, (0.9, 0.9, 0.9))
            v = float(np.clip(g / max(scale, 1e-12), -1, 1))
            canvas.rect(bx, mid, bx + w, mid - v * h / 2, torque_colors(g, scale) if v else GRID)
            canvas.rect(bx, mid - 0.5, bx + w, mid + 0.5, DISK)

    def frame(self, nodes: np.ndarray, head_path: np.ndarray | None = None, time: float | None = None,
              torque: np.ndarray | None = None, torque_scale: float = 0.1, title: str | None = None,
              note: str | None = None, canvas: Canvas | None = None) -> np.ndarray:
        """One picture (H, W, 3) uint8: the static layer (or `canvas`, e.g. one holding the path so far), the head
        path (k, 2), the body nodes (N+1, 3), then the sim time (s), `title`, `note` and the segment torques (m,)
        as bars."""
        c = (canvas or self.base).copy()
        if head_path is not None:
            self.path(c, head_path)
        self.body(c, nodes)
        self.overlay(c, time, torque, torque_scale, title, note)
        return c.to_uint8()

    def overlay(self, c: Canvas, time: float | None = None, torque: np.ndarray | None = None,
                torque_scale: float = 0.1, title: str | None = None, note: str | None = None) -> None:
        """The read-outs in the picture's corners: title (top left), sim time (below it), note (top right), the
        torque bars (bottom right)."""
        size = max(9.0, self.camera.width / 36)
        y = 4.0
        if title:
            c.text(title, 6, y, size)
            y += size * 1.35
        if time is not None:
            c.text(f"t = {time:5.2f} s", 6, y, size)
        if note:
            c.text(note, self.camera.width - 6, 4.0, size, anchor="right")
        if torque is not None:
            m = len(torque)
            w = max(6.0, size * 0.8)
            h = 3 * size
            self.torque_bars(c, torque, torque_scale, self.camera.width - 6 - m * (w + 3), self.camera.height - h - 6,
                             w, h)


class LivePainter:
    """Frames of a running batched task (`spikingsoft.task.TargetReaching`, read duck-typed: `rod.x` (3, N+1, B),
    `target` (2, B), `torque` (m, B), `steps`, `step_seconds`, `reached`, `game_time`, `cfg`, `snake.cfg.length`),
    for the gymnasium and TorchRL envs' rendering: the top view of the training disk and the start body, each snake
    with its own head path since its reset. `update` after every reset and step; `frame(i)` draws snake i.

    Built only when an env is asked to render, so an env without rendering runs none of this."""

    def __init__(self, task, width: int = 256, height: int | None = None, supersample: int = 1):
        cfg = task.cfg
        (cx, cy), rad = cfg.target_center, cfg.target_radius
        start = np.array([[0.0, 0.0], [-task.snake.cfg.length, 0.0]])
        height = width if height is None else height
        extent = scene_extent(start, disk=(cx, cy, rad), aspect=width / height)
        self.task = task
        self.artist = Artist(top_camera(extent, width, height), disk=(cx, cy, rad), supersample=supersample,
                             radius=float(task.snake.cfg.radius))
        self.paths: list[list[np.ndarray]] = [[] for _ in range(task.num_envs)]
        self.scale = max(abs(v) for v in task.controller.action_bounds) if task.controller.name == "torque" else \
            float(getattr(task.controller, "c_t", 0.1))
        """Torque (N·m) of a full bar: the torque limit, or C_t."""

    @property
    def shape(self) -> tuple[int, int, int]:
        """(H, W, 3) of a frame."""
        cam = self.artist.camera
        return cam.height, cam.width, 3

    def update(self, reset=None) -> None:
        """Append every snake's head to its path, after clearing the paths of the snakes just reset (`reset`: a
        (B,) bool mask, all of them if None after a reset of all; False: none, after a step)."""
        x = self.task.rod.x[:2, 0].detach().cpu().double().numpy().T  # (B, 2)
        if reset is not False:
            mask = np.ones(len(x), bool) if reset is None else np.asarray(reset, bool).reshape(-1)
            for i in np.flatnonzero(mask):
                self.paths[i] = []
        for i, p in enumerate(x):
            self.paths[i].append(p)

    def frame(self, i: int = 0) -> np.ndarray:
        """(H, W, 3) uint8 picture of snake i now: target at its true radius, head path, body, time, torque bars,
        and 'touched at T s' once it has touched."""
        t = self.task
        art = self.artist
        c = art.base.copy()
        target = t.target[:, i].detach().cpu().double().numpy()
        art.target_on(c, target, t.cfg.success_radius)
        if len(self.paths[i]) >= 2:
            art.path(c, np.stack(self.paths[i]))
        art.body(c, t.rod.x[..., i].detach().cpu().double().numpy().T)
        reached = bool(t.reached[i])
        note = f"touched at {float(t.game_time[i]):.2f} s" if reached else None
        art.overlay(c, time=float(t.steps[i]) * t.step_seconds, torque=t.torque[:, i].detach().cpu().double().numpy(),
                    torque_scale=self.scale, note=note)
        return c.to_uint8()

    def frames(self) -> np.ndarray:
        """(B, H, W, 3) uint8, every snake."""
        return np.stack([self.frame(i) for i in range(self.task.num_envs)])


def afterimages(camera: Camera, nodes: np.ndarray, times: np.ndarray, t_end: float, target, every: float = 2.0,
                success_radius: float = 0.25, disk: tuple[float, float, float] | None = (4.0, 0.0, 8.0),
                supersample: int = 3, faint: float = 0.18) -> np.ndarray:
    """One episode as after-images (Figures 5 and 6): the body nodes (T, N+1, 3), sampled at `times` (T,), s, drawn
    at t = 0, every, 2·every, ... up to `t_end` and at `t_end` itself, fading from opacity `faint` (the first) to
    0.75 (the last before the end) with the end's body opaque, over the head's path up to `t_end` and the target
    (x, y) at its true radius `success_radius`, m: (H, W, 3) uint8."""
    art = Artist(camera, disk=disk, supersample=supersample)
    c = art.base.copy()
    nodes, times = np.asarray(nodes, dtype=np.float64), np.asarray(times, dtype=np.float64)
    upto = int(np.searchsorted(times, t_end + 1e-9, side="right"))
    art.path(c, nodes[:max(upto, 1), 0, :2], width=0.9)
    shots = np.append(np.arange(0.0, t_end - 1e-9, every), t_end)
    idx = np.minimum(np.searchsorted(times, shots - 1e-9), len(times) - 1)
    for k, i in enumerate(idx[:-1]):
        art.body(c, nodes[i], alpha=faint + (0.75 - faint) * k / max(1, len(shots) - 2), head=False)
    art.target_on(c, target, success_radius)  # over the faded bodies, under the last one
    art.body(c, nodes[idx[-1]])
    uv, k = camera.project(np.array([[target[0], target[1], 0.0]]))
    a = np.linspace(0, 2 * np.pi, 49)
    ring = uv[0] + success_radius * k[0] * np.stack((np.cos(a), np.sin(a)), -1)
    c.line(ring, 0.6, TARGET)  # its outline over everything
    return c.to_uint8()
