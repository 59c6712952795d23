# The README's quick run at the defaults on this 2-core CPU (native), on the run's terrain (0) and on terrain 1,
# one core each, then the fidelity check of its final gaits again with 1 and 8 starts a gait (two keys).
# t0 / t1: before experiment.fidelity_copies existed (its check: one start a gait); n0 / n1: the same runs at
# the new default (8), whose evolution is the same (the check comes after the last generation).
set -x
taskset -c 0 python experiments/transfer.py --preset quick --out /tmp/q48/t0 --no-progress > /tmp/q48/t0.log 2>&1 &
taskset -c 1 python experiments/transfer.py --preset quick --experiment.terrain_seed 1 --out /tmp/q48/t1 --no-progress > /tmp/q48/t1.log 2>&1
wait
for t in t0 t1; do
  python benchmarks/fidelity.py /tmp/q48/$t --groups final --copies 1 --json /tmp/q48/${t}_c1.json > /tmp/q48/${t}_c1.log 2>&1
  python benchmarks/fidelity.py /tmp/q48/$t --groups final --copies 8 --json /tmp/q48/${t}_c8.json > /tmp/q48/${t}_c8.log 2>&1
  python benchmarks/fidelity.py /tmp/q48/$t --groups final --copies 8 --seed 2025 --json /tmp/q48/${t}_c8b.json > /tmp/q48/${t}_c8b.log 2>&1
done
taskset -c 0 python experiments/transfer.py --preset quick --out /tmp/q48/n0 --no-progress > /tmp/q48/n0.log 2>&1 &
taskset -c 1 python experiments/transfer.py --preset quick --experiment.terrain_seed 1 --out /tmp/q48/n1 --no-progress > /tmp/q48/n1.log 2>&1
wait
# The paper-sized study's final gaits (paper/): a copy of docs/data/gpu-study-h100/default whose config.json
# says "mjx_impl": "jax" (MJX, the other backend here, by the JAX implementation on this CPU), one core each
mkdir -p /tmp/posthoc8 && cp -r docs/data/gpu-study-h100/default /tmp/posthoc8/default && rm /tmp/posthoc8/default/second_look_*.json
sed -i 's/"mjx_impl": "warp"/"mjx_impl": "jax"/' /tmp/posthoc8/default/config.json
MJX_HEXAPOD_PIN_XLA=0 taskset -c 0 python benchmarks/fidelity.py /tmp/posthoc8/default --backend native --groups final \
  --starts 4 --copies 8 --json docs/data/cpu-fidelity-copies/paper/c8_2024.json &
MJX_HEXAPOD_PIN_XLA=0 taskset -c 1 python benchmarks/fidelity.py /tmp/posthoc8/default --backend native --groups final \
  --starts 4 --copies 8 --seed 2025 --json docs/data/cpu-fidelity-copies/paper/c8_2025.json
wait
# The older 20-seed study at the defaults of 2026-12-22 (paper-iter4/: gpu-study-full/iter4_torque1.0, MJX by the JAX
# implementation on one H100, 8 line-search iterations): its config.json already names the JAX implementation
mkdir -p /tmp/posthoc8b && cp -r docs/data/gpu-study-full/iter4_torque1.0 /tmp/posthoc8b/ && rm /tmp/posthoc8b/iter4_torque1.0/second_look_*.json
MJX_HEXAPOD_PIN_XLA=0 taskset -c 0 python benchmarks/fidelity.py /tmp/posthoc8b/iter4_torque1.0 --backend native --groups final \
  --starts 4 --copies 8 --seed 2024 --json docs/data/cpu-fidelity-copies/paper-iter4/c8_2024.json &
MJX_HEXAPOD_PIN_XLA=0 taskset -c 1 python benchmarks/fidelity.py /tmp/posthoc8b/iter4_torque1.0 --backend native --groups final \
  --starts 4 --copies 8 --seed 2025 --json docs/data/cpu-fidelity-copies/paper-iter4/c8_2025.json
