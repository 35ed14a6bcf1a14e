set -u
T0=$(date +%s)
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl5/*.whl .whl3/*.whl >/dev/null 2>&1 || echo "scipy install failed"
python3 -c "import zipfile,sys;[zipfile.ZipFile(w).extractall('/tmp/peers') for w in sys.argv[1:]]" .whl6/*.whl || echo "peer unpack failed"
ln -sfn ../kernels flexwarp/kernels
export WARP_CACHE_PATH=/tmp/kc PYTHONPATH=$PWD:/tmp/site:/tmp/peers PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE= PYTHONPYCACHEPREFIX=/tmp/pyc FLEXWARP_COMMIT=$(cat .gpu_commit)
log() { echo "=== $(date -u +%T) [$(( $(date +%s) - T0 )) s] $*"; }
log rigid
timeout 150 python3 bench/rigid_vs_featherstone.py --device cuda:0 --batches 1024,16384,65536 2>&1 | tee $OUT/rigid_vs_featherstone.md | tail -14
log peers
timeout 330 python3 bench/peers_gpu.py --device cuda:0 --time-budget 280 --flexwarp-variants default,joint --out $OUT 2>&1 | tail -40
log done
