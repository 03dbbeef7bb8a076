"""A full disk or a failed write: one sentence, a non-zero exit code, no temp file, no broken file under a final
name; a training that filled the disk resumes once there is room; a reader never sees a half-written checkpoint.

Faults are injected without root: a file size limit (RLIMIT_FSIZE; CPython ignores SIGXFSZ, so a write past the
limit fails with EFBIG, as on a quota), or `spikingsoft.files.put_bytes` replaced by one that writes half its
payload and raises ENOSPC from its Nth call on (tests/fill_disk.py).
"""

import json
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rerun.chunk import RrdReader

from spikingsoft.errors import WriteError
from spikingsoft import files
from spikingsoft.recording import verify_rrd
from spikingsoft.training import checkpoint as ckpt_io
from spikingsoft.training.logs import parse_rows, read_scalars
from small_runs import SMALL

ROOT = Path(__file__).resolve().parent.parent
FILL = Path(__file__).resolve().parent / "fill_disk.py"


def run(script: str, args: list[str], fail_after: int | None = None, fsize: int | None = None, timeout=300):
    """python SCRIPT ARGS in the project, its payload writes failing from call `fail_after` + 1 on, or every file
    limited to `fsize` bytes."""
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    cmd = [sys.executable, str(ROOT / script), *args]
    if fail_after is not None:
        env["FAIL_AFTER"] = str(fail_after)
        cmd = [sys.executable, str(FILL), script, *args]

    def limit():
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env, preexec_fn=limit)


def last_line(r: subprocess.CompletedProcess) -> str:
    return r.stderr.strip().splitlines()[-1]


def ends_in(r: subprocess.CompletedProcess, sentence: str) -> None:
    """The command failed (exit status 1) with `sentence` as its last line and no traceback."""
    assert r.returncode == 1, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    assert last_line(r) == f"error: {sentence}"