wait
# The fresh paper-sized runs at the 8-start default (docs/data/warp/CARD-whole-runs/defaults/run: 5 seeds, MuJoCo Warp,
# 2026-12-25): a copy whose config.json names the JAX implementation, the two keys' looks one core each, then its
# fall rates, the transfer's keep and every best gait's video. fresh_run_looks CARD TAG (TAG names the /tmp folders)
fresh_run_looks() {
  local card=$1 tag=$2 D=docs/data/warp/$1-whole-runs/defaults
  mkdir -p /tmp/posthoc$tag && rm -rf /tmp/posthoc$tag/run && cp -r $D/run /tmp/posthoc$tag/run
  sed -i 's/"mjx_impl": "warp"/"mjx_impl": "jax"/' /tmp/posthoc$tag/run/config.json
  MJX_HEXAPOD_PIN_XLA=0 taskset -c 0 python benchmarks/fidelity.py /tmp/posthoc$tag/run --backend native --groups final \
    --starts 4 --copies 8 --seed 2024 --json $D/c8_2024.json > $D/c8_2024.log 2>&1 &
  MJX_HEXAPOD_PIN_XLA=0 taskset -c 1 python benchmarks/fidelity.py /tmp/posthoc$tag/run --backend native --groups final \
    --starts 4 --copies 8 --seed 2025 --json $D/c8_2025.json > $D/c8_2025.log 2>&1
  wait
  MJX_HEXAPOD_PIN_XLA=0 python benchmarks/fall_rate.py /tmp/posthoc$tag/run --starts 64 --terrains 2 --json $D/fall_rate64.json \
    > $D/fall_rate64.log 2>&1
  MJX_HEXAPOD_PIN_XLA=0 python benchmarks/transfer_keep.py /tmp/posthoc$tag/run > $D/transfer_keep.log 2>&1
  MJX_HEXAPOD_PIN_XLA=0 python experiments/video.py /tmp/posthoc$tag/run --every --out /tmp/vid$tag-every > $D/videos_every.log 2>&1
  cp /tmp/vid$tag-every/videos.json $D/videos_every.json
}
fresh_run_looks h200 50  # one H200, fiftieth session
# Every best gait's video of the two quick runs at the 8-start default (/tmp/q48/n0, n1 above), and the two a run
# shows (the run's own videos: the same rollouts, bit for bit)
for r in n0 n1; do
  MJX_HEXAPOD_PIN_XLA=0 python experiments/video.py /tmp/q48/$r --out /tmp/q48/$r-best
  MJX_HEXAPOD_PIN_XLA=0 python experiments/video.py /tmp/q48/$r --every --out /tmp/q48/$r-every > docs/data/cpu-fidelity-copies/${r}_videos_every.log
  cp /tmp/q48/$r-every/videos.json docs/data/cpu-fidelity-copies/${r}_videos_every.json
  cp /tmp/q48/$r-best/videos.json docs/data/cpu-fidelity-copies/${r}_videos_best.json
