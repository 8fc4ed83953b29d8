//! The region samplers (`MedianCut`, `VarianceMin`) on small maps built here: median cut's
//! children hold half their parent's energy up to one slab, variance minimisation's cut is
//! the argmin of its rule over every candidate, lights carry their regions' exact sums and
//! sit at a lone texel's centre, bad parameters are named, and the samples compose with
//! every clusterer. The family contract (ids, exact energy, thread independence, seed) runs
//! their presets in `contracts.rs`.

use crate::common::{scene_in, temp_dir, world_for};
use dibl_ecs::color::luminance_f64;
use dibl_ecs::components::{Lifetime, Light, Sample};
use dibl_ecs::envmap::io::write_exr;
use dibl_ecs::envmap::{texel_center_dir, texel_of_f64, texel_solid_angle, EnvMap, Interpolation};
use dibl_ecs::scene::{to_ron, Assets, Scene};
use dibl_ecs::systems::build_schedule;
use dibl_ecs::systems::clustering::{ClustererConfig, Energy};
use dibl_ecs::systems::sampling::{median_cut_regions, variance_min_regions, Region, SamplerConfig};
use glam::{DVec3, Vec3};
use std::f64::consts::PI;
use std::path::Path;

/// A `w × h` map of pseudo-random radiance over 4 decades, with a few black texels and one
/// bright spot: deterministic in `seed`.
fn random_map(w: usize, h: usize, seed: u64) -> Vec<Vec3> {
    let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..w * h)
        .map(|k| {
            let r = next();
            if r < 0.08 {
                Vec3::ZERO
            } else if k == (h / 3) * w + w / 3 {
                Vec3::new(500.0, 400.0, 300.0)
            } else {
                let s = 10f64.powf(4.0 * next() - 2.0) as f32;
                Vec3::new(s, s * (0.5 + next() as f32), s * next() as f32)
            }
        })
        .collect()
}

/// Per texel of a `Nearest` map: energy (luminance × sr) and centre direction, computed here
/// from the texels, independently of the library's grid.
fn texel_energies(map: &EnvMap) -> (Vec<f64>, Vec<DVec3>) {
    let (w, h) = (map.width, map.height);
    let e = (0..w * h).map(|k| luminance_f64(map.texels[k]) * texel_solid_angle(k / w, w, h)).collect();
    let d = (0..w * h)
        .map(|k| {
            let (u, v) = (((k % w) as f64 + 0.5) / w as f64, ((k / w) as f64 + 0.5) / h as f64);
            let (st, ct) = (PI * v).sin_cos();
            let (sp, cp) = (2.0 * PI * u).sin_cos();
            DVec3::new(st * sp, ct, -st * cp)
        })
        .collect();
    (e, d)
}

type Rect = ((usize, usize), (usize, usize));

fn rect_energy(e: &[f64], w: usize, ((x0, x1), (y0, y1)): Rect) -> f64 {
    (y0..y1).flat_map(|j| (x0..x1).map(move |i| (i, j))).map(|(i, j)| e[j * w + i]).sum()
}

/// `Σ E_p |ω_p − m|²` about the energy-weighted mean `m`, by explicit sums.
fn rect_variance(e: &[f64], d: &[DVec3], w: usize, ((x0, x1), (y0, y1)): Rect) -> f64 {
    let cells: Vec<usize> = (y0..y1).flat_map(|j| (x0..x1).map(move |i| j * w + i)).collect();
    let total: f64 = cells.iter().map(|&k| e[k]).sum();
    if total <= 0.0 {
        return 0.0;
    }
    let m = cells.iter().map(|&k| e[k] * d[k]).sum::<DVec3>() / total;
    cells.iter().map(|&k| e[k] * (d[k] - m).length_squared()).sum()
}

/// Every cell of a `w × h` grid lies in exactly one region.
fn assert_partition(regions: &[Region], w: usize, h: usize, what: &str) {
    let mut covered = vec![0u32; w * h];
    for r in regions {
        for j in r.rows.0..r.rows.1 {
            for i in r.columns.0..r.columns.1 {
                covered[j * w + i] += 1;
            }
        }
    }
    assert!(covered.iter().all(|&c| c == 1), "{what}: the regions do not tile the map");
}

/// Level `n`'s regions as (parent at level n − 1, its children at level n): the two
/// children `2k`, `2k + 1` of a split parent `k`, or the parent itself as `2k`.
fn splits<'a>(parents: &'a [Region], children: &'a [Region]) -> Vec<(&'a Region, Vec<&'a Region>)> {
    parents.iter().map(|p| (p, children.iter().filter(|c| c.index / 2 == p.index).collect())).collect()
}

