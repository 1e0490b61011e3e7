#!/usr/bin/python3
"""Opens a shardmesh VTP series (frame.pvd) in ParaView (Debian python3-paraview, headless) and
checks, at the first and the last time step, that the points and triangles are those the .vtp
file announces, and that the point arrays owner, piece, rest, Normals, velocity and the cell
array interior come in with the right sizes and components.

    /usr/bin/python3 tests/tools/paraview_check.py DIR

Exit status 0 when every check passes; prints what it read.
"""
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def announced(vtp):
    """(points, polys) from the .vtp's Piece element (the file's own counts)."""
    head = vtp.read_bytes().split(b"<AppendedData", 1)[0].decode()
    m = re.search(r'<Piece NumberOfPoints="(\d+)"[^>]*NumberOfPolys="(\d+)"', head)
    return int(m.group(1)), int(m.group(2))


def main():
    folder = Path(sys.argv[1])
    pvd = folder / "frame.pvd"
    sets = ET.parse(pvd).getroot().findall(".//DataSet")
    if len(sets) < 2:
        print(f"{pvd}: {len(sets)} time steps, need at least 2")
        return 1
    from paraview import servermanager
    from paraview.simple import OpenDataFile, UpdatePipeline
    reader = OpenDataFile(str(pvd))
    times = list(reader.TimestepValues)
    if len(times) != len(sets):
        print(f"ParaView sees {len(times)} time steps, the .pvd lists {len(sets)}")
        return 1
    failures = 0
    for entry, t in ((sets[0], times[0]), (sets[-1], times[-1])):
        UpdatePipeline(time=t, proxy=reader)
        data = servermanager.Fetch(reader)
        block = data.GetBlock(0) if data.IsA("vtkMultiBlockDataSet") else data
        points, polys = announced(folder / entry.get("file"))
        got = (block.GetNumberOfPoints(), block.GetNumberOfCells())
        print(f"time {t}: {entry.get('file')}: {got[0]} points, {got[1]} triangles (file says {points}, {polys})")
        if got != (points, polys):
            failures += 1
        pd, cd = block.GetPointData(), block.GetCellData()
        for name, comps, where in (("owner", 1, pd), ("piece", 1, pd), ("rest", 3, pd), ("Normals", 3, pd),
                                   ("velocity", 3, pd), ("interior", 1, cd)):
            a = where.GetArray(name)
            n = points if where is pd else polys
            ok = a is not None and a.GetNumberOfComponents() == comps and a.GetNumberOfTuples() == n
            print(f"  {name}: {'ok' if ok else 'MISSING or wrong size'}")
            failures += 0 if ok else 1
        piece = pd.GetArray("piece")
        if piece is not None and piece.GetNumberOfTuples() > 0:
            lo, hi = piece.GetRange()
            print(f"  piece ids {lo:.0f}..{hi:.0f}")
            if lo < 0:
                failures += 1
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
