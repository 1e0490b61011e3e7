#!/bin/bash
# 2026-12-14 call 1: merged main+gpu-perf3 (wt-gpu eb096dc) = "new"; main 2dee28d = "main".
# Device tests (new default, new with every buffer through VMM + opt-ins, main), sim device tests,
# extract_bench A/B, opt-in variants, sim_bench, sanitizers.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets SHARDMESH_SOURCE_DIR=$(pwd)
exec > >(tee $OUT/log.txt) 2>&1
T0=$(date +%s); el() { echo $(( $(date +%s) - T0 )); }
log() { echo "[$(el)s] $*"; }
date -u; nvidia-smi --query-gpu=name,driver_version,clocks.max.sm --format=csv,noheader
T='Devices/*:BackendChoice.*:CudaBackend.*'
ALT="SHARDMESH_CUDA_VMM_MIN=0 SHARDMESH_CUDA_GROW_AHEAD=1 SHARDMESH_CUDA_FIT_STAGE=1 SHARDMESH_CUDA_WARP_SUMS=1"
log "tests new"; timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest.txt | tail -6
log "tests new alt"; env $ALT SHARDMESH_CUDA_GROWTH=1 timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest-alt.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-alt.txt | tail -6; grep -c "growth ahead: .*mapped" $OUT/xtest-alt.txt; grep -ci "vmm\|mapped" $OUT/xtest-alt.txt
log "tests sell"; SHARDMESH_CUDA_FIT_SELL=1 SHARDMESH_CUDA_VMM_MIN=0 timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest-sell.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-sell.txt | tail -6
log "tests main"; timeout 40 $R extract_test_main --gtest_filter="$T" > $OUT/xtest-main.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-main.txt | tail -6
log "sim tests"; timeout 120 $R sim_physics_test --gtest_filter='SimBackends.*:*cuda*:*Cuda*:SimKernels.*:SimContactLists.*' > $OUT/simtest.txt 2>&1; echo rc=$?; grep -E "^\[  (PASSED|FAILED) |FAILED" $OUT/simtest.txt | head -12
F='BM_Roofline|BM_FullTopology/CUDA/55/10|BM_IncrTopology/CUDA/110|BM_Transform/CUDA/99/20'
log "bench A/B"
fmt() { sed 's/  */ /g; s/edges_per_frame.*//; s/particles=1000k //'; }
timeout 50 $R extract_bench_main --benchmark_filter="$F" 2>&1 | grep -E "^BM_" | sed "s/^/main /" >> $OUT/ab.txt
SHARDMESH_BENCH_SERIES=1 SHARDMESH_CUDA_GROWTH=1 timeout 50 $R extract_bench --benchmark_filter="$F" > $OUT/new-series.txt 2>&1
grep -E "^BM_" $OUT/new-series.txt | sed "s/^/new /" >> $OUT/ab.txt
fmt < $OUT/ab.txt
log "variants"
v() { name=$1; shift; env "$@" timeout 25 $R extract_bench --benchmark_filter="$BF" 2>&1 | grep -E "^BM_" | fmt | sed "s/^/$name /" | tee -a $OUT/variants.txt; }
BF="BM_Transform/CUDA/99/20"; v sell SHARDMESH_CUDA_FIT_SELL=1; v sellb4 SHARDMESH_CUDA_FIT_SELL=1 SHARDMESH_CUDA_FIT_BLOCKS=4; v stage1 SHARDMESH_CUDA_FIT_STAGE=1; v blocks4 SHARDMESH_CUDA_FIT_BLOCKS=4; v new SHARDMESH_X=0
BF='BM_IncrTopology/CUDA/110'; v ahead SHARDMESH_CUDA_GROW_AHEAD=1; v new2 SHARDMESH_X=0; v warpsums SHARDMESH_CUDA_WARP_SUMS=1; v novmm SHARDMESH_CUDA_VMM=0
SHARDMESH_BENCH_SERIES=1 SHARDMESH_CUDA_GROW_AHEAD=1 SHARDMESH_CUDA_GROWTH=1 timeout 25 $R extract_bench --benchmark_filter="$BF" > $OUT/ahead-series.txt 2>&1
log "sim bench"
timeout 60 $R sim_bench --benchmark_filter='cuda/minblocks4/cube102/' --benchmark_min_time=1.5 > $OUT/simbench.txt 2>&1; echo rc=$?
grep -o "^BM_[^ ]*\|bond_updates_per_s=[^ ]*\|force_kernel_bond_updates_per_s=[^ ]*" $OUT/simbench.txt | paste -sd' '
log "sanitizers"
export LD_LIBRARY_PATH=$B/lib
S=/usr/local/cuda/bin/compute-sanitizer
timeout 50 $S --tool memcheck $B/bin/extract_test --gtest_filter='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:Devices/DeviceTest.SaveRestoreKeepsNumbering/cuda:CudaBackend.*' > $OUT/memcheck.txt 2>&1; echo memcheck rc=$?; tail -2 $OUT/memcheck.txt
env $ALT SHARDMESH_CUDA_FIT_SELL=1 timeout 35 $S --tool memcheck $B/bin/extract_test --gtest_filter='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:CudaBackend.*' > $OUT/memcheck-alt.txt 2>&1; echo memcheck-alt rc=$?; tail -2 $OUT/memcheck-alt.txt
[ $(el) -lt 430 ] && timeout 45 $S --tool racecheck $B/bin/extract_test --gtest_filter='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:CudaBackend.*' > $OUT/racecheck.txt 2>&1; echo racecheck rc=$?; tail -2 $OUT/racecheck.txt
env $ALT timeout 45 $S --tool racecheck $B/bin/extract_test --gtest_filter='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:CudaBackend.*' > $OUT/racecheck-alt.txt 2>&1; echo racecheck-alt rc=$?; tail -2 $OUT/racecheck-alt.txt
[ $(el) -lt 480 ] && { timeout 60 $S --tool racecheck $B/bin/sim_physics_test --gtest_filter='SimBackends.CpuAndCudaAgree' > $OUT/sim-racecheck.txt 2>&1; echo sim racecheck rc=$?; tail -2 $OUT/sim-racecheck.txt; }
[ $(el) -lt 530 ] && { timeout 50 $S --tool memcheck $B/bin/sim_physics_test --gtest_filter='SimBackends.CpuAndCudaAgree' > $OUT/sim-memcheck.txt 2>&1; echo sim memcheck rc=$?; tail -2 $OUT/sim-memcheck.txt; }
log done