fn rect(r: &Region) -> Rect {
    (r.columns, r.rows)
}

#[test]
fn median_cut_children_hold_half_their_parents_energy_up_to_one_slab() {
    let (w, h) = (32, 16);
    let map = EnvMap::new(w, h, random_map(w, h, 1));
    let (e, _) = texel_energies(&map);
    let total = rect_energy(&e, w, ((0, w), (0, h)));
    let mut parents = median_cut_regions(&map, 1);
    assert_eq!(parents.len(), 1);
    let mut split_count = 0;
    for n in 1..=8 {
        let level = median_cut_regions(&map, 1 << n);
        assert_partition(&level, w, h, &format!("level {n}"));
        assert!(level.iter().all(|r| r.index < 1 << n));
        for (p, kids) in splits(&parents, &level) {
            let pe = rect_energy(&e, w, rect(p));
            if kids.len() == 1 {
                assert_eq!(rect(kids[0]), rect(p), "level {n}: an unsplit region keeps its rectangle");
                assert!(
                    p.cells() == 1 || pe == 0.0,
                    "level {n}: region {} has energy {pe} and {} cells but did not split",
                    p.index,
                    p.cells()
                );
                continue;
            }
            assert_eq!(kids.len(), 2, "level {n}: region {} has {} children", p.index, kids.len());
            split_count += 1;
            // The cut's axis and the parent's slabs (columns or rows of the parent) along it.
            let by_columns = kids[0].columns != p.columns;
            let slabs: Vec<f64> = if by_columns {
                (p.columns.0..p.columns.1).map(|i| rect_energy(&e, w, ((i, i + 1), p.rows))).collect()
            } else {
                (p.rows.0..p.rows.1).map(|j| rect_energy(&e, w, (p.columns, (j, j + 1)))).collect()
            };
            let max_slab = slabs.iter().cloned().fold(0.0, f64::max);
            // The longest dimension on the sphere (width × cos latitude at the middle row).
            let (nx, ny) = ((p.columns.1 - p.columns.0) as f64, (p.rows.1 - p.rows.0) as f64);
            let width = nx * 2.0 * PI / w as f64 * (PI * 0.5 * (p.rows.0 + p.rows.1) as f64 / h as f64).sin();
            let height = ny * PI / h as f64;
            let want_columns = ny < 2.0 || (nx >= 2.0 && width >= height);
            assert_eq!(by_columns, want_columns, "level {n}: region {} cut along the wrong axis (width {width}, height {height})", p.index);
            for k in &kids {
                let ke = rect_energy(&e, w, rect(k));
                assert!(
                    (ke - 0.5 * pe).abs() <= max_slab + 1e-12 * total,
                    "level {n}: child {} holds {ke}, parent {pe}: off half by more than the largest slab {max_slab}",
                    k.index
                );
            }
            // Nearest boundary: no other cut is closer to half (up to the table's rounding).
            let mut prefix = 0.0;
            let cut = if by_columns { kids[1].columns.0 - p.columns.0 } else { kids[1].rows.0 - p.rows.0 };
            let got = (rect_energy(&e, w, rect(kids[0])) - 0.5 * pe).abs();
            for (b, s) in slabs.iter().enumerate().take(slabs.len() - 1) {
                prefix += s;
                assert!(
                    got <= (prefix - 0.5 * pe).abs() + 1e-12 * total,
                    "level {n}: cut {cut} is not the nearest to the median (boundary {} is)",
                    b + 1
                );
            }
        }
        parents = level;
    }
    assert!(split_count > 200, "only {split_count} splits were checked");
}

