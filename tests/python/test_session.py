"""The shardmesh Python package against a real shardmesh-server (a child process on loopback)."""
import os
import tempfile
import time
import unittest

import grpc
import numpy as np

from support import block, components, shardmesh, split_frames, start_server

server = None


def setUpModule():
    global server
    server = start_server()


def tearDownModule():
    if server is not None:
        assert server.close() == 0, "the server did not shut down cleanly"


class SessionTest(unittest.TestCase):
    def setUp(self):
        self.rest = block()
        self.frames = split_frames(self.rest)

    def test_shapes_dtypes_and_closed_surface_on_every_frame(self):
        N = len(self.rest)
        with shardmesh.Session(server, self.rest, break_stretch=0.1, label="python test") as s:
            self.assertEqual(s.num_particles, N)
            self.assertGreater(s.num_tets, 0)
            prev = None
            for k, x in enumerate(self.frames):
                r = s.frame(x)
                self.assertEqual(r.frame, k)
                V, T = r.num_vertices, r.num_triangles
                self.assertGreater(T, 0)
                self.assertEqual((r.vertices.shape, r.vertices.dtype), ((V, 3), np.float32))
                self.assertEqual((r.indices.shape, r.indices.dtype), ((T, 3), np.int32))
                self.assertEqual((r.normals.shape, r.normals.dtype), ((V, 3), np.float32))
                self.assertEqual((r.interior.shape, r.interior.dtype), ((T,), np.bool_))
                self.assertEqual((r.owner.shape, r.owner.dtype), ((V,), np.int32))
                self.assertTrue(0 <= r.indices.min() and r.indices.max() < V)
                self.assertTrue(0 <= r.owner.min() and r.owner.max() < N)
                np.testing.assert_allclose(np.linalg.norm(r.normals, axis=1), 1, atol=1e-3)
                self.assertTrue(np.isfinite(r.vertices).all())
                # rest only when asked for; piece ids from the server; velocity from the frame before.
                self.assertIsNone(r.rest)
                self.assertEqual((r.piece.shape, r.piece.dtype), ((V,), np.int32))
                self.assertEqual((r.velocity.shape, r.velocity.dtype), ((V, 3), np.float32))
                if prev is None:
                    self.assertFalse(r.velocity.any())
                else:
                    n = len(prev.vertices)  # append-only ids: the vertices the frame before had
                    np.testing.assert_allclose(r.velocity[:n], r.vertices[:n] - prev.vertices, atol=1e-6)
                    self.assertFalse(r.velocity[n:].any())
                prev = r
                self.assertIn("vertices", r.arrays)
                # Closed: every edge in exactly two triangles, used once in each direction.
                c = r.closure()
                self.assertTrue(c.two_manifold, f"frame {k}: {c}")
                self.assertEqual(r.triangles().shape, (T, 3, 3))
            # Before the halves move: one piece, no fracture; at the end two pieces.
            self.assertGreater(r.broken_total, 0)
            self.assertGreater(int(r.interior.sum()), 0)
            self.assertEqual(components(r.indices, r.num_vertices), 2)
            self.assertEqual(len(set(r.piece.tolist())), 2)  # the server's pieces: the two halves
            self.assertIn("topology", r.times)
            info = s.info()
            self.assertEqual(info.next_frame, len(self.frames))

    def test_first_frames_are_intact(self):
        with shardmesh.Session(server, self.rest, break_stretch=0.1) as s:
            r = s.frame(self.frames[0])
            self.assertEqual((r.broken_total, int(r.interior.sum())), (0, 0))
            self.assertEqual(components(r.indices, r.num_vertices), 1)
            self.assertTrue(r.has_topology)
            r1 = s.frame(self.frames[1])
            self.assertFalse(r1.has_topology)  # unchanged topology: reused, read-only
            self.assertIs(r1.indices, r.indices)
            self.assertFalse(r1.indices.flags.writeable)

    def test_bad_input_raises_invalid_argument_and_the_session_keeps_working(self):
        with shardmesh.Session(server, self.rest, break_stretch=0.1) as s, \
                shardmesh.Session(server, self.rest, break_stretch=0.1) as ref:
            for x in self.frames[:3]:
                s.frame(x)
                ref.frame(x)
            bad = self.frames[3].copy()
            bad[17, 1] = np.nan
            with self.assertRaises(shardmesh.InvalidArgument) as cm:
                s.frame(bad)
            e = cm.exception
            self.assertIsInstance(e, shardmesh.Error)
            self.assertEqual(e.code, grpc.StatusCode.INVALID_ARGUMENT)
            self.assertEqual(e.code_name, "INVALID_ARGUMENT")
            self.assertIn("particle 17", e.message)
            self.assertIn("not finite", e.message)
            with self.assertRaises(shardmesh.Error) as cm:
                s.frame(self.frames[3][:-1])  # one particle short
            self.assertEqual(cm.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
            self.assertIn("num_positions", cm.exception.message)
            inf = self.frames[3].copy()
            inf[0, 0] = np.inf
            with self.assertRaises(shardmesh.InvalidArgument):
                s.frame(inf)
            # Wrong shape: refused before anything is sent, same exception type.
            with self.assertRaises(shardmesh.InvalidArgument):
                s.frame(self.frames[3].reshape(-1))
            # Bond ids out of range.
            with self.assertRaises(shardmesh.InvalidArgument):
                s.frame(self.frames[3], newly_broken=[10 ** 8])
            # The session is as it was: same frame numbers, same surfaces as a session that
            # never saw the bad frames.
            self.assertEqual(s.info().next_frame, 3)
            for k, x in enumerate(self.frames[3:], start=3):
                r, q = s.frame(x), ref.frame(x)
                self.assertEqual(r.frame, k)
                np.testing.assert_array_equal(r.indices, q.indices)
                np.testing.assert_allclose(r.vertices, q.vertices, atol=1e-6)
                self.assertTrue(r.closure().closed)

    def test_resume_after_a_forced_reconnect(self):
        with shardmesh.Session(server, self.rest, break_stretch=0.1) as ref:
            expected = [ref.frame(x) for x in self.frames]
        with shardmesh.Session(server, self.rest, break_stretch=0.1) as s:
            got = [s.frame(self.frames[0]), s.frame(self.frames[1])]
            # The server served frame 2, but the stream drops before its surface arrives: the new
            # stream resumes after frame 1 and the server sends surface 2 again from its buffer.
            s.submit(self.frames[2])
            for _ in range(500):
                if s.info().stats.frames >= 3:
                    break
                time.sleep(0.01)
            self.assertEqual(s.info().stats.frames, 3)
            s.drop_stream()
            got.append(s.result(timeout=30))
            self.assertEqual(s.info().stats.frames, 3, "frame 2 must not have been run twice")
            # A drop right after sending: whatever the server accepted is resent, the rest sent again.
            s.submit(self.frames[3])
            s.drop_stream()
            got.append(s.result(timeout=30))
            # A reconnect between frames, then pipelined frames with a drop in the middle.
            s.reconnect()
            for x in self.frames[4:6]:
                s.submit(x)
            s.drop_stream()
            got += [s.result(timeout=30), s.result(timeout=30)]
            got += list(s.frames(self.frames[6:], window=2))
            self.assertEqual([g.frame for g in got], list(range(len(self.frames))))
            self.assertEqual(s.last_received, len(self.frames) - 1)
            self.assertEqual(s.info().stats.frames, len(self.frames))
            for g, e in zip(got, expected):
                np.testing.assert_array_equal(g.indices, e.indices)
                np.testing.assert_allclose(g.vertices, e.vertices, atol=1e-6)
                self.assertTrue(g.closure().two_manifold)

    def test_attach_and_recover_the_surfaces_a_crashed_client_lost(self):
        with shardmesh.Session(server, self.rest, break_stretch=0.1) as s:
            first = [s.frame(x) for x in self.frames[:5]]
            s.drop_stream()
            # Another client (e.g. the restarted one) holds surfaces up to frame 2.
            other = shardmesh.Session.attach(server, s.id, s.token, last_received=2)
            try:
                rec = other.recover()
                self.assertEqual([r.frame for r in rec], [3, 4])
                for r, f in zip(rec, first[3:]):
                    np.testing.assert_allclose(r.vertices, f.vertices, atol=1e-6)
                self.assertEqual(other.frame(self.frames[5]).frame, 5)
            finally:
                other.close(delete=False)

    def test_pipelined_frames_match_one_at_a_time(self):
        with shardmesh.Session(server, self.rest, break_stretch=0.1) as a, \
                shardmesh.Session(server, self.rest, break_stretch=0.1) as b:
            one = [a.frame(x) for x in self.frames]
            many = list(b.frames(self.frames, window=4))
            self.assertEqual([r.frame for r in many], list(range(len(self.frames))))
            for p, q in zip(one, many):
                np.testing.assert_array_equal(p.indices, q.indices)
                np.testing.assert_allclose(p.vertices, q.vertices, atol=1e-6)

    def test_moved_only_frames_and_bonds_sent_by_the_client(self):
        N = len(self.rest)
        with shardmesh.Session(server, self.rest, break_stretch=0.1) as s:
            s.frame(self.frames[0])
            upper = np.flatnonzero(self.rest[:, 2] > self.rest[:, 2].max() / 2)
            r = s.frame(self.frames[-1][upper], ids=upper)
            self.assertGreater(r.broken_total, 0)
            self.assertEqual(components(r.indices, r.num_vertices), 2)
            self.assertTrue(r.closure().two_manifold)
            self.assertEqual(r.owner.max() < N, True)

    def test_explicit_tets_and_bonds_broken_by_the_client(self):
        # A lattice cut into tets (6 per cube, Freudenthal), bonds = the tet edges; the client
        # breaks the bonds across the middle itself (no inference).
        import itertools
        n = 5
        g = np.arange(n, dtype=np.float64)
        rest = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        vid = lambda i, j, k: (i * n + j) * n + k  # noqa: E731
        tets = []
        for c in itertools.product(range(n - 1), repeat=3):
            for perm in itertools.permutations(range(3)):
                p = list(c)
                t = [vid(*p)]
                for a in perm:
                    p[a] += 1
                    t.append(vid(*p))
                tets.append(t)
        tets = np.array(tets)
        e = np.concatenate([tets[:, [a, b]] for a, b in itertools.combinations(range(4), 2)])
        bonds = np.unique(np.sort(e, 1), axis=0)
        upper = rest[:, 2] > 2
        across = np.flatnonzero(upper[bonds[:, 0]] != upper[bonds[:, 1]])
        with shardmesh.Session(server, rest, tets, bonds) as s:
            self.assertEqual(s.num_tets, len(tets))
            r = s.frame(rest)
            self.assertEqual((r.broken_total, int(r.interior.sum())), (0, 0))
            x = rest.copy()
            x[upper, 2] += 1.0
            r = s.frame(x, newly_broken=across)
            self.assertEqual(r.broken_total, len(across))
            self.assertEqual(components(r.indices, r.num_vertices), 2)
            self.assertTrue(r.closure().two_manifold)

    def test_options_soup_selection_and_rest(self):
        with shardmesh.Session(server, self.rest, break_stretch=0.1, output="soup", selection="interior",
                               send_rest=True) as s:
            r = s.frame(self.frames[0])
            self.assertEqual(r.num_triangles, 0)  # nothing broken yet: no fracture triangles
            r = s.frame(self.frames[-1])
            T = r.num_triangles
            self.assertGreater(T, 0)
            self.assertEqual(r.num_vertices, 3 * T)
            np.testing.assert_array_equal(r.indices, np.arange(3 * T).reshape(T, 3))
            self.assertTrue(r.interior.all())
            self.assertEqual(r.rest.shape, (3 * T, 3))

    def test_errors_carry_the_status_code(self):
        with self.assertRaises(shardmesh.InvalidArgument) as cm:
            shardmesh.Session(server, self.rest, break_stretch=-1)
        self.assertEqual(cm.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("break_stretch", cm.exception.message)
        with self.assertRaises(shardmesh.InvalidArgument):
            shardmesh.Session(server, self.rest[:, :2])
        with self.assertRaises(shardmesh.InvalidArgument):
            shardmesh.Session(server, self.rest, method="nope")
        with shardmesh.Session(server, self.rest) as s:
            bad = shardmesh.Session.attach(server, s.id, "not-the-token")
            with self.assertRaises(shardmesh.Unauthenticated) as cm:
                bad.frame(self.frames[0])
            self.assertEqual(cm.exception.code, grpc.StatusCode.UNAUTHENTICATED)
            bad.close(delete=False)
        gone = shardmesh.Session.attach(server, "s-no-such-session", "x")
        with self.assertRaises(shardmesh.NotFound):
            gone.info()
        gone.close(delete=False)
        with self.assertRaises(shardmesh.Unavailable):
            shardmesh.Session("127.0.0.1:1", self.rest, timeout=5)

    def test_server_lists_the_session(self):
        with shardmesh.Session(server, self.rest, label="listed") as s:
            ids = [i.session_id for i in shardmesh.list_sessions(server)]
            self.assertIn(s.id, ids)
            self.assertGreater(shardmesh.server_stats(server).info.max_chunk_bytes, 0)
        self.assertNotIn(s.id, [i.session_id for i in shardmesh.list_sessions(server)])

    def test_small_chunks(self):
        with shardmesh.Session(server, self.rest, break_stretch=0.1, chunk_bytes=1000) as s:
            r = s.frame(self.frames[-1])
            self.assertTrue(r.closure().two_manifold)


class LocalServerTest(unittest.TestCase):
    def test_a_session_with_no_server_starts_one_and_stops_it(self):
        rest = block(5)
        s = shardmesh.Session(None, rest, break_stretch=0.1)
        local = s.local_server
        self.assertTrue(local is not None and local.running)
        self.assertTrue(local.address.startswith("127.0.0.1:"))
        r = s.frame(rest)
        self.assertTrue(r.closure().two_manifold)
        s.close()
        self.assertFalse(local.running)
        self.assertEqual(local.process.returncode, 0)

    def test_context_manager_and_missing_binary(self):
        with start_server() as srv:
            port = srv.port
            self.assertGreater(port, 0)
        self.assertFalse(srv.running)
        with self.assertRaises(FileNotFoundError):
            shardmesh.LocalServer("/nonexistent/shardmesh-server")
        with self.assertRaises(shardmesh.Unavailable) as cm:
            shardmesh.LocalServer(os.environ["SHARDMESH_SERVER"], args=["--no-such-option"])
        self.assertIn("exited", cm.exception.message)


class SurfaceHelpersTest(unittest.TestCase):
    def test_closure(self):
        tet = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
        self.assertTrue(shardmesh.closure(tet).two_manifold)
        self.assertEqual(shardmesh.closure(tet[:3]).boundary, 3)
        flipped = tet.copy()
        flipped[0] = flipped[0, ::-1]
        self.assertFalse(shardmesh.closure(flipped).closed)
        twice = np.vstack([tet, tet + 4, [[0, 1, 2]], [[0, 2, 1]]])
        self.assertTrue(shardmesh.closure(twice).closed)

    def test_arrays_by_name_and_unknown_arrays(self):
        from shardmesh.surface import array_name, decode_array
        self.assertEqual(array_name("ARRAY_VERTICES"), "vertices")
        v = decode_array("something_new", np.zeros((5, 3), np.float32).tobytes(), 5, 2)
        self.assertEqual((v.shape, v.dtype), ((5, 3), np.float32))
        p = decode_array("piece", np.arange(2, dtype=np.int32).tobytes(), 5, 2)  # per triangle
        self.assertEqual(p.tolist(), [0, 1])
        # Every ArrayId of the proto has a name the surface would use.
        for name in shardmesh.pb.ArrayId.keys():
            self.assertTrue(array_name(name).islower())

    def test_write_mesh(self):
        v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
        f = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]], np.int32)
        with tempfile.TemporaryDirectory() as d:
            shardmesh.write_mesh(os.path.join(d, "t.ply"), v, f, v)
            with open(os.path.join(d, "t.ply"), "rb") as fh:
                data = fh.read()
            head, body = data.split(b"end_header\n")
            self.assertIn(b"element vertex 4", head)
            self.assertIn(b"element face 4", head)
            self.assertEqual(len(body), 4 * 24 + 4 * 13)
            shardmesh.write_mesh(os.path.join(d, "t.obj"), v, f)
            with open(os.path.join(d, "t.obj")) as fh:
                lines = fh.read().splitlines()
            self.assertEqual(sum(l.startswith("f ") for l in lines), 4)


if __name__ == "__main__":
    unittest.main()
