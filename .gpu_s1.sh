set -u
T0=$(date +%s)
mkdir -p /tmp/kc && cp -r .gpucc/1.19.0 /tmp/kc/ && for d in /tmp/kc/1.19.0/wp_*; do ln -sfn $d /tmp/kc/; done
ln -sfn ../kernels flexwarp/kernels
export WARP_CACHE_PATH=/tmp/kc PYTHONPATH=$PWD:/tmp/site PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE= PYTHONPYCACHEPREFIX=/tmp/pyc FLEXWARP_COMMIT=$(cat .gpu_commit)
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee $OUT/card.txt
log() { echo "=== $(date -u +%T) [$(( $(date +%s) - T0 )) s] $*"; }
log gpu_round2
timeout 330 python3 bench/gpu_round2.py --device cuda:0 --time-budget 270 --out $OUT/gpu_round2.md 2>&1 | tail -40
log ncu
timeout 200 python3 bench/ncu_account.py --model FF10 --batch 16384 --dt 1e-3 --steps 1 --out $OUT/ncu_account.md 2>&1 | tail -25
log done
