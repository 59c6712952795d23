set -x
C=/tmp/wpc; rm -rf $C /tmp/wp-r1 /tmp/wp-r2 /tmp/wp-r3
A="--preset smoke --generations 1 --target-generations 1 --block 1 --backend mjx --control.mjx_impl warp --experiment.video false --experiment.fidelity false --experiment.generalisation_terrains 0 --no-progress"
MJX_HEXAPOD_CACHE=$C MJX_HEXAPOD_PREFETCH=0 python benchmarks/compile_time.py --json /tmp/wp_r1.json -- $A --out /tmp/wp-r1 > /tmp/wp_r1.log 2>&1
MJX_HEXAPOD_CACHE=$C MJX_HEXAPOD_PREFETCH=0 python benchmarks/compile_time.py --json /tmp/wp_r2.json -- $A --out /tmp/wp-r2 > /tmp/wp_r2.log 2>&1
MJX_HEXAPOD_CACHE=$C MJX_HEXAPOD_PREFETCH=1 python benchmarks/compile_time.py --json /tmp/wp_r3.json -- $A --out /tmp/wp-r3 > /tmp/wp_r3.log 2>&1
echo done
