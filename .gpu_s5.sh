set -u
T0=$(date +%s)
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl5/*.whl .whl3/*.whl >/dev/null 2>&1 || echo "scipy install failed"
mkdir -p /tmp/kc && cp -r .gpucc/1.19.0 /tmp/kc/ && for d in /tmp/kc/1.19.0/wp_*; do ln -sfn $d /tmp/kc/; done
ln -sfn ../kernels flexwarp/kernels
export WARP_CACHE_PATH=/tmp/kc PYTHONPATH=$PWD:/tmp/site PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE= PYTHONPYCACHEPREFIX=/tmp/pyc FLEXWARP_COMMIT=$(cat .gpu_commit)
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee $OUT/card.txt
log() { echo "=== $(date -u +%T) [$(( $(date +%s) - T0 )) s] $*"; }
log rr joint
timeout 40 python3 bench/bench_step.py --device cuda:0 --models RR --coordinates joint --dt 1e-3 --batches 16384,65536,262144 --steps 50 --check --out $OUT/rr_joint_gpu.md 2>&1 | tail -5
log ncu
timeout 70 python3 bench/ncu_account.py --model FF10 --batch 16384 --dt 1e-3 --steps 1 --out $OUT/ncu_account_default.md 2>&1 | tail -20
log work precision
timeout 170 python3 bench/work_precision.py --quick --device cuda:0 --batch 16384 --cache bench/out/wpcache_gpu/advise.json --time-budget 140 --prefix $OUT/work_precision_gpu 2>&1 | tail -30
cp bench/out/wpcache_gpu/advise.json $OUT/advise_gpu_cache.json
log done
