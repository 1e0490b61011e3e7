#!/bin/bash
# 2026-12-23 session 11: main e947504 (VertexRows: the shared vertex body's 16-byte row stores,
# first GPU run) against 1634f79 (extract_bench_base, before it). Device tests (default; rows;
# VMM), sim tests, transform A/B alternated, the CUDA and CPU benches, sanitizers.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets SHARDMESH_SOURCE_DIR=$(pwd)
exec > >(tee $OUT/log.txt) 2>&1
T0=$(date +%s); el() { echo $(( $(date +%s) - T0 )); }
log() { echo "[$(el)s] $*"; }
date -u; nvidia-smi --query-gpu=name,driver_version,clocks.max.sm --format=csv,noheader
T='Devices/*:BackendChoice.*:CudaBackend.*'
log "tests"; timeout 60 $R extract_test --gtest_filter="$T" > $OUT/xtest.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest.txt | tail -6
log "tests rows"; SHARDMESH_CUDA_FIT_ROWS=1 timeout 60 $R extract_test --gtest_filter="$T" > $OUT/xtest-rows.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-rows.txt | tail -6
log "tests vmm"; SHARDMESH_CUDA_VMM_MIN=0 timeout 60 $R extract_test --gtest_filter="$T" > $OUT/xtest-vmm.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-vmm.txt | tail -6
log "all extract tests"; timeout 120 $R extract_test > $OUT/xtest-all.txt 2>&1; echo rc=$?; grep -E "^\[  (PASSED|FAILED) |FAILED|SKIPPED" $OUT/xtest-all.txt | tail -8
log "sim tests"; timeout 120 $R sim_physics_test --gtest_filter='SimBackends.*:*cuda*:*Cuda*' > $OUT/simtest.txt 2>&1; echo rc=$?; grep -E "^\[  (PASSED|FAILED) |FAILED|SKIPPED" $OUT/simtest.txt | head -12
fmt() { sed 's/  */ /g; s/edges_per_frame.*//; s/particles=1000k //' | cut -c1-250; }
for F in 'BM_Transform/CUDA/99/20' 'BM_Transform/CUDA/99/10'; do
  for rep in 1 2 3; do
    for b in extract_bench_base extract_bench; do
      echo -n "[$b $rep] "; timeout 30 $R $b --benchmark_filter=$F 2>&1 | grep -E "^BM_" | fmt
    done
  done
done
log "bench cuda"; SHARDMESH_BENCH_SERIES=1 timeout 120 $R extract_bench --benchmark_filter='BM_Roofline|CUDA' > $OUT/bench-cuda.txt 2>&1; echo rc=$?
grep -E "^BM_" $OUT/bench-cuda.txt | fmt
log "bench cpu"; timeout 90 $R extract_bench --benchmark_filter='CPU' > $OUT/bench-cpu.txt 2>&1; echo rc=$?
grep -E "^BM_" $OUT/bench-cpu.txt | fmt
log "sanitizers"
export LD_LIBRARY_PATH=$B/lib SHARDMESH_CUDA_VMM_MIN=0
S=/usr/local/cuda/bin/compute-sanitizer
X='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:Devices/DeviceTest.RandomMeshesRandomBreaksMatchCpu/cuda:CudaBackend.*'
timeout 90 $S --tool memcheck $B/bin/extract_test --gtest_filter="$X:Devices/DeviceTest.SaveRestoreKeepsNumbering/cuda" > $OUT/memcheck.txt 2>&1; echo memcheck rc=$?; tail -2 $OUT/memcheck.txt
timeout 90 $S --tool racecheck $B/bin/extract_test --gtest_filter="$X" > $OUT/racecheck.txt 2>&1; echo racecheck rc=$?; tail -2 $OUT/racecheck.txt
log done
