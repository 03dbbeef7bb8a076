"""What `evaluate.py` does: find the runs, play the episodes, write metrics.json, table.md, episodes CSVs and
recordings into the output folder, print the table."""

from __future__ import annotations

import csv
import io
import json
import math
import time
from pathlib import Path

import torch
from omegaconf import DictConfig

from .cli import explicit_overrides, unwritable
from .config import build_task, device_of, set_threads, to_dict
from .controllers import method_name, method_settings, settings_text
from .errors import ConfigError
from .files import warn_if_short, write_text
from .paper import size_label
from .settings import whole_number
from .evaluation import (aggregate, checkpoint_policy, evaluation_targets, protocol_config, random_policy,
                         run_episodes, run_label, table)
from .training import checkpoint as ckpt_io

METHOD_NAMES = {"dts": "SpikingSoft controller with PPO", "torque": "Vanilla with PPO",
                "cpg": "CPG controller with PPO"}


def find_checkpoints(spec) -> list[Path]:
    """Checkpoint files from a run folder, a file, a multirun folder (all runs below it) or a list of those."""
    if spec is None:
        return []
    specs = list(spec) if isinstance(spec, (list, tuple)) else [spec]
    found: list[Path] = []
    for s in specs:
        p = Path(str(s)).expanduser()
        if p.is_file() or (p / ckpt_io.FILENAME).is_file():
            found.append(ckpt_io.resolve(p))
        elif p.is_dir():
            below = sorted(p.rglob(ckpt_io.FILENAME))
            if not below:
                raise ConfigError(f"no checkpoint under {str(s)!r}: give a run folder, a checkpoint.pt or a "
                                  "multirun folder holding runs.")
            found.extend(below)
        else:
            raise ConfigError(f"no checkpoint at {str(s)!r}: give a run folder holding {ckpt_io.FILENAME} or the "
                              "file itself.")
    return found


RECORDING_BYTES = 1_300_000
"""About the size of one recorded 50 s episode's .rrd (measured: 1.2-1.4 MB at the default trace rates)."""
VIDEO_BYTES = 700_000
"""About the size of one 50 s episode's MP4 at 480 px, 25 frames/s (measured: 240-320 kB for 18-27 s episodes)."""


def check_writable(folder: Path) -> None:
    reason = unwritable(folder)
    if reason:
        raise ConfigError(f"the output folder {str(folder)!r} cannot be written ({reason}); choose another "
                          "with hydra.run.dir=...")


TARGETS_EXAMPLE = "targets=[[9,-4],[12.5,5]]"