done
fresh_run_looks h100 51  # one H100, fifty-first session
# Helpers for the sections below (fifty-second session on):
# jax_copy SRC DST: a copy of a run folder whose config.json names MJX's JAX implementation (the other backend on
# this CPU; a config that names it already is left as it is)
jax_copy() {
  mkdir -p "$(dirname "$2")" && rm -rf "$2" && cp -r "$1" "$2"
  sed -i 's/"mjx_impl": "warp"/"mjx_impl": "jax"/' "$2/config.json"
}
# fall_rates RUN OUT [ARGS...]: benchmarks/fall_rate.py RUN --starts 64 --terrains 2 ARGS under the default key and
# --key 7, into OUT.{json,log} and OUT_k7.{json,log}; CPU=N runs it on core N alone
fall_rates() {
  local run=$1 out=$2 k; shift 2
  for k in "" "--key 7"; do
    MJX_HEXAPOD_PIN_XLA=0 ${CPU:+taskset -c $CPU} python benchmarks/fall_rate.py "$run" --starts 64 --terrains 2 $k "$@" \
      --json "$out${k:+_k7}.json" > "$out${k:+_k7}.log" 2>&1
  done
}
# video_keep RUN D TAG: every best gait's video (natively; the MP4 files, under /tmp/vidTAG-every, are not kept) into
# D/videos_every.{json,log}, and the transfer's keep on flat ground into D/transfer_keep.log; CPU=N as for fall_rates
video_keep() {
  MJX_HEXAPOD_PIN_XLA=0 ${CPU:+taskset -c $CPU} python experiments/video.py "$1" --every --out /tmp/vid$3-every \
    > "$2/videos_every.log" 2>&1
  cp /tmp/vid$3-every/videos.json "$2/videos_every.json"
  MJX_HEXAPOD_PIN_XLA=0 ${CPU:+taskset -c $CPU} python benchmarks/transfer_keep.py "$1" > "$2/transfer_keep.log" 2>&1
}
# Both fresh runs' fall rates under a second key (fifty-second session), one core each
for c in "h100 0" "h200 1"; do
  set -- $c; D=docs/data/warp/$1-whole-runs/defaults
  jax_copy $D/run /tmp/posthoc52$1/run
  MJX_HEXAPOD_PIN_XLA=0 taskset -c $2 python benchmarks/fall_rate.py /tmp/posthoc52$1/run --starts 64 --terrains 2 --key 7 \
    --json $D/fall_rate64_k7.json > $D/fall_rate64_k7.log 2>&1 &
done
wait
# When the gaits fall, and a start ramp (fifty-second session; docs/data/cpu-start-ramp/, docs/design.md, "The falls
# come early in the walk, and a start ramp")
R=docs/data/cpu-start-ramp
jax_copy docs/data/gpu-study-h100/default /tmp/onset/h100study/default
MJX_HEXAPOD_PIN_XLA=0 python $R/onset.py /tmp/onset/h100study/default 64 $R/onset_h100study.json > $R/onset_h100study.log
for r in 0.4 0.8; do
  MJX_HEXAPOD_PIN_XLA=0 python $R/onset.py /tmp/onset/h100study/default 64 $R/onset_h100study_ramp$r.json \
    "{\"control.start_ramp\": $r}" > $R/onset_h100study_ramp$r.log
done
MJX_HEXAPOD_PIN_XLA=0 python $R/onset.py /tmp/posthoc52h100/run 64 $R/onset_h100run.json > $R/onset_h100run.log
MJX_HEXAPOD_PIN_XLA=0 python benchmarks/fall_rate.py /tmp/onset/h100study/default --starts 64 --terrains 2 \
  --physics '{"control.start_ramp": 0.8}' --json $R/fall_rate64_study_ramp0.8.json > $R/fall_rate64_study_ramp0.8.log
for c in h100 h200; do
  MJX_HEXAPOD_PIN_XLA=0 python benchmarks/fall_rate.py /tmp/posthoc52$c/run --starts 64 --terrains 2 \
    --physics '{"control.start_ramp": 0.8}' --json $R/fall_rate64_${c}_ramp0.8.json > $R/fall_rate64_${c}_ramp0.8.log
done
# the quick study searched with the ramp, and its fall rates
MJX_HEXAPOD_PIN_XLA=0 python experiments/study.py --preset quick --seeds 8 --conditions default --no-progress \
  --control.start_ramp 0.8 --out /tmp/q52/ramp0.8
