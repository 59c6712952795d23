#!/usr/bin/env bash
# The GPU measurements of docs/performance.md, one mode per device call (each fits one 10-minute command).
#
#   bash benchmarks/gpu_suite.sh bench  OUT    # rollout throughput: this version, version 0.1 (.baseline/), window vs all
#   bash benchmarks/gpu_suite.sh paper  OUT [ARGS...]  # the paper-sized run (K = 10, 5 seeds, 100 + 100 generations),
#                                                  timed; ARGS go to benchmarks/protocol.py (e.g. --generations 20
#                                                  --target-generations 20 --block 10: at the defaults the whole run
#                                                  takes about 17 min on an H200, more than one 10-minute command);
#                                                  WARP=1: warp-lang brought as for `warp` (warp-stage first), for
#                                                  ARGS with --control.mjx_impl warp; KEEP_RUN=1: the run
#                                                  folder back too (paper_run.tgz, no checkpoints)
#   bash benchmarks/gpu_suite.sh study  OUT [RUN [ARGS...]]  # the 20-seed study (experiments/study.py
#                                                  --preset study ARGS), resumable: an existing RUN is continued;
#                                                  ARGS with --control.mjx_impl warp, or WARP=1 (the preset's
#                                                  "auto" then finds warp-lang): on MuJoCo Warp (carry
#                                                  .warp-b/ after warp-stage, as for `warp`)
#   bash benchmarks/gpu_suite.sh baselines OUT [ARGS...]     # experiments/baselines.py --preset study ARGS
#   bash benchmarks/gpu_suite.sh compile OUT [ARGS...]  # target 5: compilation paid by a first and a repeated
#                                                  paper-shaped run, kept traces off and on (compile_time.py),
#                                                  and with traces kept a repeat and a first run with the
#                                                  prefetch threads on; EXPORTS=1: the traces-kept runs only;
#                                                  then the largest cache entries' reads (cache_read.py)
#   bash benchmarks/gpu_suite.sh physics OUT old|ls8|new|warp [ARGS...]  # the fidelity issue's cost of the
#                                                  defaults' physics (warp: the defaults on MuJoCo Warp, needs
#                                                  warp-stage first, as `warp` does): rollout throughput and the paper-shaped run
#                                                  (protocol.py --generations 10 --target-generations 10
#                                                  --block 5 ARGS: a compiled and a steady chunk a task) at the
#                                                  physics before 2026-12-22 (old: 2 and 6 iterations, 3.0 N m)
#                                                  or the defaults (new); both do not fit one command (425 s and
#                                                  447 s on an H100), so run them in two calls on the same warm
#                                                  machine (one card)
#   bash benchmarks/gpu_suite.sh precision OUT  # the fidelity issue's matrix-product precision (control.matmul_precision):
#                                                  two study conditions' final gaits on MJX at JAX's default
#                                                  (TF32) and at float32, against their native fall_rate64.json,
#                                                  and the rollout speed at both
#   bash benchmarks/gpu_suite.sh xla-flags OUT  # the speed issue's launch latency: rollouts at batches 480, 2,400
#                                                  and 16,384 under XLA's defaults, with while loops in command
#                                                  buffers, and with Triton GEMMs, a process each (fitness
#                                                  digest and mean per row);
#                                                  and at control.ls_iterations 4 instead of 8;
#                                                  TERRAINS=flat or rough for one terrain a call; VARIANTS
#                                                  picks variants (xla_default_again, xla_determ,
#                                                  xla_determ_again: is a process's MJX repeatable)
#   bash benchmarks/gpu_suite.sh line-search OUT  # the fidelity issue's line-search cap on MJX: the validated gaits
#                                                  of iter4_torque1.0 and samples2 at 8 and 4 iterations, against
#                                                  their native fall_rate64.json
#   bash benchmarks/gpu_suite.sh protocol OUT jax|warp [ARGS...]  # the speed issue's targets 1 and 2 on one
#                                                  implementation: the paper's shapes at the defaults for 10 + 10
#                                                  generations, K = 10 (as `physics`) then K = 1 (fidelity and
#                                                  unseen terrains off), each under a timeout (K10_LIMIT 330 s,
#                                                  K1_LIMIT 230 s; KS="10" or "1": one of them); warp needs
#                                                  warp-stage first and .warp-b/
#   bash benchmarks/gpu_suite.sh native OUT [ARGS...]  # the speed issue's target 4 at K = 10 (KS="1" or "10 1": the
#                                                  strict K = 1 too): the paper's shapes
#                                                  for 10 + 10 generations (fidelity and unseen terrains off) on
#                                                  MJX (IMPL jax or warp, chunks of 5, K10_LIMIT 300 s, K1_LIMIT 230 s;
#                                                  MJX=0: not), then
#                                                  natively on all cores (chunks of 1, asked to stop after
#                                                  NATIVE_STOP s, 180: a native source generation took 78 s on
#                                                  an H100 host's 16 cores); ROLLOUTS=1: then the rollout
#                                                  benchmark, native at batch 1,024 and MJX at 4,096
#   bash benchmarks/gpu_suite.sh warp-compile OUT [ARGS...]  # the speed issue's targets 1 and 5 on MuJoCo Warp:
#                                                  compilation paid by a paper-shaped run (2 + 2 generations) with
#                                                  the step's Warp modules compiled at once (the default), again
#                                                  with both caches warm, and compiled one after another
#                                                  (REPS="preload repeat serial"; WC_LIMIT 280 s each; COLD=1:
#                                                  what earlier runs wrote deleted before each but repeat); needs
#                                                  warp-stage first and .warp-b/
#   bash benchmarks/gpu_suite.sh warp-graph OUT  # the speed issue's target 2 on MuJoCo Warp: the CUDA graph modes of
#                                                  MJX's Warp binding (MJX_HEXAPOD_WARP_GRAPH; GRAPHS picks them,
#                                                  default "warp warp_staged warp_staged_ex none"; "jax" and
#                                                  "jax_cmdbuf" failed on an H200, docs/performance.md)
#                                                  at the strict protocol's batches (flat 2,400, rough 480) and
#                                                  rough 4,096, a process each (GRAPH_LIMIT 150 s), with the
#                                                  graphs each captured; needs warp-stage first and .warp-b/
#   bash benchmarks/gpu_suite.sh warp-stage OUT  # first of two calls on one warm machine: keeps the first part of
#                                                  warp-lang (.warp-a/, carried) under /tmp/warp-parts
#   bash benchmarks/gpu_suite.sh warp OUT [COND...]  # the speed issue's MuJoCo Warp lever (control.mjx_impl="warp")
#                                                  against the JAX implementation, same card, same command:
#                                                  rollout throughput flat 16,384 and rough 4,096, each impl; then
#                                                  each COND's validated gaits on MuJoCo Warp from its native
#                                                  fall_rate64.json's starts (default: iter4_torque1.0). Needs
#                                                  .warp-b/ carried (warp-lang's second part; docs/gpu.md, "MuJoCo
#                                                  Warp") and warp-stage run just before on the same machine;
#                                                  WARP_ALL=1: rough also with every block (no window);
#                                                  WARP_ROLLOUTS=0: the fall rates alone;
#                                                  FALL_RATE_BEFORE=S: the fall rates only if under S seconds
#                                                  have passed (330; on one H200 the rollouts took 175 s, and
#                                                  98 s with Warp's kernels compiled by an earlier process)
#   bash benchmarks/gpu_suite.sh fidelity-ab OUT  # the fidelity check of one paper-shaped run (1 + 1 generations),
#                                                  timed with .baseline-eval/ (`git archive 835e174`: before the
#                                                  packed same-starts look) and with this version, cache off
#   bash benchmarks/gpu_suite.sh report-ab OUT TGZ COND  # target 6: the evaluation and report of a finished run
#                                                  (condition COND of the study folder in TGZ) made again by
#                                                  resuming a copy without its results.json, with
#                                                  .baseline-eval/ (an earlier version: `git archive REV`) and
#                                                  with this version, each a fresh process with its own fresh
#                                                  compilation cache; OUT/report_{old,new}.json: the timings
#
# CACHE_TGZ=FILE (any mode): the compilation cache unpacked from FILE first (study mode leaves OUT/jax-cache.tgz).
# STOP_AFTER=S: baselines stop after S seconds (baselines.partial.json keeps each finished method); the
# study gets SIGINT after S seconds, finishes its chunk, checkpoints and is continued by the next call
# (the machine keeps RUN between calls while it is warm; otherwise carry it back: the call leaves
# OUT/study-run.tgz; extract it here, e.g. `tar xzf FILES_AT/study-run.tgz -C runs`, and name the folder in the
# next call's carry, or keep the tgz in the checkout and name it in STUDY_TGZ). While the study runs,
# OUT/study-run-partial.tgz is RUN as it stood up to PARTIAL_EVERY (40) seconds before, for a call cut short.
#
# Needs, beside the checkout: .wheels/ (MuJoCo for the offline host, docs/gpu.md); for `bench`,
# .baseline/ (version 0.1 of this repository: `git archive 6e00dc5 | tar -x -C .baseline`); for
# `baselines`, .wheels-evosax/ (evosax 0.3.2, flax 0.12.8, optax and their pure-Python dependencies
# for Python 3.12, downloaded with `pip download --no-deps`).
# Every step prints as it goes and writes JSON under OUT; nvidia-smi samples the GPU every 0.5 s.
# A device call brings back at most 8 files: where a mode leaves more, they come back packed in OUT/outputs.tgz.
set -uo pipefail
mode=${1:?mode: bench | paper | study | compile | baselines | fidelity-ab | report-ab | physics | precision | xla-flags | line-search | protocol | native | warp-compile | warp-graph | warp-stage | warp}
out=${2:?output folder}
mkdir -p "$out"
python -m pip install -q --no-index --no-deps .wheels/*.whl 2>&1 | tail -1
[ "$mode" = baselines ] && python -m pip install -q --no-index --no-deps .wheels-evosax/*.whl 2>&1 | tail -1
# the traced programs a run keeps for the next (mjx_hexapod/programs.py, target 5) need flatbuffers, which
# ../shared/gpu/fetch-wheels.sh does not fetch (docs/gpu.md's download command does)
python -c "import flatbuffers" 2>/dev/null || echo "note: no flatbuffers here (add its wheel to .wheels, docs/gpu.md):" \
  "every process traces its MJX programs again, whatever MJX_HEXAPOD_EXPORT says"
(nvidia-smi --query-gpu=timestamp,utilization.gpu,memory.used --format=csv,noheader -lms 500 > "$out/gpu_util.csv" 2>/dev/null) &
sampler=$!
# the 8-file limit (header): where a mode left more files in OUT, however it ended, all but its .tgz files
# are packed in OUT/outputs.tgz
pack_out() {
  local n packed; n=$(find "$out" -maxdepth 1 -type f | wc -l)
  if [ "$n" -gt 8 ]; then
    packed=$(cd "$out" && find . -maxdepth 1 -type f ! -name '*.tgz' -printf '%P\n')  # plain names (the README)
    (cd "$out" && tar czf outputs.tgz $packed && rm -f $packed) && echo "$n files in OUT: packed in $out/outputs.tgz"
  fi
}
trap 'kill $sampler 2>/dev/null; wait $sampler 2>/dev/null; pack_out' EXIT
export PYTHONPATH=$PWD PYTHONUNBUFFERED=1 MUJOCO_GL=disable MJX_HEXAPOD_CACHE=/tmp/jax-cache
# CACHE_TGZ (header): a fresh machine of the same kind of card need not compile the study's programs again
if [ -n "${CACHE_TGZ:-}" ]; then
  mkdir -p "$MJX_HEXAPOD_CACHE" && tar xzf "$CACHE_TGZ" -C "$MJX_HEXAPOD_CACHE" \
    && echo "compilation cache from $CACHE_TGZ: $(ls "$MJX_HEXAPOD_CACHE" | wc -l) entries" || echo "cannot unpack $CACHE_TGZ"
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
python -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())"
# a study condition's finished run, unpacked from the kept study under /tmp/precision (not runs/: a
# runs/gpu-study-full of a few conditions would stop `study` mode from unpacking the whole study on a warm machine)
# warp-lang from the parts warp-stage kept and .warp-b/ (docs/gpu.md, "MuJoCo Warp there"), once a machine
warp_setup() {
  if [ ! -d /tmp/warp-site/warp ]; then
    cp .warp-b/* /tmp/warp-parts/ 2>/dev/null
    cat /tmp/warp-parts/part* > /tmp/warp.tar.xz && sha256sum /tmp/warp.tar.xz
    mkdir -p /tmp/warp-site && tar xJf /tmp/warp.tar.xz -C /tmp/warp-site || { echo "no warp-lang here"; return 1; }
  fi
  export PYTHONPATH=$PWD:/tmp/warp-site
  # JAX takes 75% of the card by default; MuJoCo Warp allocates beside it
  export XLA_PYTHON_CLIENT_MEM_FRACTION=0.6
  python -c "import warp; warp.init(); from mujoco.mjx import warp as w; print('mujoco_warp', w.mujoco_warp is not None)"
}
# NAME LIMIT ARGS...: protocol.py with the paper's shapes for 10 + 10 generations in chunks of 5 (a compiled and
# a steady chunk a task), stopped after LIMIT s: OUT/NAME.json and OUT/NAME_metrics.jsonl
paper_shaped() {
  local name=$1 limit=$2 rc; shift 2
  timeout -s INT -k 20 "$limit" python benchmarks/protocol.py --out "/tmp/$name" --json "$out/$name.json" \
    --generations 10 --target-generations 10 --block 5 --backend mjx "$@"
  rc=$?
  cp "/tmp/$name/metrics.jsonl" "$out/${name}_metrics.jsonl" 2>/dev/null
  return $rc
}
# From .cond/COND.tgz where a call carries one (docs/gpu.md: a call that carries warp-lang's part has no room
# for docs/data/), else from the kept study in docs/data/.
unpack_condition() {
  mkdir -p /tmp/precision
  [ -d "/tmp/precision/gpu-study-full/$1" ] && return 0
  if [ -f ".cond/$1.tgz" ]; then
    tar xzf ".cond/$1.tgz" -C /tmp/precision
  else
    tar xzf docs/data/gpu-study-full-run.tgz -C /tmp/precision --exclude='*/checkpoints/*' "gpu-study-full/$1"
  fi
}
# COND's validated gaits on MJX with PHYSICS (JSON), from its native fall_rate64.json's starts:
# OUT/fall_rate64_COND_mjx_NAME.{json,log}
mjx_fall_rate() {
  local c=$1 name=$2 physics=$3 t=$SECONDS
  python benchmarks/fall_rate.py "/tmp/precision/gpu-study-full/$c" --backend mjx --starts 64 --terrains 2 \
    --physics "$physics" --json "$out/fall_rate64_${c}_mjx_$name.json" > "$out/fall_rate64_${c}_mjx_$name.log" 2>&1
  echo "$c $name: exit $? $((SECONDS - t)) s"; tail -4 "$out/fall_rate64_${c}_mjx_$name.log"
}
case $mode in
bench)
  python benchmarks/rollout.py --batches 16384 32768 --native-batches 1024 --terrains flat --repeats 3 --json "$out/new_flat.json"
  python benchmarks/rollout.py --batches 4096 16384 --native-batches 1024 --terrains rough --repeats 3 --json "$out/new_rough.json"
  (cd .baseline && PYTHONPATH=$PWD python benchmarks/rollout.py --batches 16384 --native-batches --terrains flat --repeats 3 --json "$out/v01_flat.json")
  (cd .baseline && PYTHONPATH=$PWD python benchmarks/rollout.py --batches 4096 --native-batches --terrains rough --repeats 3 --json "$out/v01_rough.json")
  python benchmarks/rollout.py --batches 4096 --native-batches --terrains rough --collision all --repeats 3 --json "$out/new_rough_all.json"
  python benchmarks/rollout.py --batches 4096 --native-batches --terrains rough --repeats 3 --profile \
    --set control.solver_iterations=1 control.ls_iterations=4 "robot.contact_solref=[0.01,1]" --json "$out/new_rough_v01physics.json"
  ;;
paper)
  # WARP=1: warp-lang as `warp` brings it (warp-stage first), for ARGS with --control.mjx_impl warp
  if [ "${WARP:-0}" = 1 ]; then warp_setup || exit 1; fi
  # copy the metrics rows out as they come, so a machine taken back mid-run still returns them
  (while sleep 10; do cp /tmp/paper/metrics.jsonl "$out/paper_metrics.jsonl" 2>/dev/null; done) &
  copier=$!
  trap 'kill $copier $sampler 2>/dev/null; pack_out' EXIT  # the copy loop must not keep the command alive after the run
  python benchmarks/protocol.py --out /tmp/paper --json "$out/paper.json" --repeat "${REPEAT:-0}" "${@:3}"
  kill $copier 2>/dev/null
  cp /tmp/paper/results.json "$out/paper_results.json"; cp /tmp/paper/metrics.jsonl "$out/paper_metrics.jsonl"
  # KEEP_RUN=1: the run folder too, less its checkpoints (for post-hoc looks: benchmarks/fidelity.py,
  # experiments/video.py), as OUT/paper_run.tgz
  if [ "${KEEP_RUN:-0}" = 1 ]; then tar czf "$out/paper_run.tgz" -C /tmp --exclude=checkpoints paper && ls -l "$out/paper_run.tgz"; fi
  ;;
study)
  run=${3:-$out/study-run}
  # STUDY_TGZ=FILE: a fresh machine unpacks RUN from FILE (a tracked copy, e.g. docs/data/gpu-study-full-run.tgz,
  # so that the call need not carry it); a RUN already there (a warm machine keeps it) is newer and is used.
  if [ -n "${STUDY_TGZ:-}" ]; then
    if [ -e "$run" ]; then
      echo "$run exists: continuing it, not unpacking $STUDY_TGZ"
    else
      mkdir -p "$(dirname "$run")" && tar xzf "$STUDY_TGZ" -C "$(dirname "$run")" || { echo "cannot unpack $STUDY_TGZ"; exit 2; }
      [ -d "$run" ] || { echo "$STUDY_TGZ holds no $(basename "$run")/ folder"; exit 2; }
      echo "unpacked $run from $STUDY_TGZ"
    fi
  fi
  # on MuJoCo Warp (ARGS holding --control.mjx_impl warp, or WARP=1: the preset's control.mjx_impl "auto"
  # then picks Warp): warp-lang as `warp` brings it (warp-stage first)
  if [ "${WARP:-0}" = 1 ] || [[ " ${*:4} " == *" --control.mjx_impl warp "* || " ${*:4} " == *" --control.mjx_impl=warp "* ]]; then
    warp_setup || exit 1
  fi
  # PARTIAL_EVERY (header): a call cut short still returns the last copy
  (while sleep "${PARTIAL_EVERY:-40}"; do
    [ -d "$run" ] && tar czf "$out/partial.tmp" -C "$(dirname "$run")" "$(basename "$run")" 2>/dev/null \
      && mv "$out/partial.tmp" "$out/study-run-partial.tgz"
  done) &
  copier=$!
  trap 'kill $copier $sampler 2>/dev/null; pack_out' EXIT
  timeout -s INT -k 100 "${STOP_AFTER:-100000}" \
    python experiments/study.py --preset study --experiment.video false --out "$run" --no-progress "${@:4}"
  echo "study exit $?"
  kill $copier 2>/dev/null; wait $copier 2>/dev/null; rm -f "$out/partial.tmp" "$out/study-run-partial.tgz"
  # the persistent compilation cache, for the next call's CACHE_TGZ
  [ -d "$MJX_HEXAPOD_CACHE" ] && tar czf "$out/jax-cache.tgz" -C "$MJX_HEXAPOD_CACHE" . && ls -l "$out/jax-cache.tgz"
  # the whole folder back as one file: extracted here, it is carried to a fresh machine to continue the study
  tar czf "$out/study-run.tgz" -C "$(dirname "$run")" "$(basename "$run")" && ls -l "$out/study-run.tgz"
  ;;
physics)
  # old: 2 and 6 iterations, 3.0 N m (the defaults until 2026-12-22); ls8: the defaults with 8 line-search
  # iterations (as until 2026-12-24); new: the defaults
  phys=${3:?physics: old, ls8 or new}
  case $phys in
    old) fields=(control.solver_iterations=2 control.ls_iterations=6 robot.max_torque=3.0) ;;
    ls8) fields=(control.ls_iterations=8) ;;
    new) fields=() ;;
    warp) fields=('control.mjx_impl="warp"'); warp_setup || exit 1 ;;
    *) echo "physics must be old, ls8, new or warp, not '$phys'"; exit 2 ;;
  esac
  # the same fields for rollout.py (--set FIELD=VALUE, JSON values) and for protocol.py (--FIELD VALUE)
  rset=(); pset=()
  [ ${#fields[@]} -gt 0 ] && rset=(--set "${fields[@]}")
  for f in "${fields[@]}"; do v=${f#*=}; v=${v#\"}; pset+=("--${f%%=*}" "${v%\"}"); done
  # the speed issue's rollout figures: flat at batch 16,384, rough at 4,096
  python benchmarks/rollout.py --batches 16384 --native-batches --terrains flat --repeats 3 "${rset[@]}" \
    --json "$out/rollout_flat_$phys.json"
  python benchmarks/rollout.py --batches 4096 --native-batches --terrains rough --repeats 3 "${rset[@]}" \
    --json "$out/rollout_rough_$phys.json"
  paper_shaped "paper_$phys" 100000 "${pset[@]}" "${@:4}"
  ;;
precision)
  # the fidelity issue's matrix-product precision: the final gaits of two study conditions (their physics:
  # `default`, and `iter4_torque1.0` = the defaults) simulated on MJX with JAX's default precision (TF32
  # tensor cores on this card) and with full float32, from the starts their native fall_rate64.json used
  # (docs/data/gpu-study-full/COND/); then the rollout speed at both
  # (unpacked under /tmp by unpack_condition, above)
  for c in default iter4_torque1.0; do
    unpack_condition "$c" || exit 1
    for p in default float32; do
      mjx_fall_rate "$c" "$p" "{\"control.matmul_precision\": \"$p\"}"
    done
  done
  for p in default float32; do
    python benchmarks/rollout.py --batches 16384 --native-batches --terrains flat --repeats 3 \
      --set "control.matmul_precision=\"$p\"" --json "$out/rollout_flat_$p.json"
    python benchmarks/rollout.py --batches 4096 --native-batches --terrains rough --repeats 3 \
      --set "control.matmul_precision=\"$p\"" --json "$out/rollout_rough_$p.json"
  done
  ;;
xla-flags)
  # the speed issue's launch latency: MJX rollouts at the strict protocol's batches (480: a target generation
  # at K = 1, 2,400: a source one) and at 16,384, flat and rough, in a fresh process per XLA_FLAGS variant:
  # XLA's defaults; with while loops and conditionals in command buffers too (CUDA graphs with conditional
  # nodes: a loop runs on the device without the host deciding each iteration; the default set is FUSION,
  # CUBLAS, CUBLASLT, CUSTOM_CALL, CUDNN, DYNAMIC_SLICE_FUSION); and the Triton GEMM emitter for every
  # product (MJX's docs). rollout.py's fitness_sha and fitness_mean say what a variant computed; on an H100 the
  # same variant gave other digests from one process to the next (2026-12-23), so compare means and failures.
  # And a physics setting beside them (NAME|XLA_FLAGS|rollout.py --set): under vmap MJX's line search (a
  # scan of lax.cond, made a select) computes all ls_iterations; 4 instead of the defaults' 8 left 319 of
  # 320 MJX rollouts bit for bit the same on the CPU (docs/performance.md, target 2).
  cmd=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,DYNAMIC_SLICE_FUSION
  # Also known, run when VARIANTS names them: the defaults in a second process (xla_default_again), and XLA's
  # deterministic ops (no atomics in reductions) twice, to see whether they make a process's numbers repeat
  # in the next and what they cost.
  variants=("xla_default||" "xla_while|--xla_gpu_enable_command_buffer=$cmd,WHILE,CONDITIONAL|"
            "xla_triton|--xla_gpu_triton_gemm_any=true|" "ls4||control.ls_iterations=4"
            "xla_default_again||" "xla_determ|--xla_gpu_deterministic_ops=true|"
            "xla_determ_again|--xla_gpu_deterministic_ops=true|")
  # VARIANTS="NAME ...": those variants, in that order (default: the first four)
  # TERRAINS="flat" (or "rough"): one terrain a call; both together compile 24 programs, more than 10 minutes
  chosen=(${VARIANTS:-xla_default xla_while xla_triton ls4})
  for name in "${chosen[@]}"; do
    v=""; for w in "${variants[@]}"; do [ "${w%%|*}" = "$name" ] && v=$w; done
    [ -n "$v" ] || { echo "xla-flags: no variant $name (known: ${variants[*]%%|*})"; exit 2; }
    IFS='|' read -r name flags sets <<< "$v"
    for t in ${TERRAINS:-flat rough}; do
      # an XLA_FLAGS of blanks makes XLA abort (it reads it as a file name): set it only when there are flags
      xf=$(echo ${XLA_FLAGS:-} $flags); xenv=(-u XLA_FLAGS); [ -n "$xf" ] && xenv=("XLA_FLAGS=$xf")
      env "${xenv[@]}" python benchmarks/rollout.py --batches 480 2400 16384 --native-batches \
        --terrains $t --repeats 3 ${sets:+--set $sets} --json "$out/${name}_$t.json" 2>&1 | grep -v "^Failed to import"
    done
  done
  ;;
protocol)
  # the speed issue's targets 1 and 2 per implementation (IMPL jax or warp; warp needs warp-stage first): the
  # paper's shapes at the defaults, K = 10 for 10 + 10 generations in chunks of 5 (as `physics`), then the strict
  # protocol's K = 1 for 10 + 10 generations in chunks of 5 (fidelity and unseen terrains off); each under a
  # timeout so that the second still runs: OUT/protocol_IMPL_k{10,1}.json and their metrics rows
  impl=${3:?protocol: jax or warp}
  case $impl in
    jax) ;;
    warp) warp_setup || exit 1 ;;
    *) echo "protocol must be jax or warp, not '$impl'"; exit 2 ;;
  esac
  for k in ${KS:-10 1}; do
    t=$SECONDS
    case $k in
      10) limit=${K10_LIMIT:-330}; shape=() ;;
      1) limit=${K1_LIMIT:-230}; shape=(--families 1 --experiment.fidelity false --experiment.generalisation_terrains 0) ;;
      *) echo "KS holds 10 and 1, not '$k'"; exit 2 ;;
    esac
    paper_shaped "protocol_${impl}_k$k" "$limit" "${shape[@]}" --control.mjx_impl "$impl" "${@:4}" \
      > "$out/protocol_${impl}_k$k.log" 2>&1
    echo "K = $k, $impl: exit $? $((SECONDS - t)) s"; tail -5 "$out/protocol_${impl}_k$k.log"
  done
  ;;
native)
  # target 4 (header): equal settings and evaluations on both backends, for each K in KS ("10", the default, or
  # "1": the strict protocol's shape, --families 1, as `protocol`); the native run stops after a chunk
  # (protocol.py --stop-after) so that its JSON keeps the generations it finished. IMPL (jax, the default, or
  # warp: warp-stage first, .warp-b/) is the MJX side's implementation; MJX=0 runs the native side alone (when
  # `protocol` timed the MJX side on the same warm machine). Files: OUT/protocol_{IMPL,native}_kK.*
  off=(--experiment.fidelity false --experiment.generalisation_terrains 0)
  impl=${IMPL:-jax}
  case $impl in jax) ;; warp) warp_setup || exit 1 ;; *) echo "IMPL must be jax or warp, not '$impl'"; exit 2 ;; esac
  for k in ${KS:-10}; do
    case $k in
      10) shape=(); stop=${NATIVE_STOP:-180}; limit=${K10_LIMIT:-300} ;;
      1) shape=(--families 1); stop=${NATIVE_STOP_K1:-${NATIVE_STOP:-180}}; limit=${K1_LIMIT:-230} ;;
      *) echo "KS holds 10 and 1, not '$k'"; exit 2 ;;
    esac
    if [ "${MJX:-1}" = 1 ]; then
      t=$SECONDS
      paper_shaped "protocol_${impl}_k$k" "$limit" "${off[@]}" "${shape[@]}" --control.mjx_impl "$impl" \
        "${@:3}" > "$out/protocol_${impl}_k$k.log" 2>&1
      echo "MJX ($impl), K = $k: exit $? $((SECONDS - t)) s"; tail -3 "$out/protocol_${impl}_k$k.log"
    fi
    t=$SECONDS
    # a chunk is one native generation (78 s at K = 10 on an H100 host); the timeout only guards against a hang
    paper_shaped "protocol_native_k$k" $(( stop + 100 )) "${off[@]}" "${shape[@]}" --block 1 --backend native \
      --stop-after "$stop" "${@:3}" > "$out/protocol_native_k$k.log" 2>&1
    echo "native, K = $k: exit $? $((SECONDS - t)) s"; tail -3 "$out/protocol_native_k$k.log"
  done
  # ROLLOUTS=1: then the rollout rows (78 s on an H100; the two runs take about 500 s)
  if [ "${ROLLOUTS:-0}" = 1 ]; then
    timeout -k 5 200 python benchmarks/rollout.py --batches 4096 --native-batches 1024 --terrains flat rough \
      --repeats 3 --json "$out/rollout_native.json" > "$out/rollout_native.log" 2>&1
    echo "rollout: exit $?"; grep "^| " "$out/rollout_native.log"
  fi
  ;;
warp-compile)
  # the speed issue's targets 1 and 5 on MuJoCo Warp: what a paper-shaped run (2 + 2 generations, no fidelity
  # check, no unseen terrains) pays for compilation (compile_time.py: JAX's timers and Warp's module loads),
  # REPS of: "preload" (a fresh process, Warp's kernel cache and JAX's compilation cache empty, the step's Warp
  # modules compiled at once: rollout.preload_warp, the default), "repeat" (the same again with both caches
  # as "preload" left them; repeat1, repeat2 ...: more looks), "repeat_prefetch" (as "repeat" with the prefetch
  # threads on, MJX_HEXAPOD_PREFETCH=1; repeat_prefetch1 ...), "preload_prefetch" (as "preload", fresh caches
  # of its own, threads on), "serial" (fresh caches, MJX_HEXAPOD_WARP_PRELOAD=0: each module compiled when
  # first used, as before), "noautotune" (as "preload", fresh caches of its own, with XLA's GPU autotuning off:
  # --xla_gpu_autotune_level=0; a cold paper-shaped run on Warp on an H200 wrote 680 per-fusion autotuning results,
  # and XLA's compilation took 89.6 s of it; not yet measured). Each under WC_LIMIT (280) s; OUT/warp_compile_REP.{json,log,_results.json}, and
  # Warp's kernel cache as "preload" left it (OUT/warp-kernel-cache.tar.xz). Needs warp-stage first.
  # Files a run leaves outside its caches show what else a later process reuses (NVRTC's bundled headers under
  # /tmp: with them a later process on an H200 loaded the 43 Warp modules in 22.8 s, from its own empty Warp
  # cache, where a machine's first took 124.6 s): listed by folder after each run; COLD=1: deleted before each
  # run but "repeat", so that each starts as cold as the first
  warp_setup || exit 1
  touch /tmp/warp-compile-start
  new_files() {  # outside the runs' own folders and caches (a repeat's warm caches are never deleted)
    find / \( -path /proc -o -path /sys -o -path /dev -o -path /run -o -path "$out" -o -path '/tmp/wcomp-*' \
      -o -path '/tmp/wc-*' -o -path '/tmp/jc-*' -o -path /tmp/warp-site -o -path /tmp/warp-parts \) -prune \
      -o -type f -newer /tmp/warp-compile-start -print 2>/dev/null
  }
  for rep in ${REPS:-preload repeat serial}; do
    xla=${XLA_FLAGS:-}
    fetch=0  # the prefetch threads, off or on in every run (MJX_HEXAPOD_PREFETCH=0 or 1): unset they are on, on a GPU
    case $rep in
      preload|repeat|repeat[0-9]) pre=1; cache=preload ;;
      repeat_prefetch|repeat_prefetch[0-9]) pre=1; cache=preload; fetch=1 ;;
      preload_prefetch) pre=1; cache=preload_prefetch; fetch=1 ;;
      serial) pre=0; cache=serial ;;
      noautotune) pre=1; cache=noautotune; xla="$xla --xla_gpu_autotune_level=0" ;;
      *) echo "REPS holds preload, repeat, repeat_prefetch, preload_prefetch, serial and noautotune, not '$rep'"; exit 2 ;;
    esac
    if [[ "$rep" != repeat* ]]; then
      rm -rf "/tmp/wc-$cache" "/tmp/jc-$cache"
      if [ "${COLD:-0}" = 1 ]; then
        mapfile -t stale < <(new_files)
        echo "deleting ${#stale[@]} files written since the first run began"; rm -f "${stale[@]}"
      fi
    fi
    t=$SECONDS
    XLA_FLAGS=$xla WARP_CACHE_PATH=/tmp/wc-$cache MJX_HEXAPOD_CACHE=/tmp/jc-$cache MJX_HEXAPOD_WARP_PRELOAD=$pre \
      MJX_HEXAPOD_PREFETCH=$fetch \
      timeout -k 10 "${WC_LIMIT:-280}" python benchmarks/compile_time.py --json "$out/warp_compile_$rep.json" -- \
      --preset paper --generations 2 --target-generations 2 --block 2 --backend mjx --control.mjx_impl warp \
      --experiment.video false --experiment.fidelity false --experiment.generalisation_terrains 0 --no-progress \
      --out "/tmp/wcomp-$rep" "${@:3}" > "$out/warp_compile_$rep.log" 2>&1
    echo "$rep: exit $? $((SECONDS - t)) s"; grep -v "^Module" "$out/warp_compile_$rep.log" | tail -14
    cp "/tmp/wcomp-$rep/results.json" "$out/warp_compile_${rep}_results.json" 2>/dev/null
    echo "files written since the first run began, by folder:"; new_files | sed 's|/[^/]*$||' | sort | uniq -c | sort -rn | head -12
  done
  [ -d /tmp/wc-preload ] && du -sh /tmp/wc-preload && tar cJf "$out/warp-kernel-cache.tar.xz" -C /tmp wc-preload
  ;;
warp-graph)
  # K = 1 is bound by about 900 sequential steps a generation (0.58-0.69 ms a step on Warp, one H200): each
  # step is one call of MJX's Warp binding, which in its default mode ("warp") replays a CUDA graph it captured
  # for the step's buffer addresses (up to 32 a callable; a new address set means a new capture), "warp_staged"
  # and "warp_staged_ex" one graph on staging buffers (copies in and out), "jax" launches the kernels on XLA's
  # stream (jax_cmdbuf: with XLA's command buffers over custom calls, loops and conditionals, which may put the
  # rollout's scan in one graph), "none" plain launches. rollout.py says how many graphs each captured in its
  # first and its timed calls; the fitness digest and mean say whether a mode changed the numbers.
  warp_setup || exit 1
  cmd=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,DYNAMIC_SLICE_FUSION,WHILE,CONDITIONAL
  for g in ${GRAPHS:-warp warp_staged warp_staged_ex none}; do
    mode=${g%_cmdbuf}; xenv=(-u XLA_FLAGS)  # an XLA_FLAGS of blanks makes XLA abort (xla-flags above)
    [ "$g" = jax_cmdbuf ] && xenv=("XLA_FLAGS=--xla_gpu_enable_command_buffer=$cmd")
    for spec in "flat 2400" "rough 480 4096"; do
      set -- $spec
      t=$SECONDS
      env "${xenv[@]}" MJX_HEXAPOD_WARP_GRAPH="$mode" timeout -k 5 "${GRAPH_LIMIT:-150}" python benchmarks/rollout.py \
        --batches "${@:2}" --native-batches --terrains "$1" --repeats 3 --set 'control.mjx_impl="warp"' \
        --json "$out/graph_${g}_$1.json" > "$out/graph_${g}_$1.log" 2>&1
      echo "$g $1: exit $? $((SECONDS - t)) s"; grep -A1 "^| mjx" "$out/graph_${g}_$1.log"
    done
  done
  ;;
warp-stage)
  mkdir -p /tmp/warp-parts && cp .warp-a/* /tmp/warp-parts/ && ls -l /tmp/warp-parts
  ;;
warp)
  conds=("${@:3}"); [ ${#conds[@]} -eq 0 ] && conds=(iter4_torque1.0)
  warp_setup || exit 1
  # Warp first in each pair (a failure shows at once), the JAX baseline after it in the same command;
  # WARP_ALL=1: also every block a collider may touch, no window (terrain.mjx_collision all)
  specs=("rough 4096 window rough" "flat 16384 window flat")
  # WARP_ROLLOUTS=0: no rollout rows, only the fall rates (target 3 was measured on an H100 and an H200)
  [ "${WARP_ROLLOUTS:-1}" = 0 ] && specs=()
  [ "${WARP_ALL:-0}" = 1 ] && specs+=("rough 4096 all rough_all")
  # WARP_ITER8=1: rough again at 8 Newton iterations, where Warp follows native MuJoCo (benchmarks/warp_agreement.py)
  [ "${WARP_ITER8:-0}" = 1 ] && specs+=("rough 4096 window rough_iter8 control.solver_iterations=8")
  for spec in "${specs[@]}"; do
    set -- $spec  # terrain, batch, collision, file name, further --set fields
    for impl in warp jax; do
      t=$SECONDS
      timeout -k 5 240 python benchmarks/rollout.py --batches "$2" --native-batches --terrains "$1" --collision "$3" \
        --repeats 3 --set "control.mjx_impl=\"$impl\"" "${@:5}" --json "$out/rollout_$4_$impl.json" > "$out/rollout_$4_$impl.log" 2>&1
      echo "$4 $2 $impl: exit $? $((SECONDS - t)) s"; grep "^| mjx" "$out/rollout_$4_$impl.log"
    done
  done
  for c in "${conds[@]}"; do
    [ "$SECONDS" -gt "${FALL_RATE_BEFORE:-330}" ] && { echo "no time left for $c's fall rate"; break; }
    unpack_condition "$c" || exit 1
    mjx_fall_rate "$c" warp '{"control.mjx_impl": "warp"}'
  done
  ;;
line-search)
  # the fidelity issue's line-search cap on the GPU's MJX (docs/design.md, "Four line-search iterations"): the
  # validated final gaits of iter4_torque1.0 and samples2 (the defaults' physics) on MJX at their 8 line-search
  # iterations and at 4, from the starts of their native fall_rate64.json (samples2 scored with E = 4 as there);
  # compare: python benchmarks/fall_rate.py docs/data/gpu-study-full/COND/fall_rate64.json OUT/fall_rate64_COND_mjx_ls{8,4}.json
  for c in iter4_torque1.0 samples2; do
    unpack_condition "$c" || exit 1
    extra=""; [ "$c" = samples2 ] && extra=", \"fitness.samples\": 4"
    for ls in 8 4; do
      mjx_fall_rate "$c" "ls$ls" "{\"control.ls_iterations\": $ls$extra}"
    done
  done
  ;;
fidelity-ab)
  python experiments/transfer.py --preset paper --generations 1 --target-generations 1 --block 1 --backend mjx \
    --experiment.video false --no-progress --out /tmp/fab > "$out/fab_run.log" 2>&1
  echo "run exit $?"; cp /tmp/fab/results.json "$out/fab_results.json"
  for v in old new; do
    d=$PWD; [ $v = old ] && d=$PWD/.baseline-eval
    t=$SECONDS
    (cd "$d" && MJX_HEXAPOD_CACHE= PYTHONPATH=$d python benchmarks/fidelity.py /tmp/fab --json "$out/fab_$v.json" \
      > "$out/fab_$v.log" 2>&1)
    echo "$v fidelity exit $? $((SECONDS - t)) s"
  done
  ;;
report-ab)
  tgz=${3:?report-ab: the tgz of a study folder}; cond=${4:?report-ab: a finished condition of it}
  mkdir -p /tmp/rab && tar xzf "$tgz" -C /tmp/rab || exit 1
  src=$(dirname "$(ls -d /tmp/rab/*/"$cond"/results.json)")
  for v in ${ORDER:-old new}; do  # ORDER="new old": the other order, for a second look
    d=$PWD; [ $v = old ] && d=$PWD/.baseline-eval
    rm -rf "/tmp/rab-$v" && cp -r "$src" "/tmp/rab-$v" && rm "/tmp/rab-$v/results.json"
    t=$SECONDS
    (cd "$d" && MJX_HEXAPOD_CACHE=/tmp/rab-cache-$v PYTHONPATH=$d python experiments/transfer.py \
      --resume "/tmp/rab-$v" --no-progress > "$out/report_$v.log" 2>&1)
    echo "$v resume exit $? $((SECONDS - t)) s"
    python - "/tmp/rab-$v/results.json" "$out/report_$v.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