def named_targets(value) -> list[tuple[float, float]] | None:
    """The `targets=` option: a non-empty list of [x, y] ground points (m, lab frame) as (x, y) floats, or None when
    it is not given; ConfigError (one sentence) when it is malformed."""
    if value is None:
        return None
    shown = str(value).replace(" ", "")

    def number(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    why = None
    if not isinstance(value, (list, tuple)) or not value:
        why = "it is not a list of targets"
    else:
        bad = [p for p in value if not (isinstance(p, (list, tuple)) and len(p) == 2 and all(map(number, p)))]
        if bad:
            why = f"{str(bad[0]).replace(' ', '')} is not an [x,y] pair of finite numbers"
    if why:
        raise ConfigError(f"targets={shown} is not valid: {why}; give a list of [x,y] pairs in metres, e.g. "
                          f"{TARGETS_EXAMPLE}.")
    return [(float(x), float(y)) for x, y in value]


def outside_disk(targets: list[tuple[float, float]], center, radius: float) -> list[tuple[float, float]]:
    """The targets (x, y) that lie outside the disk of `radius` around `center` that training draws targets from."""
    return [t for t in targets if math.hypot(t[0] - center[0], t[1] - center[1]) > radius]


def validate(c: dict) -> None:
    episodes, record, batch = c.get("episodes"), c.get("record", 0), c.get("batch", 250)
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ConfigError(f"episodes={episodes!r} is not valid: evaluate at least 1 episode (the paper uses 1000).")
    if not (isinstance(record, int) and 0 <= record <= episodes):
        raise ConfigError(f"record={record!r} is not valid: it must lie between 0 and episodes={episodes}.")
    whole_number(batch, "batch", 1)
    whole_number(c.get("eval_seed", 0), "eval_seed")
    if c.get("policy") not in ("trained", "sampled", "random"):
        raise ConfigError(f"policy={c.get('policy')!r} is not valid; accepted: trained, sampled, random.")
    whole_number(c.get("record_every", 10), "record_every", 1)
    whole_number(c.get("record_signals_every", 10), "record_signals_every", 1)
    video = c.get("video", 0)
    if not (isinstance(video, int) and not isinstance(video, bool) and 0 <= video <= episodes):
        raise ConfigError(f"video={video!r} is not valid: it must be a whole number between 0 and "
                          f"episodes={episodes} (the first N episodes of each run are filmed).")
    fps, size = c.get("video_fps", 25), c.get("video_size", 480)
    if not (isinstance(fps, int) and not isinstance(fps, bool) and 1 <= fps <= 100):
        raise ConfigError(f"video_fps={fps!r} is not valid: it must be a whole number of frames per second from 1 "
                          "to 100.")
    from .render import check_pixels

    check_pixels(size, "video_size", 64, 1920, even=True)


FIXED_BY_CHECKPOINT = ("controller", "snake", "ppo", "num_envs", "dtype", "seed")
"""Config groups and keys a checkpoint brings along: a policy plays on the controller and snake it was trained with."""


def ignored_by_checkpoints(over: dict[str, str]) -> list[str]:
    """The command line's overrides (cli.explicit_overrides) that evaluating checkpoints could not honour."""
    return sorted(k for k in over if k.split(".")[0] in FIXED_BY_CHECKPOINT and k not in ckpt_io.IDENTITY_OVERRIDES)


def env_overrides(over: dict[str, str], c: dict) -> dict:
    """The env keys given on the command line (env.K=...), with their parsed values: they apply on top of each
    checkpoint's own env (success radius, target disk, ...), as time_limit, compile and kernel always do."""
    return {k[4:]: c["env"][k[4:]] for k in over if k.startswith("env.") and k[4:] in c.get("env", {})}


def evaluate_one(run_cfg: dict, c: dict, ck: dict | None, label: str, out_dir: Path, env_over: dict | None = None
                 ) -> dict:
    """Evaluate one policy (a loaded checkpoint, or random actions if None) on the shared targets; returns its
    summary (metrics + identity + files). env_over: env settings given for this evaluation (env_overrides)."""
    from .recording import Recorder

    episodes = c["episodes"]
    cfg = protocol_config(run_cfg, c["env"]["time_limit"], env_over, c.get("device", "cpu"),
                          c["env"].get("compile", True), c["env"].get("kernel", "auto"))
    task = build_task(cfg, num_envs=min(c["batch"], episodes), seed=c["eval_seed"])
    if ck is None:
        policy = random_policy(task, c["eval_seed"] + 1)
    else:
        sample = c["policy"] == "sampled"
        if sample:
            torch.manual_seed(c["eval_seed"] + 1)  # the draws, reproducible
        policy = checkpoint_policy(task, ck, sample)
    named = c.get("targets")
    if named is not None:
        targets = torch.tensor(named, dtype=torch.float64).T
    else:
        targets = evaluation_targets(episodes, c["eval_seed"], task.cfg.target_center, task.cfg.target_radius)
    record, video = c["record"], c.get("video", 0)
    recorder = Recorder(out_dir, label) if record else None
    films = None
    if video:
        from .video import VideoWriter

        films = VideoWriter(out_dir, label, c.get("video_fps", 25), c.get("video_size", 480),
                            success_radius=task.cfg.success_radius)

    def on_record(index: int, ep: dict) -> None:
        if recorder and index < record:
            recorder.add(index, ep)
        if films and index < video:
            films.add(index, ep)

    from tqdm.auto import tqdm

    bar = tqdm(total=episodes, unit="episodes", desc=label, dynamic_ncols=True)
    t0 = time.perf_counter()
    try:
        eps = run_episodes(task, policy, targets, record=max(record, video), on_record=on_record,
                           trace_every=c.get("record_every", 10), progress=bar.update,
                           signal_every=c.get("record_signals_every", 10))
    finally:
        bar.close()
        rrds = recorder.close() if recorder else []
    mp4s = films.close(eps.game_time) if films else []
    metrics = eps.metrics()
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["episode", "target_x", "target_y", "success", "game_time", "total_reward", "silence", "destroyed",
                "closest", "torque_mean", "work", "spikes"])
    for i in range(len(eps.success)):
        spikes = "" if eps.spikes is None else int(eps.spikes[i])
        w.writerow([i, *eps.target[i], int(eps.success[i]), eps.game_time[i], eps.total_reward[i], eps.silence[i],
                    int(eps.destroyed[i]), eps.closest[i], eps.torque_mean[i], eps.work[i], spikes])
    episodes_csv = out_dir / f"episodes_{label}.csv"
    write_text(episodes_csv, buf.getvalue())
    snake = run_cfg["snake"]
    return {
        "label": label, "controller": run_cfg["controller"]["name"], "method": method_name(run_cfg["controller"]),
        "method_settings": method_settings(run_cfg["controller"]), "snake": f"{snake['segments']}x{snake['nodes']}",
        "seed": run_cfg.get("seed"), "policy": c["policy"], "metrics": metrics, "episodes_csv": str(episodes_csv),
        "recordings": [str(p) for p in rrds], "videos": [str(p) for p in mp4s], "seconds": time.perf_counter() - t0, "physics": task.physics,
    } | ({"env_overrides": env_over} if env_over else {}) | ({"targets_outside_disk": [
        list(t) for t in outside_disk(named, task.cfg.target_center, task.cfg.target_radius)],
        "target_disk": [*task.cfg.target_center, task.cfg.target_radius]} if named is not None else {})


