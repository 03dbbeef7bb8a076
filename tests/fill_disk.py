"""Run one of the project's entry points as a disk that fills up would: `python tests/fill_disk.py train.py ARGS`.

From payload write FAIL_AFTER + 1 on (counted over `spikingsoft.files.put_bytes`, through which every checkpoint,
table, CSV and figure goes), each write puts half its bytes on disk and then raises ENOSPC, as a full disk does.
"""

import errno
import os
import runpy
import sys
from pathlib import Path

import spikingsoft.files as files

ROOT = Path(__file__).resolve().parent.parent
FAIL_AFTER = int(os.environ["FAIL_AFTER"])
calls = 0
real = files.put_bytes


def filling(tmp: str, data: bytes) -> None:
    global calls
    calls += 1
    if calls <= FAIL_AFTER:
        return real(tmp, data)
    with open(tmp, "wb") as f:
        f.write(data[: len(data) // 2])
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), tmp)


files.put_bytes = filling
script = sys.argv[1]
sys.argv = [script, *sys.argv[2:]]
sys.path.insert(0, str(ROOT))
runpy.run_path(str(ROOT / script), run_name="__main__")