def temps(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp")]


def test_training_that_fills_the_disk_mid_run_ends_in_one_sentence_and_resumes(tmp_path):
    run_dir = tmp_path / "run"
    # smoke: a checkpoint every iteration (3 in all); payload writes 1-2 are the first two checkpoints, the third fails
    r = run("train.py", [*SMALL, "ppo.total_frames=48", f"hydra.run.dir={run_dir}"], fail_after=2)
    ends_in(r, f"could not write {run_dir / 'checkpoint.pt'}: the disk is full (No space left on device); the last "
               f"intact checkpoint is {run_dir / 'checkpoint.pt'} (32 frames): free space, then continue with: "
               f"python train.py resume={run_dir}")
    assert ckpt_io.load(run_dir)["frames"] == 32  # the one before the failed write, whole
    assert not temps(run_dir)
    r = run("train.py", [f"resume={run_dir}"])  # room again
    assert r.returncode == 0, r.stderr[-2000:]
    assert ckpt_io.load(run_dir)["frames"] == 48
    assert [i for i, _ in read_scalars(run_dir)["frames"]] == [1, 2, 3]
    assert not temps(run_dir)


def test_training_past_a_file_size_limit_ends_in_one_sentence(tmp_path):
    run_dir = tmp_path / "run"
    r = run("train.py", [*SMALL, "ppo.total_frames=32", f"hydra.run.dir={run_dir}"], fsize=50_000)
    ends_in(r, f"could not write {run_dir / 'checkpoint.pt'}: the file would exceed the file size limit (File too "
               "large); no checkpoint of this run was written yet: free space, then start it again.")
    assert not (run_dir / "checkpoint.pt").exists() and not temps(run_dir)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("trained") / "run"
    r = run("train.py", [*SMALL, "ppo.total_frames=16", f"hydra.run.dir={run_dir}"])
    assert r.returncode == 0, r.stderr[-2000:]
    return run_dir


EVAL = ["episodes=3", "batch=3", "env.time_limit=2.0", "env.compile=false", "threads=1"]


def test_evaluation_whose_recording_fills_the_disk_keeps_only_whole_files(tmp_path, small_run):
    out = tmp_path / "eval"
    r = run("evaluate.py", [f"checkpoint={small_run}", *EVAL, "record=3", f"hydra.run.dir={out}"], fsize=120_000)
    ends_in(r, f"could not write {out / 'recording_dts_3x3_seed0_episode_00000.rrd'}: the file would exceed the file "
               "size limit (File too large).")
    assert not temps(out)
    for rrd in out.glob("*.rrd"):  # the ones written before the failure are whole
        verify_rrd(rrd)
    r = run("evaluate.py", [f"checkpoint={small_run}", *EVAL, "record=3", f"hydra.run.dir={out}"])  # room again
    assert r.returncode == 0, r.stderr[-2000:]
    assert len(list(out.glob("*.rrd"))) == 3 and not temps(out)
    for rrd in out.glob("*.rrd"):
        verify_rrd(rrd)
        assert RrdReader(rrd).blueprints()  # the default blueprint is in the file
    assert json.loads((out / "metrics.json").read_text())["episodes"] == 3


def test_evaluation_that_fills_the_disk_on_its_tables_leaves_no_broken_file(tmp_path, small_run):
    out = tmp_path / "eval"
    # payload writes: the episodes CSV (1), metrics.json (2, fails)
    r = run("evaluate.py", [f"checkpoint={small_run}", *EVAL, f"hydra.run.dir={out}"], fail_after=1)
    ends_in(r, f"could not write {out / 'metrics.json'}: the disk is full (No space left on device).")
    assert not (out / "metrics.json").exists() and not temps(out)
    assert len((out / "episodes_dts_3x3_seed0.csv").read_text().splitlines()) == 4  # header + 3 episodes, whole


def test_a_reader_never_sees_a_half_written_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "train.py", *SMALL, "ppo.total_frames=1600", "ppo.checkpoint_every=1",
                             f"hydra.run.dir={run_dir}"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    loads, frames = 0, set()
    try:
        deadline = time.time() + 300
        while proc.poll() is None and time.time() < deadline:
            if (run_dir / "checkpoint.pt").exists():
                frames.add(ckpt_io.load(run_dir)["frames"])  # raises on a damaged file
                loads += 1
    finally:
        proc.kill()
        proc.wait()
    assert loads >= 20 and len(frames) >= 5, (loads, frames)  # many loads, across many rewrites


def test_write_atomic_reports_a_vanished_or_read_only_folder(tmp_path):
    gone = tmp_path / "gone"
    with pytest.raises(WriteError, match=re.escape(f"could not write {gone / 'x.json'}: the folder no longer exists.")):
        files.write_text(gone / "x.json", "{}")
    assert not gone.exists()  # not silently made again
    with pytest.raises(WriteError, match=re.escape(f"could not create {gone / 'snapshots'}: {gone} no longer exists.")):
        files.make_folder(gone / "snapshots")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # root writes anywhere: nothing to check
            return
        with pytest.raises(WriteError, match="the folder may not be written"):
            files.write_text(ro / "x.json", "{}")
    finally:
        ro.chmod(0o700)


def test_a_failed_check_keeps_the_old_file_and_no_temp(tmp_path):
    target = tmp_path / "recording.rrd"
    target.write_bytes(b"old")
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"\0" * 100)

    def refuse(tmp):
        verify_rrd(bad)

    with pytest.raises(WriteError, match="the written file failed its check"):
        files.write_atomic(target, lambda tmp: Path(tmp).write_bytes(b"new"), verify=refuse)
    assert target.read_bytes() == b"old" and not temps(tmp_path)


def test_a_log_row_cut_short_is_skipped_and_the_rows_before_it_stay():
    assert parse_rows("1,0.5\n2,0.25\n3,0.") == [(1, 0.5), (2, 0.25)]
    assert parse_rows("1,0.5\n2,x\n3,1.5\n") == [(1, 0.5), (3, 1.5)]


def test_free_space_below_the_estimate_is_warned_in_one_line(tmp_path, caplog):
    assert files.warn_if_short(tmp_path, 10 ** 18, "this test's files")
    assert len(caplog.records) == 1 and caplog.records[0].getMessage().startswith(
        f"{tmp_path} has ") and "less than the about 1000000000000 MB that this test's files will write" in \
        caplog.records[0].getMessage()
    assert not files.warn_if_short(tmp_path, 1, "this test's files")


