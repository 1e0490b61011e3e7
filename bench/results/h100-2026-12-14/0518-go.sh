#!/bin/bash
# 2026-12-14 session 9 call 2: main 24b6309 + new keys ranked from chunk counts (scan of 1024-key
# chunk counts instead of the bitmap's words) + the fit reading x as uploaded by default.
# Tests (default; rows; VMM), incremental A/B against 24b6309's binary (alternated x3), phases,
# transform A/B, the full bench (CUDA + CPU), sanitizers.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets
exec > >(tee $OUT/log.txt) 2>&1
T0=$(date +%s); el() { echo $(( $(date +%s) - T0 )); }
log() { echo "[$(el)s] $*"; }
date -u; nvidia-smi --query-gpu=name,driver_version,clocks.max.sm --format=csv,noheader
T='Devices/*:BackendChoice.*:CudaBackend.*'
log "tests"; timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest.txt | tail -6
log "tests rows"; SHARDMESH_CUDA_FIT_ROWS=1 timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest-rows.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-rows.txt | tail -6
log "tests vmm"; SHARDMESH_CUDA_VMM_MIN=0 timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest-vmm.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-vmm.txt | tail -6
I='BM_IncrTopology/CUDA'
for rep in 1 2 3; do
  for b in extract_bench_base extract_bench; do
    log "incremental $b rep $rep"
    SHARDMESH_BENCH_SERIES=1 timeout 60 $R $b --benchmark_filter=$I > $OUT/incr-$b-$rep.txt 2>&1
    grep -E "^BM_" $OUT/incr-$b-$rep.txt | sed 's/  */ /g' | cut -c1-250
    grep -E "^incr\[79" $OUT/incr-$b-$rep.txt | sort -t' ' -k6 -g -r | head -2
  done
done
log "phases"; SHARDMESH_CUDA_PHASES=1 timeout 60 $R extract_bench --benchmark_filter='BM_IncrTopology/CUDA/110' > $OUT/phases.txt 2>&1; grep -E "^BM_|^phase" $OUT/phases.txt | sed 's/  */ /g' | cut -c1-200
F='BM_Transform/CUDA/99/20'
for rep in 1 2; do
  for b in extract_bench_base extract_bench; do
    echo -n "[$b] "; timeout 30 $R $b --benchmark_filter=$F 2>&1 | grep -E "^BM_" | sed 's/  */ /g' | cut -c1-250
  done
done
log "bench cuda"; SHARDMESH_BENCH_SERIES=1 timeout 100 $R extract_bench --benchmark_filter='BM_Roofline|CUDA' > $OUT/bench-cuda.txt 2>&1; echo rc=$?
grep -E "^BM_" $OUT/bench-cuda.txt | sed 's/  */ /g' | cut -c1-250
log "bench cpu"; timeout 60 $R extract_bench --benchmark_filter='CPU' > $OUT/bench-cpu.txt 2>&1; echo rc=$?
grep -E "^BM_" $OUT/bench-cpu.txt | sed 's/  */ /g' | cut -c1-250
log "sanitizers"
export LD_LIBRARY_PATH=$B/lib SHARDMESH_CUDA_VMM_MIN=0
S=/usr/local/cuda/bin/compute-sanitizer
X='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:Devices/DeviceTest.RandomMeshesRandomBreaksMatchCpu/cuda:CudaBackend.*'
timeout 60 $S --tool memcheck $B/bin/extract_test --gtest_filter="$X:Devices/DeviceTest.SaveRestoreKeepsNumbering/cuda" > $OUT/memcheck.txt 2>&1; echo memcheck rc=$?; tail -2 $OUT/memcheck.txt
timeout 60 $S --tool racecheck $B/bin/extract_test --gtest_filter="$X" > $OUT/racecheck.txt 2>&1; echo racecheck rc=$?; tail -2 $OUT/racecheck.txt
log done
cd $OUT && tar czf all.tgz *.txt && rm -f incr-*.txt xtest*.txt
