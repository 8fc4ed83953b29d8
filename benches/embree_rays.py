"""Embree's rays per second on the triangles and rays `cargo bench --bench rays` wrote.

A measuring stick for benches/rays.rs, not a dependency: `pip install embreex numpy` into
a virtual environment and point DIBL_PYTHON at its python (the bench runs this script with
it). Usage: python3 benches/embree_rays.py DIR NAME  (reads DIR/NAME_{tris,primary,shadow}.f32)
Prints `primary <M rays/s>` and `shadow <M rays/s>`, median of 3 runs. embreex's
`EmbreeScene.run` loops over the batch on one thread calling Embree 4's single-ray API,
rtcIntersect1 (INTERSECT) or rtcOccluded1 (OCCLUDED); it binds none of Embree's packet
calls (rtcIntersect4/8/16, rtcOccluded4/8/16).
"""
import sys
import time

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh


def main():
    d, name = sys.argv[1], sys.argv[2]
    tris = np.fromfile(f"{d}/{name}_tris.f32", dtype=np.float32).reshape(-1, 3, 3)
    scene = rtcs.EmbreeScene()
    TriangleMesh(scene, tris)
    for kind, query in (("primary", "INTERSECT"), ("shadow", "OCCLUDED")):
        rays = np.fromfile(f"{d}/{name}_{kind}.f32", dtype=np.float32).reshape(-1, 6)
        origins, dirs = np.ascontiguousarray(rays[:, :3]), np.ascontiguousarray(rays[:, 3:])
        scene.run(origins[:1000], dirs[:1000], query=query)  # build the BVH and warm up
        rates = []
        for _ in range(3):
            t0 = time.perf_counter()
            scene.run(origins, dirs, query=query)
            rates.append(len(rays) / (time.perf_counter() - t0) / 1e6)
        print(f"{kind} {sorted(rates)[1]:.4f}")


if __name__ == "__main__":
    main()
