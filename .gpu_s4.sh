set -u
cp -rn .gpucc/1.19.0 /tmp/kc/ 2>/dev/null; cp -rn .gpucc/1.19.0/* /tmp/kc/1.19.0/; for d in /tmp/kc/1.19.0/wp_*; do ln -sfn $d /tmp/kc/ 2>/dev/null; done
ln -sfn ../kernels flexwarp/kernels
export WARP_CACHE_PATH=/tmp/kc PYTHONPATH=$PWD:/tmp/site PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE= PYTHONPYCACHEPREFIX=/tmp/pyc FLEXWARP_COMMIT=$(cat .gpu_commit)
cat $OUT/../card.txt 2>/dev/null; nvidia-smi --query-gpu=name --format=csv,noheader | tee $OUT/card.txt
log() { echo "=== $(date -u +%T) $*"; }
log soft arm
timeout 110 python3 bench/soft_arm_vs_elastica.py --device cuda:0 --skip-peer --batches 1,1024,16384 --env-batches 1,1024 --time-budget 80 --out $OUT 2>&1 | tail -14
log gradients
timeout 110 python3 bench/bench_gradients.py --device cuda:0 --batches 1,4096 --steps 20 --repeat 1 --out $OUT 2>&1 | tail -10
log control
timeout 110 python3 bench/control_rate.py --device cuda:0 --plants 1 16 256 1024 --steps 5 --out $OUT 2>&1 | tail -10
log done
