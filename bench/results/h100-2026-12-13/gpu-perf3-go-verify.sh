#!/bin/bash
# gpu-perf3 verification (not yet run): device tests (default; every buffer through VMM with the
# opt-in paths), A/B vs 21527b4 (base), the opt-in variants, ncu of the fit, memcheck + racecheck.
# run(command="bash .bundle-gpu/go.sh", carry=[".bundle-gpu"], kind="nvidia-h100-x1", timeout_s=300); ~150 s.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets
exec > >(tee $OUT/log.txt) 2>&1
date -u; nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
T='Devices/*:BackendChoice.*:CudaBackend.*'
ALT="SHARDMESH_CUDA_VMM_MIN=0 SHARDMESH_CUDA_GROW_AHEAD=1 SHARDMESH_CUDA_FIT_STAGE=1 SHARDMESH_CUDA_WARP_SUMS=1"
echo "== tests"; timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest.txt | tail -6
echo "== tests, $ALT"; env $ALT SHARDMESH_CUDA_GROWTH=1 timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest-alt.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-alt.txt | tail -6; grep -c "growth ahead: .*mapped" $OUT/xtest-alt.txt
F='BM_Roofline|BM_FullTopology/CUDA/55/10|BM_IncrTopology/CUDA/110|BM_Transform/CUDA/99/20'
echo "== bench A/B"; date -u
timeout 50 $R extract_bench_base --benchmark_filter="$F" 2>&1 | grep -E "^BM_" | sed "s/^/base /" >> $OUT/ab.txt
SHARDMESH_BENCH_SERIES=1 SHARDMESH_CUDA_GROWTH=1 timeout 50 $R extract_bench --benchmark_filter="$F" > $OUT/new-series.txt 2>&1
grep -E "^BM_" $OUT/new-series.txt | sed "s/^/new /" >> $OUT/ab.txt
sed 's/  */ /g; s/edges_per_frame.*//; s/particles=1000k //' $OUT/ab.txt
echo "== variants"; date -u
v() { name=$1; shift; env "$@" timeout 25 $R extract_bench --benchmark_filter="$BF" 2>&1 | grep -E "^BM_" | sed 's/  */ /g; s/edges_per_frame.*//; s/particles=1000k //' | sed "s/^/$name /" | tee -a $OUT/variants.txt; }
BF='BM_Transform/CUDA/99/20'; v stage1 SHARDMESH_CUDA_FIT_STAGE=1; v blocks4 SHARDMESH_CUDA_FIT_BLOCKS=4
BF='BM_IncrTopology/CUDA/110'; v ahead SHARDMESH_CUDA_GROW_AHEAD=1; v warpsums SHARDMESH_CUDA_WARP_SUMS=1; v novmm SHARDMESH_CUDA_VMM=0
echo "== sanitizers"; date -u
export LD_LIBRARY_PATH=$B/lib
S=/usr/local/cuda/bin/compute-sanitizer
timeout 50 $S --tool memcheck $B/bin/extract_test --gtest_filter='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:Devices/DeviceTest.SaveRestoreKeepsNumbering/cuda:CudaBackend.*' > $OUT/memcheck.txt 2>&1; echo memcheck rc=$?; tail -2 $OUT/memcheck.txt
env $ALT timeout 35 $S --tool memcheck $B/bin/extract_test --gtest_filter='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:CudaBackend.*' > $OUT/memcheck-alt.txt 2>&1; echo memcheck-alt rc=$?; tail -2 $OUT/memcheck-alt.txt
env $ALT timeout 45 $S --tool racecheck $B/bin/extract_test --gtest_filter='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:CudaBackend.*' > $OUT/racecheck-alt.txt 2>&1; echo racecheck-alt rc=$?; tail -2 $OUT/racecheck-alt.txt
echo "== ncu"; date -u
timeout 30 /usr/local/cuda/bin/ncu --kernel-name regex:"KFit" --launch-skip 4 --launch-count 2 --section SpeedOfLight --section Occupancy --section WarpStateStats --section MemoryWorkloadAnalysis $B/bin/extract_bench --benchmark_filter='BM_Transform/CUDA/99/20' --benchmark_min_time=0.05 > $OUT/ncu-fit.txt 2>&1; echo ncu rc=$?
grep -E "unnamed>::|Duration|Registers Per|Achieved Occupancy|DRAM Throughput|L1/TEX Cache Throughput" $OUT/ncu-fit.txt | cut -c1-80 | head -16
date -u
