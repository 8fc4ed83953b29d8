#!/usr/bin/env python3
"""Generate church.obj / church.mtl: a small church-like test model (own design).

Conventions: right-handed, +Y up, metres, building stands on y = 0 (no ground
plane -- the scene supplies one), nave along Z, bell tower at the +Z front.
Every part is a union of closed, outward-facing (counter-clockwise seen from
outside) triangle meshes. Positions only (no vn/vt): the renderer uses flat
normals. Separate solids inside a part never share vertices, and solids that
touch are made to overlap slightly so no two faces are coincident.

Deterministic, standard library only.  Run:  python3 make_church.py
After writing, the OBJ is parsed back and checked: triangles only, no
degenerate triangles, every part closed and consistently oriented (each
undirected edge used by exactly two triangles, once in each direction) and
every part (and every solid) has positive signed volume.
"""
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))

# ---------------------------------------------------------------- vectors
def add(a, b): return (a[0] + b[0], a[1] + b[1], a[2] + b[2])
def sub(a, b): return (a[0] - b[0], a[1] - b[1], a[2] - b[2])
def mul(a, s): return (a[0] * s, a[1] * s, a[2] * s)
def dot(a, b): return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
NX, NZ = (-1.0, 0.0, 0.0), (0.0, 0.0, -1.0)

# ---------------------------------------------------------------- 2D polygons
def area2d(poly):
    return 0.5 * sum(poly[i][0] * poly[(i + 1) % len(poly)][1]
                     - poly[(i + 1) % len(poly)][0] * poly[i][1] for i in range(len(poly)))

