"""Render a Mitsuba 3 scene written by `dibl-ecs export-mitsuba`, twice with independent
seeds, and write the mean and half the difference of the two renders as EXR files.

usage: render.py SCENE_XML SPP OUT_MEAN_EXR OUT_HALFDIFF_EXR

The half difference D = (A - B) / 2 of two independent renders estimates the error of their
mean, pixel by pixel, as dibl-ecs's reference does for itself. The variant is `scalar_rgb`
(no LLVM needed); set DIBL_MITSUBA_VARIANT to choose another (e.g. `llvm_ad_rgb`).
"""
import os
import sys


def main():
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    xml, spp, out_mean, out_diff = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    try:
        import mitsuba as mi
    except ImportError as e:
        sys.exit(f"cannot import mitsuba ({e}): install it with `python3 -m pip install -r tests/requirements.txt`")
    mi.set_variant(os.environ.get("DIBL_MITSUBA_VARIANT", "scalar_rgb"))
    scene = mi.load_file(xml)
    a = mi.TensorXf(mi.render(scene, spp=spp // 2, seed=1))
    b = mi.TensorXf(mi.render(scene, spp=spp // 2, seed=2))
    mi.Bitmap((a + b) * 0.5).write(out_mean)
    mi.Bitmap((a - b) * 0.5).write(out_diff)


if __name__ == "__main__":
    main()
