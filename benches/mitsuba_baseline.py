"""Mitsuba 3 `direct` beside dibl-ecs's methods, at equal error and equal flicker.

A measuring stick, not a dependency of the renderer. For each scene: every frame is exported
with `dibl-ecs export-mitsuba`, rendered with Mitsuba 3's `direct` integrator at a ladder of
samples per pixel (the same seed every frame, `mitsuba@SPP`, and a fresh seed per frame,
`mitsuba-fresh@SPP`), written as EXR, and scored by `dibl-ecs compare --extra-variant` with the
project's own metric code against the project's reference, beside the project's methods.
Then a table per scene: each rung's seconds, relMSE and E (display), and the time each
renderer needs to reach the frontier method's E, its relMSE, and both.

Usage (from the repository root, after `cargo build --release`; `--check` only installs or
imports Mitsuba and says which variant runs):

    python3 benches/mitsuba_baseline.py [SCENE.ron ...] [--spp 4,16,64,256] [--out DIR]
        [--variants frontier,paper,crn@54] [--cache-root DIR] [--bin PATH] [--seeds N] [--repeat N]
        [--modes same,fresh] [--resume]

Default scenes: scenes/dynamics/{sun,rotating,lamp,clouds}.ron. `--cache-root DIR` reads
each scene's reference from DIR/<scene>/.reference-cache (else compare renders it into
<out>/<scene>/.reference-cache). Mitsuba comes from PyPI: without an importable `mitsuba`
the script makes a virtual environment of its own (<out>/.venv-mitsuba), installs
`mitsuba` and `numpy` into it and runs itself there; it stops with a message when that
fails. `--seeds N` is compare's: each project method that depends on its seed runs N times;
`--repeat N` renders each frame of each Mitsuba rung N times in a row and counts the median
seconds (the machine may be shared). `--modes same` renders only the same-seed rungs;
`--resume` keeps the rungs an earlier run saved in <out>/<scene>/mitsuba/timings.json.

Equal conditions (checked here, printed with every table):
- image size: the exporter writes the camera's; each render's shape is checked;
- pixel filter: with `camera.pixel_samples` = 1 (the bundled scenes) dibl-ecs traces the
  pixel centre; Mitsuba's rays are then made at the pixel centres too (the scene's sensor,
  its `multijitter` sampler for everything else, its `direct` integrator's `sample`), averaged
  per pixel. With more sub-pixel samples, or on the scalar variant, Mitsuba renders with its
  box filter (`mi.render`, ≥ as many jittered positions per pixel as the scene's);
- environment: Mitsuba's `envmap` interpolates bilinearly; a scene whose map is Nearest (the
  project's default) is given to Mitsuba replicated 8× per axis, so bilinear interpolation
  blends only within 1/16 texel of each texel's border (the same function elsewhere);
- materials: two-sided Lambertian albedos, as exported;
- threads: 2 (`drjit.set_thread_count(2)`), as dibl-ecs on this 2-core machine;
- time: `render s` is the sum of the frames' render calls after a warm-up render (no JIT,
  no scene loading: dibl-ecs's totals leave out the shared setup too) and is what compare
  gets as `--extra-seconds`; `+load+JIT s` adds loading every frame's scene (meshes, BVH,
  environment) and the first render's kernel compilation (drjit's on-disk kernel cache may
  hold kernels of earlier runs).
Targets: the method's median over its seeds (E disp, relMSE disp, total seconds), and
with several seeds also its seeds' largest and smallest values, which bracket each time.
Time to reach a target: the first rung that reaches it and the rung before, interpolated
log-log (seconds against the metric); `<` when the first rung already reaches it, `>` with
extrapolation from the last two rungs when none does.
"""
import argparse
import json
import math
import os
import re
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_SCENES = [f"scenes/dynamics/{n}.ron" for n in ("sun", "rotating", "lamp", "clouds")]
NEAREST_REPLICATION = 8


