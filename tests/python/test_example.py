"""client/python/examples/numpy_sim.py runs and its bar splits (a short run)."""
import os
import re
import subprocess
import sys
import unittest

from support import ROOT, SERVER, shardmesh


class ExampleTest(unittest.TestCase):
    def test_numpy_sim(self):
        pkg = os.path.dirname(os.path.dirname(os.path.abspath(shardmesh.__file__)))
        env = dict(os.environ, PYTHONPATH=pkg, SHARDMESH_SERVER=SERVER)
        p = subprocess.run([sys.executable, os.path.join(ROOT, "client", "python", "examples", "numpy_sim.py"),
                            "--frames", "12"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=300)
        out = p.stdout.decode()
        self.assertEqual(p.returncode, 0, out)
        frames = re.findall(r"^frame +(\d+): +(\d+) triangles \( *(\d+) fracture\)", out, re.M)
        self.assertEqual([int(f[0]) for f in frames], list(range(12)))
        self.assertEqual(int(frames[0][2]), 0)
        self.assertGreater(int(frames[-1][2]), 0, out)


if __name__ == "__main__":
    unittest.main()
