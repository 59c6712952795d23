set -u
cd "$(git rev-parse --show-toplevel)"  # the checkout (was /work/main)
export MJX_HEXAPOD_CACHE=/tmp/ct-mjx-cache MJX_HEXAPOD_EXPORT=1
rm -rf /tmp/ct-mjx-cache /tmp/ct-mjx-*
for rep in first repeat repeat_prefetch repeat_again repeat_prefetch_again; do
  pf=0; case $rep in *prefetch*) pf=1;; esac
  MJX_HEXAPOD_PREFETCH=$pf python benchmarks/compile_time.py --json /tmp/ct-mjx-$rep.json -- --preset smoke --backend mjx \
    --experiment.video false --no-progress --out /tmp/ct-mjx-run-$rep > /tmp/ct-mjx-$rep.log 2>&1
  echo "$rep exit $? $(date +%T)"
done