fall_rates /tmp/q52/ramp0.8/default $R/quick-ramp0.8/fall_rate64
# the paper-sized run searched with the ramp (one H200, docs/data/warp/h200-start-ramp/README.md)
D=docs/data/warp/h200-start-ramp
jax_copy $D/run /tmp/posthoc52r/run
fall_rates /tmp/posthoc52r/run $D/fall_rate64
MJX_HEXAPOD_PIN_XLA=0 python $R/onset.py /tmp/posthoc52r/run 64 $R/onset_h200ramp_run.json > $R/onset_h200ramp_run.log
video_keep /tmp/posthoc52r/run $D 52r
# the same onset lists on the older 20-seed studies (their config.json already names the JAX implementation)
for c in iter4_torque1.0 default; do
  jax_copy docs/data/gpu-study-full/$c /tmp/onset/full/$c
  MJX_HEXAPOD_PIN_XLA=0 python $R/onset.py /tmp/onset/full/$c 64 $R/onset_full_$c.json > $R/onset_full_$c.log
done
# the quick study on terrain 1 without and with the ramp, side by side, and their fall rates
for r in today ramp0.8; do
  x=""; [ $r = ramp0.8 ] && x="--control.start_ramp 0.8"
  MJX_HEXAPOD_PIN_XLA=0 python experiments/study.py --preset quick --seeds 8 --conditions default --no-progress \
    --experiment.terrain_seed 1 $x --out /tmp/q52t1/$r
  fall_rates /tmp/q52t1/$r/default $R/quick-terrain1-$r/fall_rate64
done
# the study's gaits under a second key, without and with the ramp (review, fifty-second session)
MJX_HEXAPOD_PIN_XLA=0 python benchmarks/fall_rate.py /tmp/onset/h100study/default --starts 64 --terrains 2 --key 7 \
  --json $R/fall_rate64_study_k7.json > $R/fall_rate64_study_k7.log
MJX_HEXAPOD_PIN_XLA=0 python benchmarks/fall_rate.py /tmp/onset/h100study/default --starts 64 --terrains 2 --key 7 \
  --physics '{"control.start_ramp": 0.8}' --json $R/fall_rate64_study_ramp0.8_k7.json > $R/fall_rate64_study_ramp0.8_k7.log
# Three paper-sized runs on one H200 (fifty-third session; docs/data/warp/h200-three-runs/README.md): fall rates
# under two keys (the -10 run scored with failures at -2), paired against the same machine's defaults run, onsets,
# videos and the transfer's keep
D=docs/data/warp/h200-three-runs
for r in defaults ramp0.8 worst10; do
  jax_copy $D/$r/run /tmp/posthoc53/$r/run
  x=(); [ $r = worst10 ] && x=(--physics '{"fitness.worst": -2.0}')
  fall_rates /tmp/posthoc53/$r/run $D/$r/fall_rate64 "${x[@]}"
done
for k in "" _k7; do for r in ramp0.8 worst10; do
  python benchmarks/fall_rate.py $D/defaults/fall_rate64$k.json $D/$r/fall_rate64$k.json > $D/$r/against_defaults$k.log 2>&1
done; done
for r in defaults ramp0.8 worst10; do
  MJX_HEXAPOD_PIN_XLA=0 python docs/data/cpu-start-ramp/onset.py /tmp/posthoc53/$r/run 64 $D/$r/onset.json > $D/$r/onset.log 2>&1
  video_keep /tmp/posthoc53/$r/run $D/$r 53-$r
done
# the quick study on terrain 2 without and with the ramp (fifty-third session), side by side, one core each. The first
# try of the run without the ramp ran on both cores with MJX_HEXAPOD_PIN_XLA=0 and hung in its MJX look (the
# other-backend check, _xla_guard.py's item 2); it was stopped after its 40 + 40 generations and finished by a resume
# from its last checkpoint on one core (resume.log). The ramp run ran from the start on one core. Each run's fall
# rates followed it on its core.
R=docs/data/cpu-start-ramp
MJX_HEXAPOD_PIN_XLA=0 python experiments/study.py --preset quick --seeds 8 --conditions default --no-progress \
  --experiment.terrain_seed 2 --out /tmp/q53t2/today     # hung in its final evaluation; stopped, then:
