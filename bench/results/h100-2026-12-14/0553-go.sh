#!/bin/bash
# 2026-12-14 session 9 call 3: where the incremental step's time goes (main 0d5d353's binary,
# the same as call 2's): nsys kernel and API summaries of BM_IncrTopology/CUDA/110.
B=.bundle-gpu; R=$B/run
export SHARDMESH_ASSETS=$(pwd)/$B/assets LD_LIBRARY_PATH=$B/lib
exec > >(tee $OUT/log.txt) 2>&1
date -u; nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
NSYS=$(ls /usr/local/cuda/bin/nsys /opt/nvidia/nsight-systems*/bin/nsys 2>/dev/null | head -1); echo "nsys: $NSYS"
if [ -n "$NSYS" ]; then
  timeout 200 $NSYS profile -t cuda -o $OUT/incr --force-overwrite true $B/bin/extract_bench --benchmark_filter='BM_IncrTopology/CUDA/110' > $OUT/run.txt 2>&1; echo rc=$?
  timeout 120 $NSYS stats -r cuda_gpu_kern_sum,cuda_api_sum,cuda_gpu_mem_time_sum $OUT/incr.nsys-rep > $OUT/stats.txt 2>&1; echo rc=$?
  head -60 $OUT/stats.txt | cut -c1-220
  rm -f $OUT/incr.sqlite; ls -la $OUT
else
  N=/usr/local/cuda/bin/ncu
  timeout 300 $N --clock-control none --launch-skip 40 --launch-count 40 --section SpeedOfLight $B/bin/extract_bench --benchmark_filter='BM_IncrTopology/CUDA/110' > $OUT/ncu.txt 2>&1; echo rc=$?
  grep -E "^  K|Duration" $OUT/ncu.txt | head -80
fi
