#!/usr/bin/env bash
# The prepared check for a GPU machine: one GPU and 16 cores for a
# few minutes, the whole check at most DEVICE_CHECK_BUDGET seconds (480 = 8 min).
#
#   bash benchmarks/device_check.sh                                # on the GPU machine
#   OUT=out DEVICE_CHECK_DRY=1 bash benchmarks/device_check.sh     # CPU dry run, M = 1, 2
#
# From a bare machine with the repository copied, in this order, each stage under
# `timeout` (SIGINT, then SIGKILL 15 s later) within what is left of the budget:
#
#   setup        bash deploy/setup.sh (skipped when .venv already has the project)
#   torch        which torch it got, its CUDA build, whether it sees the GPU; with the GPU
#                present but a torch that cannot use it and TORCH_INDEX set (an index that
#                holds the CUDA build of the pinned torch), torch is reinstalled from there
#   update-cpu   benchmarks/throughput.py --only update --device cpu: the learner's
#                update in samples/s (1 torch thread, as the learner actor runs on cpu)
#   update-cuda  the same with --device cuda
#   sweep M=..   experiment (c) per wall-clock: `mpo train` (distributed, USV duel, MPO)
#                with M = 1, 2, 4, 8, 14 scene workers, the same env-step budget, the
#                evaluation against the scripted players every few updates; with CUDA,
#                every run is `mpo train --learner-gpus 1` end to end
#   baseline     the largest M again with the learner on cpu (only when the sweep used the
#                GPU): what the GPU learner buys end to end
#   report       benchmarks/device_check_report.py and `mpo plot curves --x time`
#
# Without CUDA the cuda stages are skipped, each with a line saying so, and the sweep runs
# with the learner on cpu. Everything goes under $OUT (default ./device_out), at most
# 8 files: device_check.json (every number, each stage's status and time),
# device_check.log (all output), success_vs_wallclock.png (success and return against the
# scripted players over wall-clock, one line per M), selfplay_vs_wallclock.png (mpo plot
# curves). The run directories stay in DEVICE_CHECK_WORK (default: a new temporary folder).
#
# Settings (environment; dry-run values in brackets): DEVICE_CHECK_BUDGET 480 [480],
# DEVICE_CHECK_SCENES "1 2 4 8 14" ["1 2"], DEVICE_CHECK_STEPS 150000 [6144],
# DEVICE_CHECK_EVAL_EPISODES 100 [10], DEVICE_CHECK_RUN_LIMIT 75 [60], TORCH_INDEX (unset).
# A run trains for at most RUN_LIMIT seconds (`mpo train --time-limit`) and at most what the
# budget leaves once each later run of the sweep is kept what it needs at least: its
# RUN_OVERHEAD plus its env steps at SCENE_RATE per scene (30 s + 3,000/s [120 s +
# 1,000/s]). The cpu baseline gets only what is left over. The JSON says whether a run
# reached its env-step budget.
set -euo pipefail
cd "$(dirname "$0")/.."

DRY=${DEVICE_CHECK_DRY:-0}
if [ "$DRY" = 1 ]; then
  BUDGET=${DEVICE_CHECK_BUDGET:-480}
  SCENES=${DEVICE_CHECK_SCENES:-"1 2"}
  STEPS=${DEVICE_CHECK_STEPS:-6144}
  EVAL_EPISODES=${DEVICE_CHECK_EVAL_EPISODES:-10}
  RUN_LIMIT=${DEVICE_CHECK_RUN_LIMIT:-60}
  ROUND_STEPS=1024   # env steps per update (TrainConfig.steps_per_round; default 4096)
  EVAL_EVERY=1       # updates between the evaluations during training (a run is 6 updates:
  #                  at 2, a CI run once had none land before the end; each needs the next update)
  EVAL_EVERY_EPISODES=10
  UPDATE_ARGS=(--round-steps 1024 --update-repeats 2)
  RUN_OVERHEAD=120  # seconds a run needs beside training: Ray's start, three evaluations, exit
  #                  (Ray's start alone took over 100 s on 2 cores shared with other jobs)
  SCENE_RATE=1000   # env steps/s of one scene, to plan the budget (2 shared cores)
else
  BUDGET=${DEVICE_CHECK_BUDGET:-480}
  SCENES=${DEVICE_CHECK_SCENES:-"1 2 4 8 14"}
  STEPS=${DEVICE_CHECK_STEPS:-150000}
  EVAL_EPISODES=${DEVICE_CHECK_EVAL_EPISODES:-100}
  RUN_LIMIT=${DEVICE_CHECK_RUN_LIMIT:-75}
  ROUND_STEPS=4096
  EVAL_EVERY=4
  EVAL_EVERY_EPISODES=50
  UPDATE_ARGS=(--update-repeats 3)
  RUN_OVERHEAD=30
  SCENE_RATE=3000
