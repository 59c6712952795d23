set -x
C=/tmp/wpc2; rm -rf $C /tmp/wq-r1 /tmp/wq-res /tmp/wq-r3
A="--preset smoke --generations 1 --target-generations 1 --block 1 --backend mjx --control.mjx_impl warp --experiment.video false --experiment.fidelity false --experiment.generalisation_terrains 0 --no-progress"
MJX_HEXAPOD_CACHE=$C MJX_HEXAPOD_PREFETCH=0 python benchmarks/compile_time.py --json /tmp/wq_r1.json -- $A --out /tmp/wq-r1 > /tmp/wq_r1.log 2>&1
MJX_HEXAPOD_CACHE=$C MJX_HEXAPOD_PREFETCH=0 python benchmarks/protocol.py --out /tmp/wq-res --json /tmp/wq-res.json --stop-after 0 $A > /tmp/wq_res1.log 2>&1
MJX_HEXAPOD_CACHE=$C MJX_HEXAPOD_PREFETCH=0 python benchmarks/compile_time.py --json /tmp/wq_res2.json -- --resume /tmp/wq-res --no-progress > /tmp/wq_res2.log 2>&1
MJX_HEXAPOD_CACHE=$C MJX_HEXAPOD_PREFETCH=1 python benchmarks/compile_time.py --json /tmp/wq_r3.json -- $A --out /tmp/wq-r3 > /tmp/wq_r3.log 2>&1
echo done