#[test]
fn variance_minimisation_cuts_where_its_rule_is_least() {
    let (w, h) = (12, 6);
    let map = EnvMap::new(w, h, random_map(w, h, 7));
    let (e, d) = texel_energies(&map);
    let mut parents = variance_min_regions(&map, 1);
    let mut checked = 0;
    for n in 1..=5 {
        let level = variance_min_regions(&map, 1 << n);
        assert_partition(&level, w, h, &format!("level {n}"));
        for (p, kids) in splits(&parents, &level) {
            if kids.len() == 1 {
                assert!(p.cells() == 1 || rect_energy(&e, w, rect(p)) == 0.0);
                continue;
            }
            // Every cut on both axes, by brute force: max of the children's variances.
            let cost = |a: Rect, b: Rect| rect_variance(&e, &d, w, a).max(rect_variance(&e, &d, w, b));
            let mut costs = Vec::new();
            for x in p.columns.0 + 1..p.columns.1 {
                costs.push(cost(((p.columns.0, x), p.rows), ((x, p.columns.1), p.rows)));
            }
            for y in p.rows.0 + 1..p.rows.1 {
                costs.push(cost((p.columns, (p.rows.0, y)), (p.columns, (y, p.rows.1))));
            }
            let least = costs.iter().cloned().fold(f64::INFINITY, f64::min);
            let got = cost(rect(kids[0]), rect(kids[1]));
            let scale = rect_variance(&e, &d, w, rect(p)).max(1e-300);
            assert!(
                got <= least + 1e-9 * scale,
                "level {n}, region {}: cut costs {got}, the best of {} cuts {least}",
                p.index,
                costs.len()
            );
            checked += 1;
        }
        parents = level;
    }
    assert!(checked >= 25, "only {checked} splits were checked");
}

#[test]
fn variance_minimisation_separates_two_lights_that_median_cut_cuts_through() {
    // The paper's Fig. 2: a bright and a dim source in one row; median cut's first cut goes
    // through the bright one, variance minimisation's between them.
    let (w, h) = (32, 16);
    let mut texels = vec![Vec3::ZERO; w * h];
    for j in 7..9 {
        for i in 8..12 {
            texels[j * w + i] = Vec3::splat(100.0);
        }
        for i in 20..22 {
            texels[j * w + i] = Vec3::splat(30.0);
        }
    }
    let map = EnvMap::new(w, h, texels);
    let mc = median_cut_regions(&map, 2);
    let vm = variance_min_regions(&map, 2);
    assert!(mc[0].columns.1 > 8 && mc[0].columns.1 < 12, "median cut at column {} (through the bright source)", mc[0].columns.1);
    assert!(vm[0].columns.1 >= 12 && vm[0].columns.1 <= 20, "variance minimisation at column {} (between the sources)", vm[0].columns.1);
}

/// Write `texels` as `map.exr` in `dir`; the samples `sampler` makes of it through the
/// scene path (RON → validation → schedule → run), frames of a `Rotating` source.
fn samples_through_scene(dir: &Path, w: usize, h: usize, texels: &[Vec3], interpolation: Interpolation, sampler: &str) -> Vec<Sample> {
    write_exr(&dir.join("map.exr"), w, h, texels).expect("write map");
    let text = format!(
        r#"Scene(name: "r", camera: (eye: (0.0, 1.0, 5.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 8, height: 8),
            geometry: [ Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 10.0, albedo: (0.5, 0.5, 0.5)) ],
            output: (formats: []),
            environment: Rotating(path: "map.exr", frames: 2, turns: 0.0, interpolation: {}),
            schedule: (seed: 1, sampler: {sampler}, clusterer: PerFrame))"#,
        to_ron(&interpolation)
    );
    let scene = scene_in(&text, dir);
    let mut schedule = build_schedule(&scene);
    std::fs::create_dir_all(dir.join("out")).unwrap();
    let (mut world, mut res) = world_for(scene, &dir.join("out"));
    schedule.run_preprocess(&mut world, &mut res).unwrap_or_else(|e| panic!("{e}"));
    let mut s: Vec<Sample> = world.query::<&Sample>().iter().copied().collect();
    s.sort_by_key(|s| s.id);
    s
}