def point_text(t) -> str:
    """A ground point (x, y) as '(12.5, 5)'."""
    return f"({t[0]:g}, {t[1]:g})"


def targets_note(c: dict, runs: list[dict]) -> str:
    """Where the episodes' targets came from, for the table's footer: eval_seed's draw, or the targets given (and
    which of them lie outside the training disk)."""
    named = c.get("targets")
    if named is None:
        return f"targets from eval_seed={c['eval_seed']}"
    note = outside_note(runs)
    return "targets given: " + ", ".join(map(point_text, named)) + (f" ({note})" if note else "")


def outside_note(runs: list[dict]) -> str | None:
    """'(12.5, 5) lies outside the training disk of radius 8 m around (4, 0)' for the named targets outside it."""
    outside = list(dict.fromkeys(tuple(t) for r in runs for t in r.get("targets_outside_disk", [])))
    if not outside:
        return None
    cx, cy, rad = next(r["target_disk"] for r in runs if "target_disk" in r)
    return (f"{', '.join(map(point_text, outside))} {'lies' if len(outside) == 1 else 'lie'} outside the training disk "
            f"of radius {rad:g} m around {point_text((cx, cy))}")


def row_label(r: dict, by: str) -> str:
    variant = settings_text(r.get("method_settings", {}))  # "Vanilla with PPO (torque_limit=50)", "Random action (...)"
    if r["policy"] == "random":
        name = "Random action" + variant
        return name if by == "Algorithm" else f"{name} ({r['snake']})"
    if by == "Snake Size":
        return size_label(r["snake"])
    name = METHOD_NAMES.get(r["controller"], r["controller"]) + variant
    if r["policy"] == "sampled":
        name += " (sampled actions)"
    return name if by == "Algorithm" else f"{name}, {size_label(r['snake'])}"