def test_training_logs_that_cannot_be_written_warn_once_and_do_not_stop_the_run(tmp_path, caplog, monkeypatch):
    import errno

    from spikingsoft.training.logs import RunLogger

    logger = RunLogger(tmp_path, first_iteration=0)
    logger.log(1, {"success_rate": 0.5})

    def full(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(logger.csv, "log_scalar", full)
    logger.log(2, {"success_rate": 0.6})
    logger.log(3, {"success_rate": 0.7})
    logger.close()
    warnings = [r.getMessage() for r in caplog.records if "could not be written" in r.getMessage()]
    assert warnings == [f"the csv logs in {tmp_path / 'logs'} could not be written (the disk is full (No space left "
                        "on device)): training goes on without them"]
    assert read_scalars(tmp_path)["success_rate"] == [(1, 0.5)]  # the rows before the failure stay
    assert "tensorboard" not in logger.failed


def test_a_run_folder_deleted_while_its_logs_are_written_is_not_made_again(tmp_path, monkeypatch):
    """The race test_a_run_folder_that_vanishes_mid_run... can hit: the folder goes between the logger's check and
    its writes, and TorchRL's CSV logger makes the folders on a metric's path again (os.makedirs). The logger still
    ends the run in one sentence, and the run folder is not left behind, made again and empty."""
    import shutil

    from spikingsoft.errors import WriteError
    from spikingsoft.training.logs import RunLogger

    run = tmp_path / "run"
    run.mkdir()
    logger = RunLogger(run, first_iteration=0)
    logger.log(1, {"success_rate": 0.5})
    write = logger.csv.log_scalar

    def deleted_then_written(name, value, step=None):
        # TensorBoard's writer thread may still be writing iteration 1's events into logs/tensorboard/, which made
        # the rmtree fail now and then ("Directory not empty"): let it finish first
        logger.tb.experiment.flush()
        shutil.rmtree(run)  # a cleaner, in the middle of an iteration's rows
        write("new_metric", value, step=step)  # a metric first logged now: its folders are made again
        assert (run / "logs" / "csv" / "scalars").is_dir()

    monkeypatch.setattr(logger.csv, "log_scalar", deleted_then_written)
    with pytest.raises(WriteError) as e:
        logger.log(2, {"success_rate": 0.6})
    assert str(e.value) == f"could not write the logs in {run / 'logs'}: the run folder no longer exists."
    logger.close()
    assert not run.exists()


def test_a_writers_own_bug_keeps_its_traceback_and_leaves_no_temp(tmp_path):
    def broken(tmp):
        raise TypeError("a bug in the writer")

    with pytest.raises(TypeError, match="a bug in the writer"):  # not a sentence about the disk
        files.write_atomic(tmp_path / "x.json", broken)
    assert not temps(tmp_path) and not (tmp_path / "x.json").exists()


@pytest.mark.parametrize("code, words", [
    ("ENOSPC", "the disk is full (No space left on device)"),
    ("EDQUOT", "the disk quota is exceeded (Disk quota exceeded)"),
    ("EFBIG", "the file would exceed the file size limit (File too large)"),
    ("EROFS", "the folder is on a read-only filesystem"),
    ("EACCES", "the folder may not be written (permission denied)"),
])
def test_each_failure_of_the_os_is_said_in_words(tmp_path, code, words):
    import errno

    n = getattr(errno, code)

    def fail(tmp):
        raise OSError(n, os.strerror(n), tmp)

    with pytest.raises(WriteError) as e:
        files.write_atomic(tmp_path / "metrics.json", fail)
    assert str(e.value) == f"could not write {tmp_path / 'metrics.json'}: {words}."
    assert not temps(tmp_path)


def test_a_run_folder_that_vanishes_mid_run_ends_in_one_sentence(tmp_path):
    import shutil

    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "train.py", *SMALL, "ppo.total_frames=100000", "ppo.checkpoint_every=5",
                             f"hydra.run.dir={run_dir}"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 300
    while time.time() < deadline and not (run_dir / "checkpoint.pt").exists():
        time.sleep(0.2)
    # a cleaner, a full scratch purge, a mistaken rm -r: the folder leaves its path at once (an rm -r of a folder
    # that is being written can itself fail on "Directory not empty", so the test moves it away, then deletes it)
    os.rename(run_dir, tmp_path / "gone")
    shutil.rmtree(tmp_path / "gone", ignore_errors=True)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1 and "Traceback" not in err, err[-2000:]
    # the logs or the next checkpoint meet the missing folder first, as the rename falls in the iteration
    assert err.strip().splitlines()[-1] in (
        f"error: could not write the logs in {run_dir / 'logs'}: the run folder no longer exists; its checkpoints "
        "went with it: start the run again.",
        f"error: could not write {run_dir / 'checkpoint.pt'}: the folder no longer exists; its checkpoints went with "
        "it: start the run again.")
    assert not run_dir.exists()  # not silently made again