( MJX_HEXAPOD_PIN_XLA=0 taskset -c 0 python experiments/transfer.py --resume /tmp/q53t2/today/default --no-progress \
    > $R/quick-terrain2-today/resume.log 2>&1
  CPU=0 fall_rates /tmp/q53t2/today/default $R/quick-terrain2-today/fall_rate64 ) &
( MJX_HEXAPOD_PIN_XLA=0 taskset -c 1 python experiments/study.py --preset quick --seeds 8 --conditions default --no-progress \
    --experiment.terrain_seed 2 --control.start_ramp 0.8 --out /tmp/q53t2/ramp0.8
  CPU=1 fall_rates /tmp/q53t2/ramp0.8/default $R/quick-terrain2-ramp0.8/fall_rate64 ) &
wait
# fall_rate.py's per-fall rows (fifty-fourth session): the defaults run's fresh starts again, on one core; its `how`
# lists each fall (gait, rollout, onset) as onset.py did, and `gaits` each gait's cycle
jax_copy docs/data/warp/h200-three-runs/defaults/run /tmp/posthoc54/defaults/run
MJX_HEXAPOD_PIN_XLA=0 taskset -c 1 python benchmarks/fall_rate.py /tmp/posthoc54/defaults/run --starts 64 --terrains 0 \
  --json $R/fall-rows/defaults_fresh64.json > $R/fall-rows/defaults_fresh64.log 2>&1
# the README's main job from a fresh clone at 9b6018f, timed (both cores; results bit for bit those of n0/)
git clone -q . /tmp/quickclone && (cd /tmp/quickclone && /usr/bin/time -v python experiments/transfer.py --preset quick \
  --out /tmp/quick-readme --no-progress)
# Two more defaults runs on one H200 (fifty-fourth session; docs/data/warp/h200-two-defaults/README.md): fall rates
# under two keys, videos and the transfer's keep, one core a run, both runs side by side
D=docs/data/warp/h200-two-defaults
for c in "first 0" "warm 1"; do
  set -- $c
  ( jax_copy $D/$1/run /tmp/posthoc54/$1/run
    CPU=$2 fall_rates /tmp/posthoc54/$1/run $D/$1/fall_rate64
    CPU=$2 video_keep /tmp/posthoc54/$1/run $D/$1 54-$1 ) &
done
wait
# How many runs a lever needs (fifty-fourth session): the five defaults runs' fall rates as the gait population
F=$(for d in h100-whole-runs/defaults h200-whole-runs/defaults h200-three-runs/defaults h200-two-defaults/first \
  h200-two-defaults/warm; do echo docs/data/warp/$d/fall_rate64.json; done)
O=docs/data/warp/lever-power; mkdir -p $O
python benchmarks/lever_power.py $F --runs 1 2 3 5 8 20 --json $O/fresh_half.json > $O/fresh_half.log
python benchmarks/lever_power.py ${F//fall_rate64.json/fall_rate64_k7.json} --runs 1 2 3 5 8 20 --json $O/fresh_half_k7.json \
  > $O/fresh_half_k7.log
python benchmarks/lever_power.py $F --runs 1 2 3 5 8 20 --factor 0.25 --json $O/fresh_quarter.json > $O/fresh_quarter.log
python benchmarks/lever_power.py $F --look "unseen terrains" --runs 1 2 3 5 8 20 --json $O/unseen_half.json \
  > $O/unseen_half.log
# the same at the quick size: the three quick 8-seed defaults runs of the lever pairs (terrains 0, 1, 2)
python benchmarks/lever_power.py docs/data/cpu-fall-averse/today-worst2/fall_rate64.json \
  docs/data/cpu-start-ramp/quick-terrain1-today/fall_rate64.json docs/data/cpu-start-ramp/quick-terrain2-today/fall_rate64.json \
  --runs 1 2 3 5 8 --json $O/quick_fresh_half.json > $O/quick_fresh_half.log