def _cross2(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

def _in_tri(p, a, b, c):
    eps = 1e-12
    return (_cross2(a, b, p) >= -eps and _cross2(b, c, p) >= -eps and _cross2(c, a, p) >= -eps)

def triangulate(poly):
    """Ear clipping of a simple CCW polygon -> list of CCW index triples."""
    assert area2d(poly) > 0, "polygon must be counter-clockwise"
    idx = list(range(len(poly)))
    tris = []
    while len(idx) > 3:
        n = len(idx)
        for k in range(n):
            ia, ib, ic = idx[(k - 1) % n], idx[k], idx[(k + 1) % n]
            a, b, c = poly[ia], poly[ib], poly[ic]
            if _cross2(a, b, c) <= 1e-12:
                continue  # reflex or flat corner: not an ear
            if any(_in_tri(poly[j], a, b, c) for j in idx if j not in (ia, ib, ic)):
                continue
            tris.append((ia, ib, ic))
            del idx[k]
            break
        else:
            raise RuntimeError("ear clipping failed (polygon not simple?)")
    tris.append(tuple(idx))
    # the triangles must tile the polygon exactly
    tot = sum(_cross2(poly[a], poly[b], poly[c]) * 0.5 for a, b, c in tris)
    assert abs(tot - area2d(poly)) < 1e-9
    return tris

# ---------------------------------------------------------------- solids
class Solid:
    """One closed triangle mesh: own vertex list, CCW-outward triangles."""
    def __init__(self, verts, tris):
        self.verts, self.tris = verts, tris

def extrude(poly, origin, U, V, depth):
    """Prism from a simple CCW polygon in the (U, V) plane at `origin`,
    swept `depth` along W = U x V.  Outward-facing."""
    W = cross(U, V)
    n = len(poly)
    def P(p, w):
        return add(add(add(origin, mul(U, p[0])), mul(V, p[1])), mul(W, w))
    verts = [P(p, 0.0) for p in poly] + [P(p, depth) for p in poly]
    tris = []
    for a, b, c in triangulate(poly):
        tris.append((n + a, n + b, n + c))   # cap at w = depth, faces +W
        tris.append((c, b, a))               # cap at w = 0, faces -W
    for i in range(n):
        j = (i + 1) % n
        tris.append((i, j, n + j))
        tris.append((i, n + j, n + i))
    return Solid(verts, tris)

def box(x0, x1, y0, y1, z0, z1):
    # polygon in (u = z, v = x) swept along +y  (Z x X = Y)
    poly = [(z0, x0), (z1, x0), (z1, x1), (z0, x1)]
    return extrude(poly, (0.0, y0, 0.0), Z, X, y1 - y0)

def vprism(poly_xz, y0, y1):
    """Vertical prism from a CCW polygon given as (x, z) seen from +Y."""
    # seen from +Y, (x, z) axes: CCW means x->(-z); use u = x, v = -z (X x -Z = Y)
    poly = [(x, -z) for x, z in poly_xz]
    return extrude(poly, (0.0, y0, 0.0), X, NZ, y1 - y0)

def octagon_column(cx, cz, width, y0, y1):
    r = 0.5 * width / math.cos(math.pi / 8)      # circumradius for given across-flats
    pts = []
    for k in range(8):
        a = math.pi / 8 + k * math.pi / 4        # flats face +-X, +-Z
        pts.append((cx + r * math.cos(a), cz - r * math.sin(a)))
    return vprism(pts, y0, y1)

def pyramid(cx, cz, half, y0, apex_y):
    b = [(cx - half, y0, cz - half), (cx + half, y0, cz - half),
         (cx + half, y0, cz + half), (cx - half, y0, cz + half)]
    verts = b + [(cx, apex_y, cz)]
    # base corners go counter-clockwise seen from -Y (below)
    tris = [(0, 1, 2), (0, 2, 3)]
    for i in range(4):
        j = (i + 1) % 4
        tris.append((j, i, 4))
    return Solid(verts, tris)

def arch_panel_poly(width, height, half_open, spring, segs=12):
    """'Wall with arched doorway open at the bottom' as one simple CCW polygon
    (u along the wall, v up)."""
    c = 0.5 * width
    poly = [(0.0, 0.0), (c - half_open, 0.0)]
    for k in range(segs + 1):                    # up the left jamb, over the arch
        a = math.pi - math.pi * k / segs
        poly.append((c + half_open * math.cos(a), spring + half_open * math.sin(a)))
    poly += [(c + half_open, 0.0), (width, 0.0), (width, height), (0.0, height)]
    return poly

# ---------------------------------------------------------------- the model
def build():
    parts = []   # (name, material, [Solid])

    # Nave: walls 4 m high, gable ends rising to a 6 m ridge, x in [-2.3, 2.3], z in [-5, 3].
    HW, WALL, RIDGE, NZ0, NZ1 = 2.3, 4.0, 6.0, -5.0, 3.0
    house = [(-HW, 0.0), (HW, 0.0), (HW, WALL), (0.0, RIDGE), (-HW, WALL)]   # (x, y), CCW seen from +Z
    nave = extrude(house, (0.0, 0.0, NZ0), X, Y, NZ1 - NZ0)   # swept along X x Y = +Z
    parts.append(("nave", "walls", [nave]))

    # Roof: pitched shell 0.18 m thick, underside 5 cm below the gable line,
    # overhanging 0.35 m at the eaves and 0.3 m at both gable ends.
    slope = (RIDGE - WALL) / HW
    sink, thick, eave = 0.05, 0.18, HW + 0.35
    tv = thick * math.sqrt(1.0 + slope * slope)        # vertical thickness
    yb = lambda x: RIDGE - sink - slope * abs(x)
    shell = [(-eave, yb(eave)), (0.0, RIDGE - sink), (eave, yb(eave)),
             (eave, yb(eave) + tv), (0.0, RIDGE - sink + tv), (-eave, yb(eave) + tv)]
    RZ0, RZ1 = NZ0 - 0.3, NZ1 + 0.3
    roof = extrude(shell, (0.0, 0.0, RZ0), X, Y, RZ1 - RZ0)
    parts.append(("roof", "roof", [roof]))

    # Bell tower at the +Z front: 2 x 2 m shaft to 6.6 m, open arcaded belfry
    # (four arched panels) to 8.55 m, cornice slab 8.5..8.8 m.
    TZ0, TZ1, TH = 2.9, 4.9, 1.0          # shaft overlaps the nave by 0.1 m
    TCZ = 0.5 * (TZ0 + TZ1)
    SHAFT, B0, B1 = 6.6, 6.55, 8.55
    tower_walls = [box(-TH, TH, 0.0, SHAFT, TZ0, TZ1)]
    T, OPEN, SPRING = 0.25, 0.45, 1.2
    FW = 2 * TH + 0.04                    # front/back panels stand 2 cm proud
    fz1 = TZ1 + 0.02                      # front panel outer face
    bz0 = TZ0 - 0.02                      # back panel outer face
    sx = TH + 0.01                        # side panels' outer face (1 cm proud)
    sz0, sz1 = bz0 + T - 0.1, fz1 - T + 0.1   # side panels run 0.1 m into front/back
    front = arch_panel_poly(FW, B1 - B0, OPEN, SPRING)
    sidep = arch_panel_poly(sz1 - sz0, B1 - B0, OPEN, SPRING)
    belfry = [
        extrude(front, (-FW / 2, B0, fz1 - T), X, Y, T),                 # +Z face
        extrude(front, (FW / 2, B0, bz0 + T), NX, Y, T),                 # -Z face
        extrude(sidep, (sx - T, B0, sz1), NZ, Y, T),                     # +X face
        extrude(sidep, (-sx + T, B0, sz0), Z, Y, T),                     # -X face
    ]
    cornice = [box(-TH - 0.12, TH + 0.12, 8.5, 8.8, TCZ - TH - 0.12, TCZ + TH + 0.12)]
    parts.append(("tower", "walls", tower_walls))
    parts.append(("tower", "stone", belfry + cornice))

    # Spire: square pyramid, base (embedded in the cornice) 2.1 x 2.1 m, apex 11.8 m.
    parts.append(("spire", "roof", [pyramid(0.0, TCZ, 1.05, 8.75, 11.8)]))

    # Colonnade on the +X side: 5 octagonal columns (0.4 m across flats), centres
    # 1 m outside the wall, with square plinths and capitals.
    cols = []
    CX = HW + 1.0
    for cz in (-4.0, -2.5, -1.0, 0.5, 2.0):
        cols.append(box(CX - 0.28, CX + 0.28, 0.0, 0.15, cz - 0.28, cz + 0.28))
        cols.append(octagon_column(CX, cz, 0.4, 0.1, 2.9))
        cols.append(box(CX - 0.28, CX + 0.28, 2.85, 3.05, cz - 0.28, cz + 0.28))
    parts.append(("columns", "stone", cols))

    # Porch roof: flat slab 3.0..3.2 m, running 0.1 m into the nave wall.
    parts.append(("porch", "stone", [box(HW - 0.1, CX + 0.3, 3.0, 3.2, -4.5, 2.5)]))
    return parts

# ---------------------------------------------------------------- output
def fmt(v):
    s = "%.6f" % v
    s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s

def write(parts, obj_path, mtl_path):
    with open(mtl_path, "w", newline="\n") as f:
        f.write("# church.mtl -- generated by make_church.py\n")
        for name, kd in (("walls", (0.75, 0.72, 0.65)), ("roof", (0.55, 0.25, 0.2)),
                         ("stone", (0.6, 0.6, 0.6))):
            f.write("\nnewmtl %s\nKd %s\nKs 0 0 0\nillum 1\n" % (name, " ".join(fmt(c) for c in kd)))
    lines = ["# church.obj -- generated by make_church.py (right-handed, +Y up, metres)",
             "mtllib church.mtl"]
    base = 1
    cur_obj = None
    for name, mat, solids in parts:
        if name != cur_obj:
            lines.append("o %s" % name)
            cur_obj = name
        lines.append("usemtl %s" % mat)
        for s in solids:
            for v in s.verts:
                lines.append("v %s %s %s" % tuple(fmt(c) for c in v))
            for t in s.tris:
                lines.append("f %d %d %d" % tuple(base + i for i in t))
            base += len(s.verts)
    with open(obj_path, "w", newline="\n") as f:
        f.write("\n".join(lines) + "\n")

# ---------------------------------------------------------------- checks (on the written file)
def read_obj(path):
    verts, parts, cur = [], {}, None
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t or t[0].startswith("#"):
                continue
            if t[0] == "v":
                assert len(t) == 4
                verts.append(tuple(float(c) for c in t[1:]))
            elif t[0] == "o":
                cur = t[1]
                parts.setdefault(cur, [])
            elif t[0] == "f":
                assert len(t) == 4, "triangles only"
                assert all("/" not in c for c in t[1:]), "positions only"
                parts[cur].append(tuple(int(c) - 1 for c in t[1:]))
            else:
                assert t[0] in ("mtllib", "usemtl"), "unexpected OBJ statement %r" % t[0]
    return verts, parts

def check(path):
    verts, parts = read_obj(path)
    key = lambda i: verts[i]           # edges compared by *position*, not index
    total = 0
    for name, tris in parts.items():
        directed = {}
        vol = 0.0
        for a, b, c in tris:
            pa, pb, pc = verts[a], verts[b], verts[c]
            area = 0.5 * math.sqrt(dot(*(2 * [cross(sub(pb, pa), sub(pc, pa))])))
            assert area > 1e-6, "degenerate triangle in %s" % name
            vol += dot(pa, cross(pb, pc)) / 6.0
            for e in ((a, b), (b, c), (c, a)):
                k = (key(e[0]), key(e[1]))
                directed[k] = directed.get(k, 0) + 1
        undirected = {}
        for (p, q), n in directed.items():
            assert n == 1, "directed edge used twice in %s (inconsistent winding)" % name
            assert directed.get((q, p), 0) == 1, "open / non-manifold edge in %s" % name
            k = (min(p, q), max(p, q))
            undirected[k] = undirected.get(k, 0) + n
        assert all(n == 2 for n in undirected.values()), "edge not shared by exactly 2 in %s" % name
        assert vol > 0.0, "part %s has non-positive volume (inward winding)" % name
        print("  %-8s %4d triangles  closed  volume %7.3f m^3" % (name, len(tris), vol))
        total += len(tris)
    lo = [min(v[k] for v in verts) for k in range(3)]
    hi = [max(v[k] for v in verts) for k in range(3)]
    return total, lo, hi

def main():
    parts = build()
    for name, _, solids in parts:
        for s in solids:           # every individual solid must also be outward
            vol = sum(dot(s.verts[a], cross(s.verts[b], s.verts[c])) for a, b, c in s.tris) / 6
            assert vol > 0, name
    obj, mtl = os.path.join(HERE, "church.obj"), os.path.join(HERE, "church.mtl")
    write(parts, obj, mtl)
    total, lo, hi = check(obj)
    assert total < 2000
    assert lo[1] == 0.0
    print("church.obj: %d triangles" % total)
    print("bounding box: x [%.3f, %.3f]  y [%.3f, %.3f]  z [%.3f, %.3f]"
          % (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))

if __name__ == "__main__":
    sys.exit(main())
