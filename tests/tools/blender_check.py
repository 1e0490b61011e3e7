"""Imports one frame of each of shardmesh's glb, PLY and OBJ outputs into Blender (Debian's
blender, headless) and checks them against the files: the triangles of the `boundary` and
`interior` parts, and the vertex count; prints which of owner, piece, rest and velocity the
importer kept as attributes (Blender 3.4 keeps none of the glTF custom attributes).

    blender -b --factory-startup --python-exit-code 1 --python tests/tools/blender_check.py -- GLB PLY OBJ

Debian 12's Blender 3.4 glTF importer calls numpy.bool, which numpy 1.24 removed: setting
`numpy.bool = bool` before the import is the workaround (docs/output-formats.md).
"""
import json
import struct
import sys

import numpy

if not hasattr(numpy, "bool"):
    numpy.bool = bool  # Blender 3.4's glTF importer (set_poly_smoothing) still uses it

import bpy  # noqa: E402


def glb_counts(path):
    """{mesh name: triangles}, and the vertex count, from the .glb's JSON chunk."""
    data = open(path, "rb").read()
    json_len = struct.unpack_from("<I", data, 12)[0]
    g = json.loads(data[20:20 + json_len])
    tris = {}
    verts = 0
    for mesh in g.get("meshes", []):
        p = mesh["primitives"][0]
        tris[mesh["name"]] = g["accessors"][p["indices"]]["count"] // 3
        verts = g["accessors"][p["attributes"]["POSITION"]]["count"]
    return tris, verts


def ply_counts(path):
    head = open(path, "rb").read(4096).split(b"end_header", 1)[0].decode()
    v = int(head.split("element vertex ")[1].split()[0])
    f = int(head.split("element face ")[1].split()[0])
    return v, f


def obj_counts(path):
    groups, group = {}, None
    for line in open(path):
        if line.startswith("g "):
            group = line.split()[1]
            groups[group] = 0
        elif line.startswith("f "):
            groups[group] += 1
    return groups


def clear():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def meshes():
    return {o.name.split(".")[0]: o.data for o in bpy.context.scene.objects if o.type == "MESH"}


def main(glb, ply, obj):
    failures = []

    clear()
    bpy.ops.import_scene.gltf(filepath=glb)
    want, verts = glb_counts(glb)
    got = meshes()
    for name, n in want.items():
        m = got.get(name)
        tris = sum(len(p.vertices) - 2 for p in m.polygons) if m else -1
        print(f"glb {name}: {tris} triangles (file {n}), {len(m.vertices) if m else -1} vertices (file {verts})")
        if tris != n or (m and len(m.vertices) > verts):
            failures.append(f"glb {name}")
        if m:
            kept = sorted(a.name for a in m.attributes if a.name.lstrip("_").lower() in ("owner", "piece", "rest", "velocity"))
            print(f"  attributes kept: {kept or 'none of owner, piece, rest, velocity'}")

    clear()
    bpy.ops.import_mesh.ply(filepath=ply)
    v, f = ply_counts(ply)
    m = next(iter(meshes().values()))
    print(f"ply: {len(m.vertices)} vertices (file {v}), {len(m.polygons)} faces (file {f})")
    if len(m.polygons) != f or len(m.vertices) > v:
        failures.append("ply")
    kept = sorted(a.name for a in m.attributes if a.name in ("owner", "piece", "rx", "vx"))
    print(f"  attributes kept: {kept or 'none of owner, piece, rest, velocity'}")

    clear()
    bpy.ops.wm.obj_import(filepath=obj) if hasattr(bpy.ops.wm, "obj_import") else bpy.ops.import_scene.obj(filepath=obj)
    want = obj_counts(obj)
    got = meshes()
    total = sum(len(m.polygons) for m in got.values())
    print(f"obj: groups {want}, objects {{{', '.join(f'{k}: {len(m.polygons)}' for k, m in got.items())}}}")
    if total != sum(want.values()):
        failures.append("obj")
    for name, n in want.items():
        if name in got and len(got[name].polygons) != n:
            failures.append(f"obj {name}")

    if failures:
        print("FAILED:", ", ".join(failures))
        sys.exit(1)
    print("ok")


main(*sys.argv[sys.argv.index("--") + 1:])
