#!/bin/bash
# A results study's trainings, one after another, each trained (or resumed), evaluated and collected:
#
#     nohup results/queue.sh results/tables_plan.txt > queue1.log 2>&1 &      # on 2 cores: start two of these
#     nohup results/queue.sh results/tables_plan.txt > queue2.log 2>&1 &
#
# Each line of the plan is `FOLDER NAME ARGS...` (a results folder, the run's name, train.py's overrides); blank
# lines and lines starting with # are skipped. A worker takes the first run of the plan that is neither finished
# (FOLDER/runs/NAME/metrics.json) nor held by another worker (a lock under $TMPDIR that dies with its holder), so
# workers started again after an interruption take up the interrupted runs first, then the rest in order. For each:
#   1. train into FOLDER/in_progress/NAME (`train.py ARGS threads=1`), or resume the checkpoint already there;
#      its output goes to FOLDER/in_progress/NAME/cli.log;
#   2. once trained to its frames: move it to FOLDER/runs/NAME, evaluate it on the 1000 fixed targets (eval_seed
#      2024, 50 s, deterministic; or EVAL_SEED's) into FOLDER/evaluation/NAME_<EVAL_SEED>/ and collect it (results/collect.py:
#      runs/NAME/metrics.json, evaluation/episodes_<label>.csv);
#   3. evaluate its snapshots the same way into FOLDER/evaluation/NAME_snapshots/ (metrics and table; their
#      episodes CSVs are dropped) and write runs/NAME/success_vs_frames.csv.
# To stop: `touch PLAN.stop` lets the runs in progress finish and starts no more; `pkill -TERM -f train.py` stops
# them now, after their iteration in progress, with a checkpoint (a stopped run's worker ends too).
# PY (default .venv/bin/python), EPISODES (default 1000), EVAL_ARGS (more evaluate.py overrides, e.g. for a
# quick test), EVAL_SEED (default 2024, the fixed targets; a screen that chooses settings sets another, e.g. 7, the
# validation targets) and TRAIN_ARGS (train.py overrides added to every run of the plan, e.g. stop_at=3000000 for a
# screen at 3e6 frames of the 1e7 schedule) may be set in the environment.
set -u
cd "$(dirname "$0")/.."
PLAN=$1
PY=${PY:-.venv/bin/python}
EPISODES=${EPISODES:-1000}
EVAL_ARGS=${EVAL_ARGS:-}
EVAL_SEED=${EVAL_SEED:-2024}
TRAIN_ARGS=${TRAIN_ARGS:-}
LOCKS=${TMPDIR:-/tmp}/spikingsoft-queue
mkdir -p "$LOCKS"
say() { echo "$(date -u +%FT%TZ) $*"; }

frames_of() {  # the frames of a run folder's checkpoint
    "$PY" -c "import sys; from spikingsoft.training import checkpoint as c; print(c.load(sys.argv[1])['frames'])" "$1"
}

evaluate() {  # evaluate CHECKPOINTS OUT
    # shellcheck disable=SC2086  # the overrides are words
    "$PY" evaluate.py "checkpoint=[$1]" episodes="$EPISODES" eval_seed="$EVAL_SEED" threads=1 $EVAL_ARGS hydra.run.dir="$2" \
        > "$2.log" 2>&1 \
        && mv "$2.log" "$2/evaluate.log"
}

run_one() {  # run_one FOLDER NAME ARGS: 0 once collected, else train.py's status (>= 128: stopped by a signal)
    local folder=$1 name=$2 args=$3 d=$1/in_progress/$2 run=$1/runs/$2 rc
    if [ -e "$run/checkpoint.pt" ]; then  # trained and moved before, not yet collected
        collect_one "$folder" "$name"
        return
    fi
    mkdir -p "$d"
    if [ -e "$d/checkpoint.pt" ]; then
        say "resume $d at $(frames_of "$d") frames"
        # shellcheck disable=SC2086  # the overrides are words
        "$PY" train.py resume="$d" $TRAIN_ARGS >> "$d/cli.log" 2>&1
    else
        say "train $d: $args"
        # shellcheck disable=SC2086  # the overrides are words
        "$PY" train.py $args $TRAIN_ARGS threads=1 hydra.run.dir="$d" >> "$d/cli.log" 2>&1
    fi
    rc=$?
    if [ $rc != 0 ]; then
        say "$d: train.py exited with status $rc (see $d/cli.log)"
        return $rc
    fi
    mkdir -p "$folder/runs"
    mv "$d" "$run" || return 1
    say "trained $run ($(frames_of "$run") frames)"
    collect_one "$folder" "$name"
}

collect_one() {  # collect_one FOLDER NAME: evaluate runs/NAME and its snapshots, and collect it
    local folder=$1 name=$2 run=$1/runs/$2 snaps
    mkdir -p "$folder/evaluation"
    evaluate "$run" "$folder/evaluation/${name}_${EVAL_SEED}" || { say "$run: evaluation failed"; return 1; }
    "$PY" results/collect.py "$folder" "$folder/evaluation/${name}_${EVAL_SEED}" "$run" || return 1
    snaps=$(ls "$run"/snapshots/checkpoint_*.pt 2>/dev/null | sort -V | paste -sd, -)
    if [ -n "$snaps" ]; then
        evaluate "$snaps" "$folder/evaluation/${name}_snapshots" || { say "$run: snapshot evaluation failed"; return 1; }
        rm -f "$folder/evaluation/${name}_snapshots"/episodes_*.csv
        "$PY" -m spikingsoft.paper curve "$folder/evaluation/${name}_snapshots/metrics.json" \
            "$folder/evaluation/${name}_${EVAL_SEED}/metrics.json" --out "$run/success_vs_frames.csv" > /dev/null
    fi
    say "collected $run"
}

while [ ! -e "$PLAN.stop" ]; do
    picked=""
    while read -r folder name args; do
        [[ -z "${folder:-}" || "$folder" == \#* ]] && continue
        [ -e "$folder/runs/$name/metrics.json" ] && continue
        exec 9> "$LOCKS/$(echo "$folder/$name" | tr / _).lock"
        if flock -n 9; then picked=1; break; fi
        exec 9>&-
    done < "$PLAN"
    if [ -z "$picked" ]; then say "nothing left to take in $PLAN"; break; fi
    run_one "$folder" "$name" "${args:-}"
    rc=$?
    exec 9>&-
    if [ $rc -ge 128 ]; then say "stopped by a signal: this worker ends"; break; fi
    if [ $rc != 0 ]; then say "$folder/$name failed: this worker ends (fix it, then start the worker again)"; break; fi
done
