#!/bin/bash
# 2026-12-23 session 12: main f18b9f9 (DecodeKey/KeyRow: the key layout decoded in one place,
# used by the CUDA new-vertex kernel too). Device tests (default; rows; VMM), all extract
# tests, sim CUDA tests, memcheck.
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
log "memcheck"
export LD_LIBRARY_PATH=$B/lib SHARDMESH_CUDA_VMM_MIN=0
S=/usr/local/cuda/bin/compute-sanitizer
X='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:Devices/DeviceTest.RandomMeshesRandomBreaksMatchCpu/cuda:CudaBackend.*'
timeout 90 $S --tool memcheck $B/bin/extract_test --gtest_filter="$X:Devices/DeviceTest.SaveRestoreKeepsNumbering/cuda" > $OUT/memcheck.txt 2>&1; echo memcheck rc=$?; tail -2 $OUT/memcheck.txt
log done
