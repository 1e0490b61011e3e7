#!/bin/bash
# session 9 call 4: the device tests and memcheck after the review's mend (bitmap and chunk
# sizes computed once in Session::Create), plus the incremental series once.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets
exec > >(tee $OUT/log.txt) 2>&1
date -u
T='Devices/*:BackendChoice.*:CudaBackend.*'
timeout 40 $R extract_test --gtest_filter="$T" 2>&1 | grep -E "FAILED|PASSED" | tail -4
SHARDMESH_CUDA_VMM_MIN=0 timeout 40 $R extract_test --gtest_filter="$T" 2>&1 | grep -E "FAILED|PASSED" | tail -4
timeout 60 $R extract_bench --benchmark_filter='BM_IncrTopology/CUDA/110' 2>&1 | grep -E "^BM_" | sed 's/  */ /g' | cut -c1-220
export LD_LIBRARY_PATH=$B/lib
X='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:Devices/DeviceTest.RandomMeshesRandomBreaksMatchCpu/cuda:CudaBackend.*'
timeout 60 /usr/local/cuda/bin/compute-sanitizer --tool memcheck $B/bin/extract_test --gtest_filter="$X" 2>&1 | tail -2
