# Needs the caches of two first runs with the same arguments: /tmp/wpc2 from commands_traced_first.sh's first
# command (Warp), and /tmp/jxc from the JAX implementation's first run:
#   MJX_HEXAPOD_CACHE=/tmp/jxc python benchmarks/compile_time.py --json /tmp/jx_r1.json -- $A --out /tmp/jx-r1
# Each run_stop starts a run, sends SIGINT once the source's generation-0 row is written (the run finishes that
# chunk, the whole source at 1 generation, and stops with a checkpoint), then compile_time.py resumes it.
A="--preset smoke --generations 1 --target-generations 1 --block 1 --backend mjx --experiment.video false --experiment.fidelity false --experiment.generalisation_terrains 0 --no-progress"
run_stop() {
  C=$1; O=$2; shift 2
  rm -rf $O
  MJX_HEXAPOD_CACHE=$C MJX_HEXAPOD_PREFETCH=0 python experiments/transfer.py "$@" --out $O > $O.log 2>&1 &
  pid=$!
  while ! grep -q '"generation": 0' $O/metrics.jsonl 2>/dev/null; do sleep 0.5; done
  kill -INT $pid; wait $pid; echo "stopped $O: exit $?"; ls $O/checkpoints
}
run_stop /tmp/wpc2 /tmp/rs-warp $A --control.mjx_impl warp
MJX_HEXAPOD_CACHE=/tmp/wpc2 MJX_HEXAPOD_PREFETCH=0 python benchmarks/compile_time.py --json /tmp/rs_warp.json -- --resume /tmp/rs-warp --no-progress > /tmp/rs_warp.log 2>&1
run_stop /tmp/jxc /tmp/rs-jax $A
MJX_HEXAPOD_CACHE=/tmp/jxc MJX_HEXAPOD_PREFETCH=0 python benchmarks/compile_time.py --json /tmp/rs_jax.json -- --resume /tmp/rs-jax --no-progress > /tmp/rs_jax.log 2>&1
echo done
