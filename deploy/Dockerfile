# Container for shardmesh-server (CPU build). Build from the repository root:
#   docker build -f deploy/Dockerfile -t shardmesh .
#   docker run -p 50051:50051 -v shardmesh-state:/state shardmesh
FROM debian:12 AS build
COPY scripts/packages.txt /tmp/packages.txt
RUN apt-get update && grep -v '^#' /tmp/packages.txt | xargs apt-get install -y --no-install-recommends
COPY . /src
RUN cmake -S /src -B /build -DCMAKE_BUILD_TYPE=Release -DSHARDMESH_CUDA=OFF -DSHARDMESH_TESTS=OFF -DSHARDMESH_BENCH=OFF \
 && cmake --build /build -j"$(nproc)" --target shardmesh-server

FROM debian:12
RUN apt-get update && apt-get install -y --no-install-recommends libgrpc++1.51 libprotobuf32 libspdlog1.10 \
      libhdf5-103-1 libtbb12 libgmp10 libmpfr6 libgomp1 && rm -rf /var/lib/apt/lists/*
COPY --from=build /build/bin/shardmesh-server /usr/local/bin/
VOLUME /state
EXPOSE 50051
# Inside a container the listen address must be non-loopback to be reachable: --allow-remote.
ENTRYPOINT ["/usr/local/bin/shardmesh-server", "--listen", "0.0.0.0:50051", "--allow-remote", "--state-dir", "/state"]
