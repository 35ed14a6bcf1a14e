set -u
T0=$(date +%s)
ln -sfn ../kernels flexwarp/kernels
export WARP_CACHE_PATH=/tmp/kc PYTHONPATH=$PWD:/tmp/site PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE= PYTHONPYCACHEPREFIX=/tmp/pyc FLEXWARP_COMMIT=$(cat .gpu_commit)
log() { echo "=== $(date -u +%T) [$(( $(date +%s) - T0 )) s] $*"; }
log inertia
timeout 80 python3 bench/bench_step.py --device cuda:0 --models FF10,FF5 --dt 1e-3 --inertia lumped,consistent --batches 16384,65536 --steps 20 --check --out $OUT/inertia_gpu.md 2>&1 | tail -10
log work precision
timeout 200 python3 bench/work_precision.py --quick --device cuda:0 --batch 16384 --cache bench/out/wpcache/advise.json --time-budget 150 --prefix $OUT/work_precision_gpu 2>&1 | tail -8
cp bench/out/wpcache/advise.json $OUT/advise_gpu_cache.json
log sweep workers host
timeout 150 python3 bench/bench_sweep_workers.py --workers 1,4,16 --samples 256 --chunk 8 --model FF5 --dt 1e-3 --t-end 1 --out $OUT/sweep_workers_host.md 2>&1 | tail -8
log done
