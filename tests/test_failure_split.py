"""results/failure_split.py: the split of an evaluation's failures, checked on a hand-made episodes CSV."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_failures_are_split_by_closest_approach_and_by_side(tmp_path):
    f = tmp_path / "episodes_dts_5x3_seed9.csv"
    f.write_text("episode,target_x,target_y,success,game_time,total_reward,silence,destroyed,closest\n"
                 "0,3.0,1.0,1,10.0,-100,0.2,0,0.20\n"     # ahead, touched
                 "1,5.0,-2.0,0,50.0,-900,0.3,0,0.40\n"    # ahead, near miss
                 "2,-1.0,3.0,1,30.0,-500,0.1,0,0.24\n"    # beside the body, touched
                 "3,-2.0,-3.0,0,50.0,-900,0.4,0,2.50\n"   # beside the body, far
                 "4,-0.5,6.0,0,20.0,-6000,0.0,1,1.00\n")  # beside the body, destroyed
    r = subprocess.run([sys.executable, str(ROOT / "results" / "failure_split.py"), str(f)], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ("dts_5x3_seed9: 3 of 5 failed (1 within 0.5 m, 1 2 m or more away, 1 destroyed); success "
                        "33.3% on the 3 targets with x < 0 (1 : 0 at y > 0 : y < 0), 50.0% on the others\n")