t = dict(r["timings"], generalisation=r["generalisation"])
u = t.get("fidelity_unseen_terrains_s")  # absent where the run had no fidelity check
t["unseen_terrains_and_report_s"] = None if u is None else round(u + t["report_s"], 3)
json.dump(t, open(sys.argv[2], "w"), indent=1)
print(sys.argv[2], {k: v for k, v in t.items() if k != "generalisation"}, flush=True)
PY
  done
  ;;
compile)
  # target 5: what a repeated run pays for compilation (benchmarks/compile_time.py), the traces kept between
  # processes off (MJX_HEXAPOD_EXPORT=0) and on; paper shapes, 2 + 2 generations, no report simulations.
  # One fresh cache folder: each mode runs once to fill it, then once more (the repeated run).
  # EXPORTS="1": only the mode that keeps the traces (the one target 5 is measured on)
  # With traces kept, two more runs with the prefetch threads on (Experiment.prefetch, MJX_HEXAPOD_PREFETCH=1): a
  # repeat, and a first run into a fresh cache folder of its own; the stages' times in each run's results.json
  # (kept as *_results.json) show what the run waited for.
  # REPS="first_prefetch first repeat_prefetch repeat" (EXPORTS=1): the same runs in another order, for a
  # second look (each repeat must come after the first run of its cache folder)
  for ex in ${EXPORTS:-0 1}; do
    reps="first repeat"; [ "$ex" = 1 ] && reps=${REPS:-first repeat repeat_prefetch first_prefetch}
    for rep in $reps; do
      pf=0; [ "${rep#*_}" = prefetch ] && pf=1
      cache=/tmp/jax-cache-compile; [ "$rep" = first_prefetch ] && cache=/tmp/jax-cache-compile-prefetch
      MJX_HEXAPOD_CACHE=$cache MJX_HEXAPOD_EXPORT=$ex MJX_HEXAPOD_PREFETCH=$pf python benchmarks/compile_time.py \
        --json "$out/compile_export${ex}_$rep.json" -- \
        --preset paper --generations 2 --target-generations 2 --block 2 --backend mjx --experiment.video false \
        --experiment.fidelity false --experiment.generalisation_terrains 0 --no-progress \
        --out "/tmp/compile-$ex-$rep" "${@:3}" 2>&1 | tail -7
      cp "/tmp/compile-$ex-$rep/results.json" "$out/compile_export${ex}_${rep}_results.json" 2>/dev/null
    done
  done
  # the cache reads' file read and decompression, for the largest entries (the rest of a read_s is deserializing)
  python benchmarks/cache_read.py /tmp/jax-cache-compile --json "$out/cache_read.json"
  ;;
baselines)
  timeout -k 10 "${STOP_AFTER:-100000}" \
    python experiments/baselines.py --preset study --backend mjx --out "$out/baselines" "${@:3}"
  echo "baselines exit $?"
  ;;
esac
