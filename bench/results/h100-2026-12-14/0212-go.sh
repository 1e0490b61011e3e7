#!/bin/bash
# 2026-12-14 call 3: main 49088d3 (gpu-perf3 + sim-hidden + cpu-growth, whose shared bodies
# ParticleCovarianceOf / PlaceVertexCols now run in the CUDA kernels): device tests, sanitizers, benches.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets SHARDMESH_SOURCE_DIR=$(pwd)/$B/src
exec > >(tee $OUT/log.txt) 2>&1
T0=$(date +%s); el() { echo $(( $(date +%s) - T0 )); }
log() { echo "[$(el)s] $*"; }
date -u; nvidia-smi --query-gpu=name,driver_version,clocks.max.sm --format=csv,noheader
T='Devices/*:BackendChoice.*:CudaBackend.*'
log "tests"; timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest.txt | tail -6
log "tests vmm"; SHARDMESH_CUDA_VMM_MIN=0 timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest-vmm.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-vmm.txt | tail -6
log "sim tests"; timeout 100 $R sim_physics_test --gtest_filter='SimBackends.*:*cuda*:*Cuda*:SimKernels.*:SimContactLists.*' > $OUT/simtest.txt 2>&1; echo rc=$?; grep -E "^\[  (PASSED|FAILED) |FAILED" $OUT/simtest.txt | head -12
log "bench cuda"
SHARDMESH_BENCH_SERIES=1 timeout 90 $R extract_bench --benchmark_filter='BM_Roofline|CUDA' > $OUT/bench-cuda.txt 2>&1; echo rc=$?
grep -E "^BM_" $OUT/bench-cuda.txt | sed 's/  */ /g' | cut -c1-250
log "sanitizers"
export LD_LIBRARY_PATH=$B/lib
S=/usr/local/cuda/bin/compute-sanitizer
X='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:Devices/DeviceTest.RandomMeshesRandomBreaksMatchCpu/cuda:CudaBackend.*'
timeout 60 $S --tool memcheck $B/bin/extract_test --gtest_filter="$X:Devices/DeviceTest.SaveRestoreKeepsNumbering/cuda" > $OUT/memcheck.txt 2>&1; echo memcheck rc=$?; tail -2 $OUT/memcheck.txt
timeout 60 $S --tool racecheck $B/bin/extract_test --gtest_filter="$X" > $OUT/racecheck.txt 2>&1; echo racecheck rc=$?; tail -2 $OUT/racecheck.txt
log done