#[test]
fn lights_carry_their_regions_exact_power() {
    let dir = temp_dir("regions-power");
    let (w, h) = (24, 12);
    let texels = random_map(w, h, 3);
    for interpolation in [Interpolation::Nearest, Interpolation::Bilinear] {
        let map = EnvMap::new(w, h, texels.clone()).with_interpolation(interpolation);
        let cells = map.cells();
        let powers = map.cell_powers();
        let powers = &powers;
        for (name, regions) in [("MedianCut", median_cut_regions(&map, 32)), ("VarianceMin", variance_min_regions(&map, 32))] {
            let samples = samples_through_scene(&dir, w, h, &texels, interpolation, &format!("{name}(lights: 32)"));
            let label = format!("{name} ({interpolation:?})");
            // Frame 0's lights are the regions with light, in index order, each carrying its
            // cells' exact Σ P_c; frame 1 (the same map) repeats them with ids 32 higher.
            let lit: Vec<(&Region, DVec3)> = regions
                .iter()
                .map(|r| {
                    (r, (r.rows.0..r.rows.1).flat_map(|j| (r.columns.0..r.columns.1).map(move |i| powers[j * cells.columns + i])).sum())
                })
                .filter(|(_, p): &(&Region, DVec3)| p.max_element() > 0.0)
                .collect();
            let first: Vec<&Sample> = samples.iter().filter(|s| s.frame == 0).collect();
            assert_eq!(first.len(), lit.len(), "{label}: one light per lit region");
            for (s, (r, p)) in first.iter().zip(&lit) {
                assert_eq!(s.id, r.index, "{label}: id of region {}", r.index);
                assert!(
                    (s.weight.as_dvec3() - *p).abs().max_element() <= 1e-6 * p.max_element(),
                    "{label}: region {}: {} vs {p}",
                    r.index,
                    s.weight
                );
                // The centroid lies inside the region's cells' directions' hull: its cell is
                // in the region or beside it (a region's mean direction may leave a thin ring).
                let (i, j) = cells.cell_of(s.dir);
                assert!(
                    i + 1 >= r.columns.0 && i <= r.columns.1 && j + 1 >= r.rows.0 && j <= r.rows.1
                        || r.columns.1 - r.columns.0 == cells.columns,
                    "{label}: region {} ({:?} × {:?}) has its light in cell ({i}, {j})",
                    r.index,
                    r.columns,
                    r.rows
                );
            }
            for t in 0..2 {
                let sum: DVec3 = samples.iter().filter(|s| s.frame == t).map(|s| s.weight.as_dvec3()).sum();
                let want = map.power();
                assert!((sum - want).abs().max_element() <= 1e-6 * want.max_element(), "{label}, frame {t}: Σ weights {sum}, power {want}");
                assert!(samples.iter().filter(|s| s.frame == t).all(|s| s.id / 32 == t));
            }
        }
    }
}

#[test]
fn a_lone_bright_texel_gets_one_light_at_its_centre() {
    let dir = temp_dir("regions-lone");
    let (w, h) = (32, 16);
    for (i, j) in [(5, 3), (0, 0), (31, 15), (17, 8)] {
        let mut texels = vec![Vec3::ZERO; w * h];
        let c = Vec3::new(7.0, 5.0, 3.0);
        texels[j * w + i] = c;
        for sampler in ["MedianCut(lights: 64)", "VarianceMin(lights: 64)"] {
            let samples = samples_through_scene(&dir, w, h, &texels, Interpolation::Nearest, sampler);
            let first: Vec<&Sample> = samples.iter().filter(|s| s.frame == 0).collect();
            assert_eq!(first.len(), 1, "{sampler}, texel ({i}, {j}): {} lights", first.len());
            let s = first[0];
            let centre = texel_center_dir(i, j, w, h);
            assert!(s.dir.angle_between(centre) < 1e-5, "{sampler}, texel ({i}, {j}): light at {} not {centre}", s.dir);
            let want = c.as_dvec3() * texel_solid_angle(j, w, h);
            assert!((s.weight.as_dvec3() - want).abs().max_element() < 1e-6 * want.max_element(), "{sampler}: weight {}", s.weight);
            assert!((s.env_luminance as f64 - luminance_f64(c)).abs() < 1e-5, "{sampler}: env_luminance {}", s.env_luminance);
        }
        // Over a dim background the brightest light still sits in that texel.
        let mut dim = vec![Vec3::splat(1e-3); w * h];
        dim[j * w + i] = Vec3::splat(1e4);
        for sampler in ["MedianCut(lights: 64)", "VarianceMin(lights: 64)"] {
            let samples = samples_through_scene(&dir, w, h, &dim, Interpolation::Nearest, sampler);
            let s = samples.iter().filter(|s| s.frame == 0).max_by(|a, b| a.weight.x.total_cmp(&b.weight.x)).unwrap();
            let uv = dibl_ecs::envmap::dir_to_uv_f64(s.dir.as_dvec3());
            assert_eq!(texel_of_f64(uv, w, h), (i, j), "{sampler}: the brightest light is not in the bright texel");
        }
    }
}

#[test]
fn region_samplers_are_deterministic_across_threads_and_runs() {
    let dir = temp_dir("regions-threads");
    let (w, h) = (64, 32);
    let texels = random_map(w, h, 11);
    for sampler in ["MedianCut(lights: 256)", "VarianceMin(lights: 256)"] {
        let run = |threads: usize| {
            let s = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| samples_through_scene(&dir, w, h, &texels, Interpolation::Nearest, sampler));
            format!("{s:?}")
        };
        let one = run(1);
        assert_eq!(one, run(2), "{sampler}: samples depend on the thread count");
        assert_eq!(one, run(1), "{sampler}: samples differ between runs");
    }
}

