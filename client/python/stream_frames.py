#!/usr/bin/python3
"""Stream frames to a shardmesh-server and read the triangles into numpy arrays.

    shardmesh-server --listen 127.0.0.1:50051 &
    /usr/bin/python3 client/python/stream_frames.py --server 127.0.0.1:50051 --stubs build/python

Creates a session from particles only (the server builds the rest mesh by Delaunay and infers
breaks from stretch), streams a block whose upper half flies off, and prints each frame's
triangle count. The stubs are generated at build time (target shardmesh_python) from
proto/shardmesh.proto with protoc and grpc_python_plugin.
"""
import argparse
import sys

import numpy as np


def chunks(array_id, data, size=1 << 20):
    from proto import shardmesh_pb2 as pb
    raw = np.ascontiguousarray(data).tobytes()
    for off in range(0, len(raw), size):
        yield pb.Chunk(array=array_id, offset=off, data=raw[off:off + size])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--server", default="127.0.0.1:50051")
    ap.add_argument("--stubs", default="build/python")
    ap.add_argument("--frames", type=int, default=8)
    a = ap.parse_args()
    sys.path.insert(0, a.stubs)
    import grpc
    from proto import shardmesh_pb2 as pb
    from proto import shardmesh_pb2_grpc as pbg

    g = np.arange(7, dtype=np.float64)
    rest = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    rest += np.random.default_rng(0).uniform(-0.1, 0.1, rest.shape)
    upper = rest[:, 2] > 3

    stub = pbg.ShardmeshStub(grpc.insecure_channel(a.server))
    opts = pb.SessionOptions(break_stretch=0.1, output=pb.OUTPUT_INDEXED, label="python example")

    def create():
        yield pb.CreateMessage(header=pb.CreateHeader(options=opts, num_particles=len(rest)))
        for c in chunks(pb.ARRAY_REST_POSITIONS, rest):
            yield pb.CreateMessage(chunk=c)
        yield pb.CreateMessage(end=pb.CreateEnd())

    created = stub.CreateSession(create())
    md = (("x-shardmesh-session", created.session_id), ("x-shardmesh-token", created.token))
    print(f"session {created.session_id}: {created.info.num_tets} tets")

    def frames():
        for k in range(a.frames):
            x = rest.astype(np.float32)
            x[upper, 2] += 0.3 * max(0, k - 1)
            yield pb.FrameIn(header=pb.FrameHeader(frame=k, num_positions=len(rest)))
            for c in chunks(pb.ARRAY_POSITIONS, x):
                yield pb.FrameIn(chunk=c)
            yield pb.FrameIn(end=pb.FrameEnd())

    arrays, indices = {}, None
    for m in stub.Stream(frames(), metadata=md):
        kind = m.WhichOneof("msg")
        if kind == "header":
            h, arrays = m.header, {}
        elif kind == "chunk":
            arrays.setdefault(m.chunk.array, bytearray()).extend(m.chunk.data)
        else:
            verts = np.frombuffer(bytes(arrays[pb.ARRAY_VERTICES]), np.float32).reshape(-1, 3)
            if h.has_topology:
                indices = np.frombuffer(bytes(arrays[pb.ARRAY_INDICES]), np.uint32).reshape(-1, 3)
                flags = np.frombuffer(bytes(arrays[pb.ARRAY_FLAGS]), np.uint8)
            tris = verts[indices]  # T x 3 x 3 triangle corners
            print(f"frame {h.frame}: {len(verts)} vertices, {len(tris)} triangles "
                  f"({int(flags.sum())} fracture), {h.broken_total} bonds broken")
    stub.CloseSession(pb.CloseSessionRequest(), metadata=md)


if __name__ == "__main__":
    main()