def die(msg):
    print(f"mitsuba_baseline: {msg}", file=sys.stderr)
    sys.exit(2)


def ensure_mitsuba(out):
    """Import mitsuba, or re-run this script in a virtual environment with it installed."""
    try:
        import mitsuba  # noqa: F401
        import numpy  # noqa: F401
        return
    except ImportError as e:
        missing = e
    if os.environ.get("DIBL_MITSUBA_VENV"):
        die(f"cannot import mitsuba/numpy even in the virtual environment {os.environ['DIBL_MITSUBA_VENV']} ({missing})")
    venv = os.path.join(out, ".venv-mitsuba")
    py = os.path.join(venv, "bin", "python")
    print(f"mitsuba not importable ({missing}): installing it into {venv}", file=sys.stderr)
    try:
        if not os.path.exists(py):
            subprocess.run([sys.executable, "-m", "venv", venv], check=True)
        subprocess.run([py, "-m", "pip", "install", "--quiet", "mitsuba==3.9.1", "numpy"], check=True)  # the version the README measured
    except (OSError, subprocess.CalledProcessError) as e:
        die(f"cannot install mitsuba from PyPI into {venv} ({e}); install it yourself (`pip install mitsuba numpy`) and rerun")
    env = dict(os.environ, DIBL_MITSUBA_VENV=venv)
    sys.exit(subprocess.run([py, os.path.abspath(__file__)] + sys.argv[1:], env=env).returncode)


PROBE = """
import mitsuba as mi, drjit as dr
mi.set_variant('llvm_ad_rgb')
s = mi.load_dict({'type': 'scene', 'integrator': {'type': 'direct'}, 'e': {'type': 'constant'},
    'b': {'type': 'cube'}, 'sensor': {'type': 'perspective', 'film': {'type': 'hdrfilm', 'width': 8, 'height': 8}}})
print(float(mi.TensorXf(mi.render(s, spp=4)).numpy().mean()))
"""


def choose_variant(python):
    """`llvm_ad_rgb` if a tiny render works in a child process (an unusable libLLVM aborts
    the process: LLVM 15 cannot select `fmaximum`), trying each system libLLVM from the
    newest unless DRJIT_LIBLLVM_PATH is set; else `scalar_rgb`. Sets DRJIT_LIBLLVM_PATH."""
    import glob

    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        candidates = [os.environ["DRJIT_LIBLLVM_PATH"]]
    else:
        found = glob.glob("/usr/lib/x86_64-linux-gnu/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*")
        version = lambda p: [int(x) for x in re.findall(r"\d+", os.path.basename(p))[:1]] or [0]  # noqa: E731
        candidates = sorted(set(os.path.realpath(p) for p in found), key=version, reverse=True) + [None]
    for lib in candidates:
        env = dict(os.environ)
        if lib:
            env["DRJIT_LIBLLVM_PATH"] = lib
        r = subprocess.run([python, "-c", PROBE], env=env, capture_output=True, text=True, timeout=300)
        if r.returncode == 0:
            if lib:
                os.environ["DRJIT_LIBLLVM_PATH"] = lib
            return "llvm_ad_rgb", lib
    return "scalar_rgb", None


def scene_facts(path):
    """Frame count, camera size and sub-pixel samples of a scene, from `dibl-ecs plan`-free
    parsing of the RON file (the fields the exporter and compare use)."""
    text = open(path).read()
    cam = re.search(r"camera:\s*\((.*?)\)\s*,\s*\n", text, re.S)
    cam = cam.group(1) if cam else text
    w = int(re.search(r"width:\s*(\d+)", cam).group(1))
    h = int(re.search(r"height:\s*(\d+)", cam).group(1))
    ps = re.search(r"pixel_samples:\s*(\d+)", cam)
    return w, h, int(ps.group(1)) if ps else 1