fi
REPORT_RESERVE=30 # kept back for the report stage
OUT=${OUT:-./device_out}
WORK=${DEVICE_CHECK_WORK:-$(mktemp -d)}
PY=.venv/bin/python
MPO=.venv/bin/mpo
mkdir -p "$OUT" "$WORK/runs"
LOG="$OUT/device_check.log"
: >"$LOG"
: >"$WORK/stages.tsv"
STARTED=$(date +%s)
DEADLINE=$((STARTED + BUDGET))
export PYTHONUNBUFFERED=1

say() { echo "[device_check $(date -u +%H:%M:%S) +$(($(date +%s) - STARTED))s] $*" | tee -a "$LOG"; }
left() { echo $((DEADLINE - $(date +%s))); }
record() { printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$@" >>"$WORK/stages.tsv"; }
skip() {  # NAME REASON
  say "$1: skipped: $2"
  record "$1" skipped "" "" "" "$2"
}

# stage NAME CAP RESERVE CMD...: CMD under `timeout`, for at most CAP seconds and at most
# what is left of the budget less RESERVE; its output to the console and the log.
stage() {
  local name=$1 cap=$2 reserve=$3
  shift 3
  local limit=$(($(left) - reserve))
  if ((limit > cap)); then limit=$cap; fi
  if ((limit < 10)); then
    skip "$name" "only $(left) s of the ${BUDGET} s budget left"
    return 1
  fi
  say "$name: start (limit ${limit} s)"
  local t0 rc status=ok
  t0=$(date +%s)
  set +e
  timeout -s INT -k 15 "$limit" "$@" 2>&1 | tee -a "$LOG"
  rc=${PIPESTATUS[0]}
  set -e
  if ((rc == 124 || rc == 137)); then status=timeout; elif ((rc != 0)); then status=failed; fi
  say "$name: $status (exit $rc, $(($(date +%s) - t0)) s)"
  record "$name" "$status" "$rc" "$(($(date +%s) - t0))" "$limit" ""
  return "$rc"
}

say "start: budget ${BUDGET} s, dry run ${DRY}, M = ${SCENES}, ${STEPS} env steps per run," \
  "$(nproc) CPUs, OUT=${OUT}"

# -- setup ---------------------------------------------------------------------------------
venv_ok() {  # the project and its heavy dependencies are installed (found, not imported)
  [ -x "$PY" ] && "$PY" -c 'import importlib.util as u, sys
sys.exit(any(u.find_spec(m) is None for m in ("envs", "learner", "mujoco", "ray", "torch")))' \
    >/dev/null 2>&1
}
if venv_ok; then
  skip setup ".venv already has the project (deploy/setup.sh not run)"
else
  stage setup 240 $((REPORT_RESERVE + 120)) bash deploy/setup.sh || true
  if ! venv_ok; then
    say "setup: the project is not installed; nothing else can run"
    printf '{"settings": {"dry_run": %s, "budget_s": %s}, "error": "setup failed", "stages": []}\n' \
      "$([ "$DRY" = 1 ] && echo true || echo false)" "$BUDGET" >"$OUT/device_check.json"
    exit 1
  fi
fi

# -- torch -----------------------------------------------------------------------------------
cuda_available() { "$PY" -c 'import json, sys; sys.exit(0 if json.load(open(sys.argv[1]))["cuda_available"] else 1)' "$WORK/torch.json"; }
stage torch 60 $((REPORT_RESERVE + 60)) "$PY" benchmarks/device_check_report.py torch "$WORK/torch.json" || true
if [ -f "$WORK/torch.json" ] && ! cuda_available && command -v nvidia-smi >/dev/null &&
  nvidia-smi -L 2>/dev/null | grep -q GPU; then
  pin=$(grep -o '"torch==[^"]*"' pyproject.toml | tr -d '"')
  if [ -n "${TORCH_INDEX:-}" ]; then
    say "torch: a GPU is here but ${pin} as installed cannot use it; reinstalling from TORCH_INDEX"
    stage torch-cuda 240 $((REPORT_RESERVE + 120)) bash -c \
      "'$PY' -m pip uninstall -y -q torch && '$PY' -m pip install -q '$pin' --index-url \"\$TORCH_INDEX\"" || true
    stage torch 60 $((REPORT_RESERVE + 60)) "$PY" benchmarks/device_check_report.py torch "$WORK/torch.json" || true
  else
    say "torch: a GPU is here but the installed torch cannot use it; set TORCH_INDEX to an" \
      "index with the CUDA build of ${pin} to reinstall it"
  fi
fi
CUDA=0
if [ -f "$WORK/torch.json" ] && cuda_available; then CUDA=1; fi
if [ "$CUDA" = 0 ]; then
  say "cuda: torch sees no CUDA device: the cuda stages are skipped, the sweep's learner is on cpu"
fi

# -- the settings, for the report ----------------------------------------------------------------
read -r -a MS <<<"$SCENES"
MAX_M=${MS[0]}
for m in "${MS[@]}"; do
  if ((m > MAX_M)); then MAX_M=$m; fi
done
"$PY" - "$WORK/settings.json" <<EOF
import json, sys
json.dump({
    "dry_run": "$DRY" == "1", "budget_s": $BUDGET, "cpus": $(nproc),
    "scenes": [$(echo "${MS[@]}" | tr ' ' ',')], "steps": $STEPS,
    "eval_episodes": $EVAL_EPISODES, "run_limit_s": $RUN_LIMIT,
    "run_overhead_s": $RUN_OVERHEAD, "planning_scene_rate": $SCENE_RATE,
    "steps_per_round": $ROUND_STEPS, "eval_every": $EVAL_EVERY,
    "eval_every_episodes": $EVAL_EVERY_EPISODES,
    "sweep_learner": "cuda" if $CUDA else "cpu",
    "baseline_run": "M${MAX_M}-cpu" if $CUDA else None, "baseline_scenes": $MAX_M,
    "env": "usv", "algo": "mpo", "runtime": "distributed (Ray, one actor per scene)",
}, open(sys.argv[1], "w"), indent=2)
EOF
cat >"$WORK/train.yaml" <<EOF
steps_per_round: $ROUND_STEPS
eval_every: $EVAL_EVERY
eval_every_episodes: $EVAL_EVERY_EPISODES
EOF

# -- the learner's update, cpu and cuda ----------------------------------------------------------
stage update-cpu 120 $((REPORT_RESERVE + 60)) "$PY" benchmarks/throughput.py --only update \
  --device cpu "${UPDATE_ARGS[@]}" --out "$WORK/update_cpu.json" || true
if [ "$CUDA" = 1 ]; then
  stage update-cuda 120 $((REPORT_RESERVE + 60)) "$PY" benchmarks/throughput.py --only update \
    --device cuda "${UPDATE_ARGS[@]}" --out "$WORK/update_cuda.json" || true
else
  skip update-cuda "torch sees no CUDA device"
fi

# -- experiment (c) per wall-clock: M scene workers, the same env-step budget -------------------
need() {  # M: the seconds a run of M scenes needs at least (scene-bound, SCENE_RATE each)
  echo $((RUN_OVERHEAD + STEPS / (SCENE_RATE * $1) + 1))
}
train() {  # NAME M RESERVED EXTRA_FLAGS...: one `mpo train` run, leaving RESERVED seconds
  local name=$1 m=$2 reserved=$3
  shift 3
  local limit=$(($(left) - REPORT_RESERVE - RUN_OVERHEAD - reserved))
  if ((limit > RUN_LIMIT)); then limit=$RUN_LIMIT; fi
  if ((limit < 10)); then
    skip "$name" "only $(left) s of the ${BUDGET} s budget left (${reserved} s kept for the runs after it)"
    return 0
  fi
  stage "$name" $((limit + RUN_OVERHEAD)) "$REPORT_RESERVE" "$MPO" train --env usv --algo mpo \
    --scenes "$m" --steps "$STEPS" --time-limit "$limit" --eval-episodes "$EVAL_EPISODES" \
    --seed 0 --config "$WORK/train.yaml" --no-progress --out "$WORK/runs/$name" "$@" || true
}
gpu_flags=()
if [ "$CUDA" = 1 ]; then gpu_flags=(--learner-gpus 1); fi
for i in "${!MS[@]}"; do
  reserved=0  # what the later runs of the sweep need at least
  for m in "${MS[@]:i+1}"; do reserved=$((reserved + $(need "$m"))); done
  train "M${MS[i]}" "${MS[i]}" "$reserved" ${gpu_flags[@]+"${gpu_flags[@]}"}
done
if [ "$CUDA" = 1 ]; then
  train "M${MAX_M}-cpu" "$MAX_M" 0  # only with time left over: nothing is kept for it
else
  skip baseline "the sweep's learner was on cpu already (no CUDA): no separate cpu baseline"
fi

# -- report ------------------------------------------------------------------------------------------
stage report 60 0 "$PY" benchmarks/device_check_report.py report --work "$WORK" --out "$OUT" || true
groups=()
for m in "${MS[@]}"; do
  if [ -s "$WORK/runs/M$m/metrics.jsonl" ]; then groups+=("M$m=$WORK/runs/M$m"); fi
done
if ((${#groups[@]})); then
  stage plot-curves 60 0 "$MPO" plot curves "${groups[@]}" --x time \
    --title "USV duel, MPO: self-play return and success over wall-clock, per M" \
    --out "$OUT/selfplay_vs_wallclock.png" || true
fi
# the report again, so that device_check.json holds the last stages' lines too
"$PY" benchmarks/device_check_report.py report --work "$WORK" --out "$OUT" >/dev/null 2>&1 || true
say "done in $(($(date +%s) - STARTED)) s of ${BUDGET}; results in ${OUT}, runs in ${WORK}"
