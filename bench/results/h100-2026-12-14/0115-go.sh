#!/bin/bash
# 2026-12-14 call 2: wt-gpu 9003cbf (main + gpu-perf3, warp sums default, FIT_SPLIT opt-in) and
# wt-sim febae27 (material skin, tempered plate): device tests, sanitizers, benches, large tempered plate.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets SHARDMESH_SOURCE_DIR=$(pwd)/$B/src
exec > >(tee $OUT/log.txt) 2>&1
T0=$(date +%s); el() { echo $(( $(date +%s) - T0 )); }
log() { echo "[$(el)s] $*"; }
date -u; nvidia-smi --query-gpu=name,driver_version,clocks.max.sm --format=csv,noheader
T='Devices/*:BackendChoice.*:CudaBackend.*'
log "tests"; timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest.txt | tail -6
log "tests vmm+split"; SHARDMESH_CUDA_FIT_SPLIT=1 SHARDMESH_CUDA_VMM_MIN=0 SHARDMESH_CUDA_GROWTH=1 timeout 40 $R extract_test --gtest_filter="$T" > $OUT/xtest-vmm.txt 2>&1; echo rc=$?; grep -E "FAILED|PASSED" $OUT/xtest-vmm.txt | tail -6; echo "in-place maps: $(grep -c 'mapped in place' $OUT/xtest-vmm.txt)"
log "sim tests"; timeout 100 $R sim_physics_test --gtest_filter='SimBackends.*:*cuda*:*Cuda*:SimKernels.*:SimContactLists.*' > $OUT/simtest.txt 2>&1; echo rc=$?; grep -E "^\[  (PASSED|FAILED) |FAILED" $OUT/simtest.txt | head -12
log "bench cuda"
fmt() { sed 's/  */ /g; s/edges_per_frame.*//; s/particles=1000k //' | cut -c1-250; }
SHARDMESH_BENCH_SERIES=1 timeout 90 $R extract_bench --benchmark_filter='BM_Roofline|CUDA' > $OUT/bench-cuda.txt 2>&1; echo rc=$?
grep -E "^BM_" $OUT/bench-cuda.txt | fmt
v() { name=$1; shift; env "$@" timeout 25 $R extract_bench --benchmark_filter="$BF" 2>&1 | grep -E "^BM_" | fmt | sed "s/^/$name /"; }
BF='BM_Transform/CUDA/99/20'; v split SHARDMESH_CUDA_FIT_SPLIT=1; v splitb1 SHARDMESH_CUDA_FIT_SPLIT=1 SHARDMESH_CUDA_FIT_BLOCKS=1; v splitb4 SHARDMESH_CUDA_FIT_SPLIT=1 SHARDMESH_CUDA_FIT_BLOCKS=4; v fused SHARDMESH_X=0; v split2 SHARDMESH_CUDA_FIT_SPLIT=1
log "sanitizers"
export LD_LIBRARY_PATH=$B/lib
S=/usr/local/cuda/bin/compute-sanitizer
X='Devices/DeviceTest.HingedSceneMatchesCpu/cuda:Devices/DeviceTest.RandomMeshesRandomBreaksMatchCpu/cuda:CudaBackend.*'
timeout 60 $S --tool memcheck $B/bin/extract_test --gtest_filter="$X:Devices/DeviceTest.SaveRestoreKeepsNumbering/cuda" > $OUT/memcheck.txt 2>&1; echo memcheck rc=$?; tail -2 $OUT/memcheck.txt
SHARDMESH_CUDA_FIT_SPLIT=1 SHARDMESH_CUDA_VMM_MIN=0 timeout 50 $S --tool memcheck $B/bin/extract_test --gtest_filter="$X" > $OUT/memcheck-vmm.txt 2>&1; echo memcheck-vmm-split rc=$?; tail -2 $OUT/memcheck-vmm.txt
timeout 60 $S --tool racecheck $B/bin/extract_test --gtest_filter="$X" > $OUT/racecheck.txt 2>&1; echo racecheck rc=$?; tail -2 $OUT/racecheck.txt
timeout 60 $S --tool memcheck $B/bin/sim_physics_test --gtest_filter='*SkinBonds*/cuda:SimBackends.CpuAndCudaAgree' > $OUT/sim-memcheck.txt 2>&1; echo sim memcheck rc=$?; tail -2 $OUT/sim-memcheck.txt
log "large tempered plate"
mkdir -p $OUT/plate
for g in 20 14 10; do
  [ $(el) -lt 420 ] || break
  timeout 60 $R scene_bench $B/scenes/glass-plate.json --variant large --backend cuda --no-mesh \
    --set "{\"materials\":{\"glass\":{\"fracture_energy\":$g,\"skin_factor\":2,\"skin_depth\":0.006}}}" --damage $OUT/plate/dmg-g$g.txt > $OUT/plate/g$g.txt 2>&1
  echo "G0 $g rc=$?"; tail -8 $OUT/plate/g$g.txt
done
[ $(el) -lt 440 ] && { timeout 60 $R scene_bench $B/scenes/glass-plate.json --variant large --backend cuda --no-mesh --frames 6 \
    --set "{\"materials\":{\"glass\":{\"fracture_energy\":14,\"skin_factor\":2,\"skin_depth\":0.006}}}" --damage $OUT/plate/dmg-g14-f6.txt > $OUT/plate/g14-f6.txt 2>&1; echo "G0 14 f6 rc=$?"; tail -4 $OUT/plate/g14-f6.txt; }
gzip -9 $OUT/plate/dmg-*.txt 2>/dev/null; tar -C $OUT -czf $OUT/plate.tgz plate && rm -rf $OUT/plate
log "bench cpu"
[ $(el) -lt 420 ] && { timeout 120 $R extract_bench --benchmark_filter='CPU' > $OUT/bench-cpu.txt 2>&1; echo rc=$?; grep -E "^BM_" $OUT/bench-cpu.txt | fmt; }
log done