def run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        die(f"`{' '.join(cmd)}` failed ({r.returncode}):\n{r.stderr}")
    return r


def export_frames(binary, scene, export_dir, frames):
    """Every frame's Mitsuba scene, `export_dir/NNNN/scene.xml` (the env map of a Nearest
    scene replicated, `env-nearest.exr`). Returns the XML paths and whether the map was
    Nearest."""
    import mitsuba as mi
    import numpy as np

    xmls, nearest = [], False
    for t in range(frames):
        d = os.path.join(export_dir, f"{t:04d}")
        xml = os.path.join(d, "scene.xml")
        if not os.path.exists(xml):
            run([binary, "export-mitsuba", scene, "--out", d, "--frame", str(t), "--spp", "4"])
        text = open(xml).read()
        if "the scene's map is Nearest" in text:
            nearest = True
            rep = os.path.join(d, "env-nearest.exr")
            if not os.path.exists(rep):
                env = np.array(mi.Bitmap(os.path.join(d, "env.exr")))
                k = NEAREST_REPLICATION
                mi.Bitmap(np.ascontiguousarray(np.repeat(np.repeat(env, k, axis=0), k, axis=1))).write(rep)
            text = text.replace('value="env.exr"', 'value="env-nearest.exr"')
            xml = os.path.join(d, "scene-nearest.xml")
            with open(xml, "w") as f:
                f.write(text)
        xmls.append(xml)
    return xmls, nearest