#[test]
fn lights_that_are_not_a_power_of_two_are_refused_by_name() {
    let text = |sampler: &str| {
        format!(
            r#"Scene(name: "v", camera: (eye: (0.0, 1.0, 5.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 8, height: 8),
                environment: Constant(radiance: (1.0, 1.0, 1.0)), schedule: (sampler: {sampler}, clusterer: PerFrame))"#
        )
    };
    let parse = |s: &str| Scene::parse(&text(s), Path::new("v.ron"), Assets::Dir(".".into())).map(drop).map_err(|e| e.to_string());
    for (sampler, needle) in
        [("MedianCut(lights: 48)", "power of two"), ("VarianceMin(lights: 0)", "[1, 65536]"), ("MedianCut(lights: 131072)", "[1, 65536]")]
    {
        let e = parse(sampler).expect_err(sampler);
        assert!(e.contains("schedule.sampler.lights") && e.contains(needle), "{sampler}: {e}");
    }
    assert!(parse("MedianCut(samples: 64)").is_err(), "an unknown field");
    parse("VarianceMin(lights: 65536)").expect("2¹⁶ lights");
}

#[test]
fn region_samples_compose_with_every_clusterer() {
    // Median cut's lights through each clusterer preset: no error, and per-frame energy
    // clusterers keep each frame's exact power.
    let dir = temp_dir("regions-cluster");
    for sampler in [
        SamplerConfig::presets().into_iter().find(|p| p.0 == "median-cut").unwrap().1,
        SamplerConfig::presets().into_iter().find(|p| p.0 == "variance-min").unwrap().1,
    ] {
        for (name, clusterer) in ClustererConfig::presets() {
            let text = format!(
                r#"Scene(name: "c", camera: (eye: (0.0, 1.0, 5.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 8, height: 8),
                    geometry: [ Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 10.0, albedo: (0.5, 0.5, 0.5)) ],
                    output: (formats: []),
                    environment: SunSky(width: 64, height: 32, frames: 4, sun_path: [(90.0, 20.0), (200.0, 50.0)]),
                    schedule: (seed: 5, sampler: {}, clusterer: {}))"#,
                to_ron(&sampler),
                to_ron(&clusterer)
            );
            if clusterer.needs_same_points_every_frame() {
                // Region lights are not points warped by each frame's CDF: refused by name.
                let err = dibl_ecs::scene::Scene::parse(&text, &dir.join("c.ron"), dibl_ecs::scene::Assets::Dir(dir.clone()))
                    .map(|_| ())
                    .unwrap_err()
                    .to_string();
                assert!(err.contains("same_every_frame"), "{name}: {err}");
                continue;
            }
            let scene = scene_in(&text, &dir);
            let mut schedule = build_schedule(&scene);
            std::fs::create_dir_all(dir.join("out")).unwrap();
            let (mut world, mut res) = world_for(scene, &dir.join("out"));
            schedule.run_preprocess(&mut world, &mut res).unwrap_or_else(|e| panic!("{name}: {e}"));
            for t in res.frames.clone() {
                schedule.run_frame(&mut world, &mut res, t).unwrap_or_else(|e| panic!("{name}, frame {t}: {e}"));
            }
            assert!(res.framebuffer.iter().all(|c| c.is_finite()), "{name}: non-finite pixels");
            let lights: Vec<(Light, Lifetime)> = world.query::<(&Light, &Lifetime)>().iter().map(|(l, t)| (*l, *t)).collect();
            assert!(!lights.is_empty(), "{name}: no lights");
            if clusterer.energy() == Energy::PerFrame && !clusterer.lights_persist() {
                let maps: Vec<EnvMap> = (0..res.frame_count).map(|t| res.vem.load(t).expect("frame").0).collect();
                assert_eq!(maps.len(), 4, "{name}: the frames' maps");
                for (t, map) in maps.iter().enumerate() {
                    let sum: DVec3 = lights.iter().filter(|l| l.1.contains(t as u32)).map(|l| l.0.radiance.as_dvec3()).sum();
                    let want = map.power();
                    assert!(
                        (sum - want).abs().max_element() <= 1e-5 * want.max_element(),
                        "{name}, frame {t}: lights carry {sum}, power {want}"
                    );
                }
            }
        }
    }
}
