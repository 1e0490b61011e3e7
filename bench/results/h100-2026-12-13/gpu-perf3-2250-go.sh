#!/bin/bash
# gpu-perf3 call 1: device tests, A/B (base = gpu-perf3's start 21527b4), variants, series, ncu of the fit.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets
exec > >(tee $OUT/log.txt) 2>&1
date -u; nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
echo "== tests (new)"
timeout 60 $R extract_test --gtest_filter='Devices/*:BackendChoice.*:CudaBackend.*' > $OUT/xtest.txt 2>&1; echo rc=$?
grep -E "FAILED|PASSED|tests ran" $OUT/xtest.txt | tail -8
if grep -q FAILED $OUT/xtest.txt; then echo "== tests again, SHARDMESH_CUDA_VMM=0"; SHARDMESH_CUDA_VMM=0 timeout 60 $R extract_test --gtest_filter='Devices/*:BackendChoice.*:CudaBackend.*' > $OUT/xtest-novmm.txt 2>&1; grep -E "FAILED|PASSED" $OUT/xtest-novmm.txt | tail -8; grep -B3 -A12 "Failure" $OUT/xtest.txt | head -60; fi
F='BM_Roofline|BM_IncrTopology/CUDA/110|BM_Transform/CUDA/99/20'
echo "== bench A/B"; date -u
timeout 70 $R extract_bench_base --benchmark_filter="$F" 2>&1 | grep -E "^BM_" | sed "s/^/base /" >> $OUT/ab.txt
SHARDMESH_BENCH_SERIES=1 SHARDMESH_CUDA_GROWTH=1 timeout 70 $R extract_bench --benchmark_filter="$F" > $OUT/new-series.txt 2>&1
grep -E "^BM_" $OUT/new-series.txt | sed "s/^/new /" >> $OUT/ab.txt
sed 's/  */ /g' $OUT/ab.txt; grep growth $OUT/new-series.txt | head -30
echo "== variants"; date -u
for fb in 1 4; do SHARDMESH_CUDA_FIT_BLOCKS=$fb timeout 40 $R extract_bench --benchmark_filter='BM_Transform/CUDA/99/20' 2>&1 | grep -E "^BM_" | sed "s/^/fitblocks$fb /" | tee -a $OUT/variants.txt; done
SHARDMESH_CUDA_LEGACY_WRITE=1 timeout 40 $R extract_bench --benchmark_filter='BM_IncrTopology/CUDA/110' 2>&1 | grep -E "^BM_" | sed "s/^/legacywrite /" | tee -a $OUT/variants.txt
SHARDMESH_CUDA_PHASES=1 timeout 40 $R extract_bench --benchmark_filter='BM_IncrTopology/CUDA/110' > $OUT/phases.txt 2>&1; grep -E "phase\[79|^BM_" $OUT/phases.txt
echo "== ncu fit"; date -u
export LD_LIBRARY_PATH=$B/lib
timeout 60 /usr/local/cuda/bin/ncu --kernel-name regex:"KFit|KTransform" --launch-skip 6 --launch-count 3 --section SpeedOfLight --section Occupancy --section LaunchStats --section WarpStateStats --section MemoryWorkloadAnalysis $B/bin/extract_bench --benchmark_filter='BM_Transform/CUDA/99/20' --benchmark_min_time=0.05 > $OUT/ncu-fit.txt 2>&1; echo ncu rc=$?
grep -E "KFit|KTransform|Duration|Registers Per|Achieved Occupancy|DRAM Throughput|Memory Throughput|Theoretical Occ|No Eligible|Grid Size" $OUT/ncu-fit.txt | head -60
date -u
