#!/usr/bin/env python3
"""Generate studio.hdr: a 128 x 64 lat-long HDR studio environment (own design).

Format: Radiance RGBE, header "#?RADIANCE / FORMAT=32-bit_rle_rgbe / (blank) /
-Y 64 +X 128", then flat (non-RLE) RGBE pixels, top row first.
Convention (same as src/envmap): row j has theta = pi (j + 0.5) / 64 (row 0 =
zenith), column i has phi = 2 pi (i + 0.5) / 128, and the texel centre looks
along d = (sin(theta) sin(phi), cos(theta), -sin(theta) cos(phi)); so phi = 0
is -Z, phi = 90 deg is +X, phi = 180 deg is +Z, phi = 270 deg is -X.

Content (linear radiance, RGB):
  * sky (theta < 90 deg): blue-grey, luminance-ish 0.30 at zenith -> 0.15 at horizon
  * ground (theta > 90 deg): 0.05 grey
  * softbox A, warm white (50, 42.5, 32.5): columns 19..22, rows 18..20
  * softbox B, cool white (37.5, 44, 50):  columns 70..72, rows 22..26
  * spot, white (2000, 2000, 2000): column 106, row 10 (one texel)
The light radiances are exactly representable in RGBE, so they round-trip.

Deterministic, standard library only.  Run:  python3 make_studio_hdr.py
The file is decoded again afterwards and checked (max relative error < 1 % on
every component of every bright texel).
"""
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
W, H = 128, 64
HEADER = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (H, W)

SKY_TINT = (0.85, 0.95, 1.15)       # blue-grey, multiplies the gradient value
GROUND = (0.05, 0.05, 0.05)
# (name, columns i0..i1, rows j0..j1 inclusive, rgb radiance)
LIGHTS = [
    ("softbox A (warm)", (19, 22), (18, 20), (50.0, 42.5, 32.5)),
    ("softbox B (cool)", (70, 72), (22, 26), (37.5, 44.0, 50.0)),
    ("spot", (106, 106), (10, 10), (2000.0, 2000.0, 2000.0)),
]

def theta_of(j): return math.pi * (j + 0.5) / H
def phi_of(i): return 2.0 * math.pi * (i + 0.5) / W
def direction(phi, theta):
    st = math.sin(theta)
    return (st * math.sin(phi), math.cos(theta), -st * math.cos(phi))

def radiance(i, j):
    for _, (i0, i1), (j0, j1), rgb in LIGHTS:
        if i0 <= i <= i1 and j0 <= j <= j1:
            return rgb
    ct = math.cos(theta_of(j))
    if ct > 0.0:                                  # above the horizon
        g = 0.15 + 0.15 * ct                      # 0.30 zenith -> 0.15 horizon
        return tuple(g * t for t in SKY_TINT)
    return GROUND

# ---------------------------------------------------------------- RGBE
def float2rgbe(r, g, b):
    """Greg Ward's float2rgbe: shared exponent from frexp of the max component,
    mantissas = component * (frexp mantissa * 256 / max), truncated."""
    v = max(r, g, b)
    if v < 1e-32:
        return (0, 0, 0, 0)
    m, e = math.frexp(v)                          # v = m * 2^e, 0.5 <= m < 1
    s = m * 256.0 / v
    return (int(r * s), int(g * s), int(b * s), e + 128)

def rgbe2float(R, G, B, E):
    """Inverse (as in rgbe.c / the `image` crate): component * 2^(E - 136)."""
    if E == 0:
        return (0.0, 0.0, 0.0)
    f = math.ldexp(1.0, E - (128 + 8))
    return (R * f, G * f, B * f)

# ---------------------------------------------------------------- write / read
def write(path):
    rows = []
    for j in range(H):
        row = bytearray()
        for i in range(W):
            px = float2rgbe(*radiance(i, j))
            assert all(0 <= c <= 255 for c in px)
            # a flat file must never look run-length encoded to a reader:
            assert px[:3] != (1, 1, 1), "old-style RLE marker"
            if i == 0:
                assert not (px[0] == 2 and px[1] == 2 and px[2] < 128), "new-style RLE marker"
            row += bytes(px)
        rows.append(bytes(row))
    with open(path, "wb") as f:
        f.write(HEADER)
        for row in rows:
            f.write(row)

def read(path):
    data = open(path, "rb").read()
    pos, lines = 0, []
    while True:                                   # header up to the resolution line
        end = data.index(b"\n", pos)
        line = data[pos:end].decode("ascii")
        pos = end + 1
        lines.append(line)
        if line.startswith("-Y") or line.startswith("+Y"):
            break
    assert lines[0] == "#?RADIANCE"
    assert "FORMAT=32-bit_rle_rgbe" in lines
    tok = lines[-1].split()
    assert tok[0] == "-Y" and tok[2] == "+X", "expected top-to-bottom, left-to-right"
    h, w = int(tok[1]), int(tok[3])
    body = data[pos:]
    assert len(body) == w * h * 4, "flat RGBE body expected"
    img = []
    for j in range(h):
        row = []
        for i in range(w):
            o = 4 * (j * w + i)
            R, G, B, E = body[o:o + 4]
            if i == 0:
                assert not (R == 2 and G == 2 and B < 128)
            row.append(rgbe2float(R, G, B, E))
        img.append(row)
    return w, h, img

def main():
    path = os.path.join(HERE, "studio.hdr")
    write(path)
    w, h, img = read(path)
    assert (w, h) == (W, H)
    worst_bright, worst_all, n_bright = 0.0, 0.0, 0
    for j in range(H):
        for i in range(W):
            ref, got = radiance(i, j), img[j][i]
            err = max(abs(g - r) / r for g, r in zip(got, ref))
            worst_all = max(worst_all, err)
            if max(ref) >= 1.0:
                n_bright += 1
                worst_bright = max(worst_bright, err)
    assert worst_bright < 0.01, worst_bright
    print("studio.hdr: %d x %d, %d bytes" % (W, H, os.path.getsize(path)))
    print("round trip: %d bright texels, max rel. error %.3g; all texels %.3g"
          % (n_bright, worst_bright, worst_all))
    for name, (i0, i1), (j0, j1), rgb in LIGHTS:
        pc = 0.5 * (phi_of(i0) + phi_of(i1))
        tc = 0.5 * (theta_of(j0) + theta_of(j1))
        d = direction(pc, tc)
        print("%-17s rgb %s  cols %d-%d rows %d-%d  phi %.2f deg (%.2f..%.2f)  "
              "theta %.2f deg (%.2f..%.2f)  dir (%.3f, %.3f, %.3f)"
              % (name, rgb, i0, i1, j0, j1, math.degrees(pc),
                 360.0 * i0 / W, 360.0 * (i1 + 1) / W, math.degrees(tc),
                 180.0 * j0 / H, 180.0 * (j1 + 1) / H, *d))

if __name__ == "__main__":
    sys.exit(main())