def render_centres(mi, dr, scene, spp, seed):
    """Mitsuba's `direct` at the pixel centres: the scene's sensor and integrator, its sampler
    (stratified over the spp of each pixel) for the light and BSDF samples; mean per pixel."""
    sensor = scene.sensors()[0]
    w, h = sensor.film().size()
    # Lanes per pass at most 2^24 (memory); the spp split into passes with their own seeds.
    per_pass = max(1, min(spp, (1 << 24) // (w * h)))
    while spp % per_pass:
        per_pass -= 1
    total = None
    for p in range(spp // per_pass):
        sampler = sensor.sampler().fork()
        sampler.set_sample_count(per_pass)
        sampler.set_samples_per_wavefront(per_pass)
        sampler.seed(seed * 7919 + p, w * h * per_pass)
        idx = dr.arange(mi.UInt32, w * h * per_pass)
        pix = idx // per_pass
        pos = mi.Point2f((mi.Float(pix % w) + 0.5) / w, (mi.Float(pix // w) + 0.5) / h)
        ray, weight = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
        L, _, _ = scene.integrator().sample(scene, sampler, ray)
        L = L * weight
        # Summed per pixel in one kernel (as fast as mi.render; dr.block_sum is slower).
        acc = dr.zeros(mi.Float, w * h * 3)
        for k in range(3):
            dr.scatter_reduce(dr.ReduceOp.Add, acc, L[k], pix * 3 + k)
        part = acc.numpy()  # waits for the kernel
        total = part if total is None else total + part
    import numpy as np

    return (total / spp).reshape(h, w, 3).astype(np.float32)


def render_box(mi, scene, spp, seed):
    import numpy as np

    return np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)[:, :, :3]


def render_ladder(xmls, out_dir, ladder, size, centres, variant, repeat, modes, resume):
    """Render every rung of each seed mode in `modes`; returns {name: timings} (frames in
    out_dir/name/). Each frame is loaded once and rendered `repeat` times in a row (the
    first render written, the others only timed): a frame's render seconds are the median
    of its renders, a rung's their sum, so a burst of other work on a shared machine is
    left out unless it lasts through most renders of a frame. Each rung's timings are saved
    to out_dir/timings.json as soon as it is done; with `resume`, a rung found there with
    the same variant and repeat count and all its frames is not rendered again."""
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    w, h = size
    saved = os.path.join(out_dir, "timings.json")
    done = json.load(open(saved)) if resume and os.path.exists(saved) else {}
    timings = {}
    for mode in modes:
        for spp in ladder:
            name = f"mitsuba@{spp}" if mode == "same" else f"mitsuba-fresh@{spp}"
            d = os.path.join(out_dir, name)
            os.makedirs(d, exist_ok=True)
            old = done.get(name)
            if old and old.get("variant") == variant and old.get("repeat", 1) == repeat and all(
                os.path.exists(os.path.join(d, f"{t:04d}.exr")) for t in range(len(xmls))
            ):
                timings[name] = old
                print(f"  {name}: rendered before, render {old['render_s']:.2f} s (--resume)", file=sys.stderr)
                continue
            load_s, render_s, fastest, slowest = [], [], [], []
            for t, xml in enumerate(xmls):
                t0 = time.perf_counter()
                scene = mi.load_file(xml)
                t1 = time.perf_counter()
                seed = 1 if mode == "same" else 1 + t

                def render():
                    return render_centres(mi, dr, scene, spp, seed) if centres else render_box(mi, scene, spp, seed)

                img = render()
                times = [time.perf_counter() - t1]
                # Frame 0's first render compiles the kernels: not counted, its extra time
                # over the warm renders is the JIT's.
                cold = times.pop() if t == 0 else None
                while len(times) < repeat:
                    s = time.perf_counter()
                    render()
                    times.append(time.perf_counter() - s)
                if cold is not None:
                    jit = cold - median(times)
                load_s.append(t1 - t0)
                render_s.append(median(times))
                fastest.append(min(times))
                slowest.append(max(times))
                if img.shape != (h, w, 3):
                    die(f"{xml}: Mitsuba rendered {img.shape[1]}×{img.shape[0]}, the camera is {w}×{h}")
                if not np.isfinite(img).all():
                    die(f"{xml}: Mitsuba rendered a non-finite pixel at {spp} spp")
                mi.Bitmap(np.maximum(img, 0.0)).write(os.path.join(d, f"{t:04d}.exr"))
            render = sum(render_s)
            timings[name] = {
                "spp": spp,
                "mode": mode,
                "repeat": repeat,
                "render_s": render,
                "render_s_range": [sum(fastest), sum(slowest)],
                "load_s": sum(load_s),
                "jit_s": max(jit, 0.0),
                "with_load_jit_s": render + sum(load_s) + max(jit, 0.0),
                "variant": variant,
            }
            spread = f" (Σ of per-frame medians of {repeat}; Σ fastest–slowest {sum(fastest):.2f}–{sum(slowest):.2f})" if repeat > 1 else ""
            print(f"  {name}: render {render:.2f} s{spread}, +load {sum(load_s):.2f} s, +JIT {max(jit, 0):.2f} s", file=sys.stderr)
            with open(saved, "w") as f:
                json.dump(dict(done, **timings), f, indent=1)
    return timings


def median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def reach(rungs, target):
    """Seconds to reach `target` along (seconds, value) rungs in order of spp: log-log
    interpolation between the first rung that reaches it and the one before. Returns
    (seconds, mark): mark '' interpolated, '<' reached at the first rung (its time), '>'
    not reached (extrapolated from the last two), '?' unknown."""
    pts = [(s, v) for s, v in rungs if s > 0 and v > 0 and math.isfinite(v)]
    if not pts or not (target > 0):
        return float("nan"), "?"
    for i, (s, v) in enumerate(pts):
        if v <= target:
            if i == 0:
                return s, "<"
            (s0, v0) = pts[i - 1]
            if v0 == v:
                return s, ""
            k = (math.log(target) - math.log(v0)) / (math.log(v) - math.log(v0))
            return math.exp(math.log(s0) + k * (math.log(s) - math.log(s0))), ""
    if len(pts) < 2:
        return float("nan"), "?"
    (s0, v0), (s1, v1) = pts[-2], pts[-1]
    if v1 >= v0:
        return float("inf"), ">"
    k = (math.log(target) - math.log(v0)) / (math.log(v1) - math.log(v0))
    return math.exp(math.log(s0) + k * (math.log(s1) - math.log(s0))), ">"


def fmt_s(s, mark=""):
    if not math.isfinite(s):
        return "never" if s == float("inf") else "—"
    return f"{mark}{s:.3g}"


def pm(interval):
    """`mean ± half-width` of a report Interval (its 95% Student-t interval over seeds)."""
    mean, lo, hi = interval["mean"], interval.get("lo"), interval.get("hi")
    if lo is None or hi is None:
        return f"{mean:.3g}"
    return f"{mean:.3g} ± {0.5 * (hi - lo):.2g}"


def reach_all(rungs, targets):
    """`reach` at each target: (median, the seeds' largest, the seeds' smallest value)."""
    return [reach(rungs, x) for x in targets]


def fmt_reach(r, seeds):
    """The time at the seeds' median, then [at their largest – their smallest value]."""
    (s, mark), lo, hi = r[0], r[1], r[2]
    text = fmt_s(s, mark if mark in "<>" else "")
    if seeds > 1:
        text += f" [{fmt_s(lo[0], lo[1] if lo[1] in '<>' else '')}–{fmt_s(hi[0], hi[1] if hi[1] in '<>' else '')}]"
    return text


def table(report, timings, ladder, method, conditions):
    by = {v["name"]: v for v in report["variants"]}
    if method not in by:
        die(f"{report['scene']}: no variant `{method}` in the report")
    m = by[method]
    runs = m["runs"]
    seeds = len(runs)
    # The targets: the method's median over its seeds (and, for the brackets, the seeds'
    # extremes: the largest value is the easiest target, the smallest the hardest).
    es, rels = [r["e"][1] for r in runs], [r["rel_mse"][1] for r in runs]
    m_e, m_rel, m_s = median(es), median(rels), median([r["total_seconds"] for r in runs])
    e_targets, rel_targets = (m_e, max(es), min(es)), (m_rel, max(rels), min(rels))
    repeat = max((t.get("repeat", 1) for t in timings.values()), default=1)
    lines = [f"### {report['name']} ({report['width']}×{report['height']}, {report['frames']} frames)", ""]
    lines.append(conditions)
    lines.append("")
    lines.append(
        f"`{method}`: {seeds} seed{'s' if seeds > 1 else ''} (values mean ± half-width of the 95% Student-t interval, then the median); "
        f"Mitsuba: {'each frame rendered ' + str(repeat) + ' times, its median counted [the sums of the fastest and slowest]' if repeat > 1 else 'each frame rendered once'}."
    )
    lines.append("")
    lines.append("| variant | spp | s (Mitsuba: render; ours: total) | +load+JIT s | relMSE disp | E disp |")
    lines.append("|---|---:|---:|---:|---:|---:|")
    for v in report["variants"]:
        if not v["external"] and v["name"] != method:
            continue
        t = timings.get(v["name"])
        if t:
            fast, slow = t.get("render_s_range", [t["render_s"]] * 2)
            secs = f"{t['render_s']:.3g}" + (f" [{fast:.3g}–{slow:.3g}]" if t.get("repeat", 1) > 1 else "")
            lines.append(
                f"| {v['name']} (external) | {t['spp']} | {secs} | {t['with_load_jit_s']:.3g} "
                f"| {v['rel_mse'][1]['mean']:.3g} | {v['e'][1]['mean']:.3g} |"
            )
        else:
            med = "" if seeds == 1 else f" (median {m_s:.3g})"
            lines.append(
                f"| {v['name']} | — | {pm(v['total_seconds'])}{med} | — | {pm(v['rel_mse'][1])}{'' if seeds == 1 else f' (median {m_rel:.3g})'} "
                f"| {pm(v['e'][1])}{'' if seeds == 1 else f' (median {m_e:.3g})'} |"
            )
    lines.append("")
    lines.append(
        f"Time to reach `{method}`'s median over its seeds (E disp {m_e:.3g}, relMSE disp {m_rel:.3g}, in {m_s:.3g} s)"
        + (" [and its seeds' largest–smallest value]" if seeds > 1 else "")
        + f"; the ratio is (c) over `{method}`'s median seconds:"
    )
    lines.append("")
    lines.append("| Mitsuba | seconds counted | (a) E | (b) relMSE | (c) both | ratio (c) ÷ `" + method + "` |")
    lines.append("|---|---|---:|---:|---:|---:|")
    for mode, prefix in (("same seed", "mitsuba@"), ("fresh seeds", "mitsuba-fresh@")):
        names = [f"{prefix}{s}" for s in ladder if f"{prefix}{s}" in by]
        if not names:
            continue  # a mode not rendered (--modes)
        for label, key in (("render", "render_s"), ("+load+JIT", "with_load_jit_s")):
            secs = [timings[n][key] for n in names]
            a = reach_all([(s, by[n]["e"][1]["mean"]) for s, n in zip(secs, names)], e_targets)
            b = reach_all([(s, by[n]["rel_mse"][1]["mean"]) for s, n in zip(secs, names)], rel_targets)
            both, ratio = [], []
            for (sa, ma), (sb, mb) in zip(a, b):
                s = max(sa, sb) if math.isfinite(sa) and math.isfinite(sb) else float("nan")  # unknown if either is
                mark = ">" if ">" in (ma, mb) else ("<" if ma == mb == "<" else "")
                both.append((s, mark))
                ratio.append((s / m_s if math.isfinite(s) and m_s > 0 else float("nan"), mark))
            lines.append(
                f"| {mode} | {label} | {fmt_reach(a, seeds)} | {fmt_reach(b, seeds)} | {fmt_reach(both, seeds)} | {fmt_reach(ratio, seeds)}× |"
            )
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenes", nargs="*", default=DEFAULT_SCENES)
    ap.add_argument("--spp", default="4,16,64,256", help="the ladder, comma-separated")
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "mitsuba-baseline"))
    ap.add_argument("--variants", default=None, help="compare's --variants (default frontier,paper and crn@<n> of the scene)")
    ap.add_argument("--method", default="frontier", help="the project's method the times are measured against")
    ap.add_argument("--cache-root", default=None, help="reference caches: DIR/<scene>/.reference-cache")
    ap.add_argument("--bin", default=os.environ.get("DIBL_ECS", os.path.join(ROOT, "target", "release", "dibl-ecs")))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=1, help="compare's --seeds: runs of each project method that depends on its seed")
    ap.add_argument("--repeat", type=int, default=1, help="renders of each frame of each Mitsuba rung; its median seconds count")
    ap.add_argument("--modes", default="same,fresh", help="seed modes: same (one seed every frame), fresh (a seed per frame)")
    ap.add_argument("--resume", action="store_true", help="keep the rungs an earlier run rendered (same variant and --repeat)")
    ap.add_argument("--check", action="store_true", help="only install/import Mitsuba and say which variant runs")
    args = ap.parse_args()
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    ensure_mitsuba(out)
    if not args.check and not os.path.exists(args.bin):
        die(f"no dibl-ecs binary at {args.bin}: run `cargo build --release` or pass --bin")
    variant, lib = choose_variant(sys.executable)
    if variant == "scalar_rgb":
        print("warning: Mitsuba's LLVM variant does not run here (no usable libLLVM ≥ 16; set DRJIT_LIBLLVM_PATH): using scalar_rgb", file=sys.stderr)
    else:
        print(f"Mitsuba llvm_ad_rgb with {lib or 'the default libLLVM'}", file=sys.stderr)
    import drjit as dr
    import mitsuba as mi

    mi.set_variant(variant)
    dr.set_thread_count(args.threads)
    if args.check:
        print(f"mitsuba {mi.__version__} ({sys.executable}): {variant}")
        return
    ladder = [int(s) for s in args.spp.split(",")]
    modes = [m for m in args.modes.split(",") if m]
    if not modes or any(m not in ("same", "fresh") for m in modes):
        die(f"--modes {args.modes}: a comma-separated list of `same` and `fresh`")
    if args.seeds < 1 or args.repeat < 1:
        die(f"--seeds {args.seeds} and --repeat {args.repeat}: each must be at least 1")
    tables = []
    for scene in args.scenes:
        scene = os.path.abspath(scene)
        stem = os.path.splitext(os.path.basename(scene))[0]
        sdir = os.path.join(out, stem)
        w, h, sub = scene_facts(scene)
        frames = int(re.search(r"frames:\s*(\d+)", open(scene).read()).group(1))
        centres = sub == 1 and variant != "scalar_rgb"
        if sub > 1 and min(ladder) < sub:
            die(f"{scene}: {sub} sub-pixel samples; every rung needs at least as many spp (--spp)")
        print(f"{stem}: exporting {frames} frames", file=sys.stderr)
        xmls, nearest = export_frames(args.bin, scene, os.path.join(sdir, "mitsuba", "export"), frames)
        print(f"{stem}: rendering with Mitsuba {mi.__version__} {variant}, {args.threads} threads", file=sys.stderr)
        timings = render_ladder(xmls, os.path.join(sdir, "mitsuba"), ladder, (w, h), centres, variant, args.repeat, modes, args.resume)
        chosen = args.variants
        if chosen is None:
            text = open(scene).read()
            names = re.findall(r'name:\s*"([^"]+)"', text[text.find("variants:") :])  # not the scene's own name
            crn = [n for n in names if n.startswith("crn@")]
            # The paper's method: the variant `paper` of the dynamics scenes, else the file's schedule.
            paper = [n for n in ("paper",) if n in names] or ["default"]
            chosen = ",".join([args.method] + paper + crn[len(crn) // 2 : len(crn) // 2 + 1])
        cmd = [args.bin, "compare", scene, "--out", sdir, "--variants", chosen, "--previews", "2", "--seeds", str(args.seeds)]
        if args.cache_root:
            cmd += ["--cache", os.path.join(args.cache_root, stem, ".reference-cache")]
        for name, t in timings.items():
            cmd += ["--extra-variant", f"{name}={os.path.join(sdir, 'mitsuba', name, '####.exr')}", "--extra-seconds", f"{name}={t['render_s']}"]
        print(f"{stem}: {' '.join(cmd[:6])} … ({len(timings)} extra variants)", file=sys.stderr)
        run(cmd)
        report = json.load(open(os.path.join(sdir, "report.json")))
        filt = "rays at the pixel centres, as the scene's 1 sub-pixel sample" if centres else f"box filter, ≥ {sub} jittered positions per pixel (mi.render)"
        env = f"Nearest map replicated {NEAREST_REPLICATION}× per axis for Mitsuba's bilinear envmap" if nearest else "bilinear in both"
        conditions = (
            f"Equal conditions: {w}×{h} pixels (checked), {filt}; environment: {env}; two-sided Lambertian albedos; "
            f"{args.threads} threads; Mitsuba {mi.__version__} `{variant}` `direct`; render s = Σ render calls warm (what compare plots), "
            f"+load+JIT s adds loading each frame's scene and the first render's JIT."
        )
        tables.append(table(report, timings, ladder, args.method, conditions))
        print(tables[-1] + "\n", flush=True)
    with open(os.path.join(out, "tables.md"), "w") as f:
        f.write("\n\n".join(tables) + "\n")
    print(f"tables: {os.path.join(out, 'tables.md')}")


if __name__ == "__main__":
    main()
