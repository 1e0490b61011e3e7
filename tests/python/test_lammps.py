"""A live LAMMPS PERI run streamed to shardmesh-server (shardmesh.lammps).

The run: LAMMPS' peridynamic target (examples/peri: a cylinder of 1062 particles, PMB bonds
with critical stretch 0.0005) hit by a spherical indenter moving at 100 m/s, 1000 steps, a
frame every 100 steps (11 frames with the first). The server builds the rest mesh by
Delaunay and infers the breaks from the positions (break_stretch 0.0005).

Needs the lammps Python module (Debian 12: python3-lammps, liblammps-dev for liblammps.so,
both in scripts/packages.txt); skipped with the reason when it cannot be loaded.
"""
import os
import shutil
import subprocess
import tempfile
import unittest

from support import SERVER, shardmesh, start_server

import shardmesh.lammps  # noqa: E402

PERI_SETUP = """
units           si
boundary        s s s
lattice         sc 0.0005
atom_style      peri
atom_modify     map array
neighbor        0.0010 bin
region          target cylinder y 0.0 0.0 0.0037 -0.0025 0.0 units box
create_box      1 target
create_atoms    1 region target
pair_style      peri/pmb
pair_coeff      * * 1.6863e22 0.0015001 0.0005 0.25
set             group all density 2200
set             group all volume 1.25e-10
velocity        all set 0.0 0.0 0.0 sum no units box
fix             F1 all nve
timestep        1.0e-7
variable        y0 equal 0.00293
variable        vy equal -100
variable        y equal "v_y0 + step*dt*v_vy"
fix             F2 all indent 1e17 sphere 0.0000 v_y 0.0000 0.0015 units box
thermo          500
"""

STEPS, EVERY, FRAMES = 1000, 100, 11


def _lammps_or_reason():
    try:
        import lammps
    except ImportError as e:
        return None, f"no lammps Python module ({e}); Debian: apt-get install python3-lammps liblammps-dev"
    try:
        lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    except Exception as e:  # e.g. OSError: liblammps.so: cannot open shared object file
        return None, f"the lammps module cannot load LAMMPS ({e}); Debian: apt-get install liblammps-dev"
    missing = [p for p in ("PERI",) if p not in lmp.installed_packages]
    lmp.close()
    if missing:
        return None, f"this LAMMPS lacks the {', '.join(missing)} package"
    return lammps, ""


lammps_module, SKIP_REASON = _lammps_or_reason()


@unittest.skipIf(lammps_module is None, SKIP_REASON)
class LammpsLiveTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = start_server()

    @classmethod
    def tearDownClass(cls):
        cls.server.close()

    def new_lammps(self):
        lmp = lammps_module.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        lmp.commands_string(PERI_SETUP)
        self.addCleanup(lmp.close)
        return lmp

    def check_surfaces(self, surfaces):
        self.assertEqual([s.frame for s in surfaces], list(range(FRAMES)))
        for s in surfaces:
            c = s.closure()
            # Closed on every frame: each directed edge matched by its opposite. Edges where
            # partial cracks meet (hinge fronts) may be in more than two triangles.
            self.assertTrue(c.closed, f"frame {s.frame}: {c}")
            self.assertEqual(c.boundary, 0, f"frame {s.frame}: {c}")
            self.assertGreater(s.num_triangles, 0)
        self.assertEqual(int(surfaces[0].interior.sum()), 0)
        self.assertGreater(int(surfaces[-1].interior.sum()), 0, "the projectile should fracture the target")
        self.assertGreater(surfaces[-1].broken_total, 0)

    def test_every_surface_arrives_during_the_run(self):
        lmp = self.new_lammps()
        live = shardmesh.lammps.LiveStream(lmp, self.server, every=EVERY, break_stretch=0.0005, window=1)
        with live:
            self.assertTrue(live.has_python, "Debian's LAMMPS has the PYTHON package (fix python/invoke)")
            live.run(STEPS)
            # Before the stream is finished: all surfaces are in, each received in the
            # callback of its own step, before LAMMPS went on.
            self.assertEqual(len(live.surfaces), FRAMES)
            self.assertEqual(live.steps, list(range(0, STEPS + 1, EVERY)))
            self.assertEqual(live.received_at, live.steps)
            self.assertEqual(live.session.pending, 0)
            self.assertEqual(lmp.extract_global("ntimestep"), STEPS)
        self.check_surfaces(live.surfaces)

    def test_stream_with_frames_in_flight_and_files(self):
        import shardmesh.lammps as sml
        lmp = self.new_lammps()
        with tempfile.TemporaryDirectory() as out:
            seen = []
            surfaces = sml.stream(lmp, STEPS, EVERY, self.server, break_stretch=0.0005, window=3, out_dir=out,
                                  on_surface=lambda s, step: seen.append((s.frame, step)))
            self.check_surfaces(surfaces)
            self.assertEqual(seen, [(k, k * EVERY) for k in range(FRAMES)])
            files = sorted(os.listdir(out))
            self.assertEqual(files, [f"frame_{k:05d}.ply" for k in range(FRAMES)])
            with open(os.path.join(out, files[-1]), "rb") as f:
                head = f.read(300).split(b"end_header")[0].decode()
            self.assertIn(f"element face {surfaces[-1].num_triangles}", head)

    def test_a_bad_option_raises_the_servers_error(self):
        lmp = self.new_lammps()
        with self.assertRaises(shardmesh.InvalidArgument) as cm:
            shardmesh.lammps.stream(lmp, STEPS, EVERY, self.server, break_stretch=-1)
        self.assertIn("break_stretch", cm.exception.message)
        self.assertEqual(lmp.extract_global("ntimestep"), 0)  # nothing ran

    @unittest.skipIf(shutil.which("lmp") is None, "no lmp program (Debian: apt-get install lammps)")
    def test_input_script_run_by_lmp(self):
        # The recipe of docs/python.md for `lmp -in in.file`, with a local server.
        script = PERI_SETUP + f'''
python          sm_start input 1 SELF format p here """
def sm_start(lmp):
    import shardmesh.lammps
    shardmesh.lammps.start(lmp, every={EVERY}, break_stretch=0.0005, out_dir="surfaces")
"""
python          sm_start invoke
run             {STEPS}
python          sm_finish input 1 SELF format p here """
def sm_finish(lmp):
    import shardmesh.lammps
    shardmesh.lammps.finish()
"""
python          sm_finish invoke
'''
        pkg = os.path.dirname(os.path.dirname(os.path.abspath(shardmesh.__file__)))
        env = dict(os.environ, PYTHONPATH=pkg + os.pathsep + os.environ.get("PYTHONPATH", ""), SHARDMESH_SERVER=SERVER)
        with tempfile.TemporaryDirectory() as d:
            with open(os.path.join(d, "in.live"), "w") as f:
                f.write(script)
            p = subprocess.run(["lmp", "-in", "in.live", "-log", "none", "-nocite"], cwd=d, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=300)
            out = p.stdout.decode("utf-8", "replace")
            self.assertEqual(p.returncode, 0, out[-3000:])
            self.assertIn(f"shardmesh: {FRAMES} surfaces received", out)
            files = sorted(os.listdir(os.path.join(d, "surfaces")))
            self.assertEqual(files, [f"frame_{k:05d}.ply" for k in range(FRAMES)])


if __name__ == "__main__":
    unittest.main()
