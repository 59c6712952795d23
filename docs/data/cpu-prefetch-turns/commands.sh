# the prefetch threads taking turns at tracing (815987a) against starting together (its parent), this 2-core CPU:
#   git worktree add /tmp/turns 815987a; git worktree add /tmp/together 815987a~1
#   TURNS=/tmp/turns TOGETHER=/tmp/together bash docs/data/cpu-prefetch-turns/commands.sh
set -u
for v in turns together; do
  src=${TURNS:?a checkout of 815987a}; [ $v = together ] && src=${TOGETHER:?a checkout of 815987a~1}
  export MJX_HEXAPOD_CACHE=/tmp/pf-$v-cache MJX_HEXAPOD_EXPORT=1 MJX_HEXAPOD_PREFETCH=1
  rm -rf /tmp/pf-$v-cache /tmp/pf-$v-run-*
  for rep in first repeat; do
    (cd $src && PYTHONPATH=$src python benchmarks/compile_time.py --json /tmp/pf-$v-$rep.json -- --preset smoke --backend mjx \
      --experiment.video false --no-progress --out /tmp/pf-$v-run-$rep > /tmp/pf-$v-$rep.log 2>&1)
    echo "$v $rep exit $? $(date +%T)"
  done
done