def main(cfg: DictConfig, out_dir: Path) -> dict:
    c = to_dict(cfg)
    over = explicit_overrides()
    named = named_targets(c.get("targets"))
    if named is not None:
        if "episodes" in over and c["episodes"] != len(named):
            raise ConfigError(f"episodes={c['episodes']} does not fit the {len(named)} target(s) given: targets= "
                              "plays one episode per target; drop episodes=.")
        c["episodes"], c["targets"] = len(named), named
    validate(c)
    if c.get("video"):
        from .video import ffmpeg_exe

        ffmpeg_exe()  # the extra, before anything is played
    device_of(c.get("device", "cpu"))
    set_threads(c)
    check_writable(out_dir)
    paths = find_checkpoints(c.get("checkpoint"))
    if not paths and c["policy"] != "random":
        raise ConfigError("checkpoint is missing: give checkpoint=<run folder or checkpoint.pt>, or evaluate random "
                          "actions with policy=random.")
    fixed = ignored_by_checkpoints(over) if paths else []
    if fixed:
        raise ConfigError(f"each checkpoint plays with the controller, snake and recipe it was trained with, so "
                          f"{', '.join(f'{k}={over[k]}' for k in fixed)} would be ignored; drop "
                          f"{'it' if len(fixed) == 1 else 'them'} (random actions on a configured controller and "
                          "snake: policy=random without checkpoint).")
    runs_n = max(1, len(paths))
    per_50s = c["record"] * RECORDING_BYTES + c.get("video", 0) * VIDEO_BYTES * (c.get("video_size", 480) / 480) ** 2
    warn_if_short(out_dir, runs_n * (round(per_50s * c["env"]["time_limit"] / 50.0) + c["episodes"] * 120) + 100_000,
                  f"this evaluation's {runs_n * c['record']} recording(s), {runs_n * c.get('video', 0)} video(s), "
                  "episodes CSVs and tables")
    env_over = env_overrides(over, c) if paths else {}
    checkpoints = [ckpt_io.load(p) for p in paths]
    for ck in checkpoints:  # all refused before any is played
        ckpt_io.check_compatible(ck, ckpt_io.asked_identity(over, c))
        if c["policy"] != "random":
            ckpt_io.check_finite(ck)
    runs = []
    if not paths:  # random actions on the configured controller and snake
        runs.append(evaluate_one(c, c, None, f"random_{method_name(c['controller'])}_{c['snake']['segments']}x"
                                               f"{c['snake']['nodes']}", out_dir))
    for i, (p, ck) in enumerate(zip(paths, checkpoints)):
        rc = ck["config"]
        ident = ck["identity"]
        label = run_label(method_name(rc["controller"]), ident["snake"], rc.get("seed", 0), c["policy"])
        if any(r["label"] == label for r in runs):
            label = f"{label}_{i}"
        runs.append(evaluate_one(rc, c, None if c["policy"] == "random" else ck, label, out_dir, env_over)
                    | {"checkpoint": str(p), "frames": int(ck.get("frames", 0))})
    # group seeds of one method / snake size
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["policy"], r["controller"], r["snake"], r["method"]), []).append(r)
    snakes = {k[2] for k in groups}
    controllers = {(k[0], k[3]) for k in groups}
    by = "Algorithm" if len(snakes) == 1 else ("Snake Size" if len(controllers) == 1 else "Run")
    rows, summary = [], []
    table_rows = []  # (key, members, one checkpoint of a seed that has several)
    for key, members in groups.items():
        if len({m["seed"] for m in members}) < len(members):  # e.g. a run's snapshots: not seeds, a row each
            table_rows += [(key, [m], True) for m in members]
        else:
            table_rows.append((key, members, False))
    for key, members, alone in table_rows:
        ms = [m["metrics"] for m in members]
        agg = aggregate(ms) if len(ms) > 1 else ms[0]
        label = row_label(members[0], by)
        if alone:
            label += f" (seed {members[0]['seed']}, {members[0].get('frames', 0):.2e} frames)"
        rows.append((label, agg))
        summary.append({"row": label, "policy": key[0], "controller": key[1], "snake": key[2], "method": key[3],
                        "runs": [m["label"] for m in members], "metrics": agg})
    md = table(rows, by)
    seeds_note = ("± is the std across training seeds" if any(len(v) > 1 for v in groups.values())
                  else "± is the std over episodes")
    md = md + f"\n{c['episodes']} episodes per run, {c['env']['time_limit']:g} s limit, {targets_note(c, runs)}; " \
              f"{seeds_note}.\n"
    result = {"table": summary, "runs": runs, "episodes": c["episodes"], "eval_seed": c["eval_seed"],
              "time_limit": c["env"]["time_limit"]} | ({"targets": [list(t) for t in named]} if named else {})
    write_text(out_dir / "metrics.json", json.dumps(result, indent=2))
    write_text(out_dir / "table.md", md)
    print(md)
    if named and outside_note(runs):
        print(f"note: {outside_note(runs)}.")
    print(f"metrics: {out_dir / 'metrics.json'}\ntable: {out_dir / 'table.md'}")
    from .recording import episode_file

    for r in runs:
        if r["recordings"]:
            glob = out_dir / episode_file(r["label"])
            print(f"recordings: {glob}  ({len(r['recordings'])} file(s), one episode each; play them back together: "
                  f"rerun {glob})")
        if r.get("videos"):
            from .video import video_file

            print(f"videos: {out_dir / video_file(r['label'])}  ({len(r['videos'])} MP4 file(s), one episode each)")
    return result


def traced_episodes(policy: str | Path, targets: list[tuple[float, float]], time_limit: float = 50.0,
                    trace_every: int = 10, signal_every: int = 10) -> tuple[dict, list[dict]]:
    """Play a checkpoint's deterministic policy (a shipped name such as 'dts_3x3', a run folder or a checkpoint.pt)
    on `targets` [(x, y), ...], m, as evaluate.py plays it (its physics, `time_limit` s, one episode a target, all
    at once), tracing every episode (bodies every `trace_every`, torques every `signal_every` substeps: 100 Hz).
    Returns (the run's config, one trace a target: evaluation._episode_trace's arrays, plus `game_time`, s, and
    `destroyed`), for the figures and videos of shipped policies."""
    from .pretrained import resolve

    ck = ckpt_io.load(resolve(policy))
    task = build_task(protocol_config(ck["config"], time_limit), num_envs=len(targets), seed=0)
    traces: dict[int, dict] = {}
    eps = run_episodes(task, checkpoint_policy(task, ck), torch.tensor(targets, dtype=torch.float64).T,
                       record=len(targets), on_record=traces.__setitem__, trace_every=trace_every,
                       signal_every=signal_every)
    return ck["config"], [traces[i] | {"game_time": float(eps.game_time[i]), "destroyed": bool(eps.destroyed[i])}
                          for i in range(len(targets))]
