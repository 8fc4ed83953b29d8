//! The contracts of the families, for every preset of every variant, through the path users
//! take: RON text → `Scene::parse` (validation) → `build_schedule` → `System::run`. A new
//! sampler, clusterer or shader is covered here by adding its preset to its family's
//! `presets()`; no test code changes.

use crate::common::{chi2, chi2_p_value, scene_in, temp_dir, world_for};
use dibl_ecs::color::luminance;
use dibl_ecs::components::{DirectionTrack, Lifetime, Light, RadianceTrack, Sample};
use dibl_ecs::envmap::io::write_exr;
use dibl_ecs::envmap::{EnvMap, Interpolation};
use dibl_ecs::resources::{PrimaryHit, Resources};
use dibl_ecs::scene::to_ron;
use dibl_ecs::systems::build_schedule;
use dibl_ecs::systems::clustering::{ClustererConfig, Energy};
use dibl_ecs::systems::sampling::SamplerConfig;
use dibl_ecs::systems::shading::ShadingConfig;
use glam::{DVec3, Vec3};
use hecs::World;
use std::path::Path;

/// Run `f` on a rayon pool of `threads` threads.
fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool").install(f)
}

/// Parse `text` (paths relative to `dir`), build its schedule and run the preprocess stage.
fn preprocess(text: &str, dir: &Path) -> (World, Resources, dibl_ecs::schedule::Schedule) {
    let scene = scene_in(text, dir);
    let mut schedule = build_schedule(&scene);
    std::fs::create_dir_all(dir.join("out")).expect("out dir");
    let (mut world, mut res) = world_for(scene, &dir.join("out"));
    schedule.run_preprocess(&mut world, &mut res).unwrap_or_else(|e| panic!("preprocess: {e}"));
    (world, res, schedule)
}

/// Preprocess, then every frame; returns each frame's image and the resources at the end.
fn play_frames(text: &str, dir: &Path) -> (World, Resources, Vec<Vec<Vec3>>) {
    let (mut world, mut res, mut schedule) = preprocess(text, dir);
    let mut frames = Vec::new();
    for t in res.frames.clone() {
        schedule.run_frame(&mut world, &mut res, t).unwrap_or_else(|e| panic!("frame {t}: {e}"));
        frames.push(res.framebuffer.clone());
    }
    (world, res, frames)
}

fn samples_of(world: &World) -> Vec<Sample> {
    let mut s: Vec<Sample> = world.query::<&Sample>().iter().copied().collect();
    s.sort_by_key(|s| s.id);
    s
}

type LightRow = (Light, Lifetime, Option<Vec<Vec3>>);

/// Each light's direction track, by light id (lights without one are left out).
fn dirs_of(world: &World) -> Vec<(u32, Lifetime, Vec<Vec3>)> {
    let mut d: Vec<_> = world.query::<(&Light, &Lifetime, &DirectionTrack)>().iter().map(|(l, t, d)| (l.id, *t, d.0.clone())).collect();
    d.sort_by_key(|d| d.0);
    d
}

fn lights_of(world: &World) -> Vec<LightRow> {
    let mut l: Vec<LightRow> =
        world.query::<(&Light, &Lifetime, Option<&RadianceTrack>)>().iter().map(|(l, t, tr)| (*l, *t, tr.map(|tr| tr.0.clone()))).collect();
    l.sort_by_key(|l| l.0.id);
    l
}

/// A 16×8 map with a gradient, a bright texel and a few black ones, written as EXR.
fn write_test_map(dir: &Path) -> Vec<Vec3> {
    let (w, h) = (16, 8);
    let texels: Vec<Vec3> = (0..w * h)
        .map(|k| {
            let (i, j) = (k % w, k / w);
            if (i + 3 * j) % 13 == 0 {
                Vec3::ZERO
            } else if (i, j) == (5, 2) {
                Vec3::new(60.0, 50.0, 40.0)
            } else {
                Vec3::new(0.3 + 0.1 * i as f32, 0.2 + 0.05 * (j * j) as f32, 0.4)
            }
        })
        .collect();
    write_exr(&dir.join("map.exr"), w, h, &texels).expect("write map");
    texels
}

const SMALL_GEOMETRY: &str = r#"camera: (eye: (0.0, 1.0, 5.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 8, height: 8),
    geometry: [ Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 10.0, albedo: (0.5, 0.5, 0.5)) ],
    output: (formats: []),"#;

// ---------------------------------------------------------------------------------------
// Samplers

#[test]
fn every_sampler_keeps_its_contract() {
    let dir = temp_dir("contract-sampler");
    let map = write_test_map(&dir);
    let (w, h) = (16usize, 8usize);
    // Every preset on the map under every interpolation: the contract holds for the
    // function the map is, binned by the cells the sampler declares.
    for (interpolation, (preset_name, preset)) in [Interpolation::Nearest, Interpolation::Bilinear]
        .into_iter()
        .flat_map(|i| SamplerConfig::presets().into_iter().map(move |p| (i, p)))
    {
        let name = format!("{preset_name} ({interpolation:?})");
        let env_map = EnvMap::new(w, h, map.clone()).with_interpolation(interpolation);
        let power: DVec3 = env_map.power();
        // Enough samples that a 10% bias of the uniform sampler (the noisiest) is > 4σ.
        let n = 1 << 16;
        let sampler = preset.with_samples_per_frame(n);
        let frames = 3;
        let text = format!(
            r#"Scene(name: "s", {SMALL_GEOMETRY} environment: Rotating(path: "map.exr", frames: {frames}, turns: 0.0, interpolation: {}),
                schedule: (seed: 3, sampler: {}, clusterer: PerFrame))"#,
            to_ron(&interpolation),
            to_ron(&sampler)
        );
        let (world, res, _) = preprocess(&text, &dir);
        let samples = samples_of(&world);
        assert!(!samples.is_empty(), "{name}: no samples");
        // Ids by the rule `t · N + k`, k < N, unique.
        let mut ids: Vec<u32> = samples.iter().map(|s| s.id).collect();
        ids.dedup();
        assert_eq!(ids.len(), samples.len(), "{name}: duplicate ids");
        for s in &samples {
            assert_eq!(s.id / n, s.frame, "{name}: id {} is not frame {} · {n} + k", s.id, s.frame);
            assert!(s.frame < res.frame_count);
            assert!(s.weight.is_finite() && luminance(s.weight) > 0.0, "{name}: weight {}", s.weight);
            assert!((s.dir.length() - 1.0).abs() < 1e-5, "{name}: direction {}", s.dir);
        }
        // Each frame's Σ weight estimates the frame's power without bias, in every channel:
        // within 4σ, σ from the frame's own weights (as if independent: conservative for
        // stratified points). Skipped samples count as weight 0.
        for t in 0..frames {
            for ch in 0..3 {
                let mut ws: Vec<f64> = samples.iter().filter(|s| s.frame == t).map(|s| s.weight[ch] as f64).collect();
                ws.resize(n as usize, 0.0);
                let sum: f64 = ws.iter().sum();
                let mean = sum / n as f64;
                let var = ws.iter().map(|w| (w - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
                let sigma = (n as f64 * var).sqrt();
                let want = power[ch];
                // A sampler whose energies are exact must hit the power itself (f32 weights).
                let bound = if sampler.exact_energy() { 1e-6 * want } else { 4.0 * sigma + 1e-5 * want };
                assert!((sum - want).abs() <= bound, "{name}, frame {t}, channel {ch}: Σ c = {sum}, power {want}, σ {sigma}");
            }
        }
        // Directions follow the sampler's own bin probabilities (chi-square, frame 0), binned
        // by the bins it declares. Every random sampler must state them; a deterministic one
        // without a density (the region samplers, exact in energy) has its own placement
        // tests (tests/regions.rs).
        let bins = sampler.bin_probabilities(&env_map);
        assert!(bins.is_some() || (sampler.exact_energy() && !sampler.uses_seed()), "{name}: no bin probabilities to test against");
        if let Some(bins) = bins {
            let first: Vec<&Sample> = samples.iter().filter(|s| s.frame == 0).collect();
            let mut observed = vec![0.0; bins.probabilities.len()];
            for s in &first {
                observed[bins.bin_of(s.dir)] += 1.0;
            }
            let expected: Vec<f64> = bins.probabilities.iter().map(|q| q * first.len() as f64).collect();
            let (stat, dof) = chi2(&observed, &expected);
            let pv = chi2_p_value(stat, dof);
            assert!(pv > 1e-4, "{name}: chi-square {stat:.1} on {dof} dof, p = {pv:.2e}");
        }
        // The preset's own budget: ids by the rule, and the same samples, bit for bit, on 1
        // and 2 threads and in a second run.
        let small = text.replace(&to_ron(&sampler), &to_ron(&preset));
        let bits = |s: &[Sample]| format!("{s:?}");
        let one = on_threads(1, || samples_of(&preprocess(&small, &dir).0));
        let two = on_threads(2, || samples_of(&preprocess(&small, &dir).0));
        let again = samples_of(&preprocess(&small, &dir).0);
        let own = preset.samples_per_frame();
        assert!(
            !one.is_empty() && one.iter().all(|s| s.id / own == s.frame && s.weight.is_finite()),
            "{name}: ids or weights at N = {own}"
        );
        assert_eq!(bits(&one), bits(&two), "{name}: samples depend on the thread count");
        assert_eq!(bits(&one), bits(&again), "{name}: samples differ between runs");
    }
}

// ---------------------------------------------------------------------------------------
// Clusterers

#[test]
fn every_clusterer_keeps_its_contract() {
    let dir = temp_dir("contract-clusterer");
    for (name, preset) in ClustererConfig::presets() {
        let text = format!(
            r#"Scene(name: "c", {SMALL_GEOMETRY}
                environment: SunSky(width: 32, height: 16, frames: 6, sun_path: [(90.0, 20.0), (200.0, 50.0)]),
                schedule: (seed: 5, sampler: Importance(samples: 1536, same_every_frame: {}), clusterer: {}))"#,
            preset.needs_same_points_every_frame(),
            to_ron(&preset)
        );
        let (world, res, _) = play_frames(&text, &dir);
        let samples = samples_of(&world);
        // More samples than two of k-means' fixed work chunks, so thread independence is
        // tested across chunk boundaries.
        assert!(samples.len() > 2 * dibl_ecs::systems::clustering::kmeans::CHUNK);
        let lights = lights_of(&world);
        let frames = res.frame_count;
        assert!(!lights.is_empty(), "{name}: no lights");
        let mut ids: Vec<u32> = lights.iter().map(|l| l.0.id).collect();
        ids.dedup();
        assert_eq!(ids.len(), lights.len(), "{name}: duplicate light ids");
        let mut members = 0u64;
        for (l, life, track) in &lights {
            assert!(l.dir.is_finite() && (l.dir.length() - 1.0).abs() < 1e-5, "{name}: light {} direction {}", l.id, l.dir);
            assert!(l.radiance.is_finite(), "{name}: light {} radiance", l.id);
            assert!(life.start <= life.end && life.end < frames, "{name}: lifetime {life:?}");
            assert!(l.members >= 1, "{name}: light {} has no members", l.id);
            if !preset.lights_persist() {
                assert_eq!(life.start, life.end, "{name} says its lights live one frame");
            }
            if let Some(tr) = track {
                assert_eq!(tr.len() as u32, life.frames(), "{name}: track length");
            }
            members += l.members as u64;
        }
        assert_eq!(members, samples.len() as u64, "{name}: members do not add up to the samples");
        // Direction tracks: one unit direction per frame of the lifetime; only a clusterer
        // that says its lights change direction makes them.
        let tracks = dirs_of(&world);
        assert!(tracks.is_empty() || preset.lights_jump(), "{name}: direction tracks from a clusterer whose lights do not move");
        for (id, life, d) in &tracks {
            assert_eq!(d.len() as u32, life.frames(), "{name}: light {id} direction track length");
            assert!(d.iter().all(|v| v.is_finite() && (v.length() - 1.0).abs() < 1e-5), "{name}: light {id} direction track {d:?}");
        }
        let sum_c = |it: &mut dyn Iterator<Item = &Sample>| it.map(|s| s.weight.as_dvec3()).sum::<DVec3>();
        let close = |a: DVec3, b: DVec3| (a - b).abs().max_element() <= 1e-5 * b.abs().max_element().max(1e-30);
        match preset.energy() {
            Energy::PerFrame => {
                for t in 0..frames {
                    let alive: DVec3 = lights
                        .iter()
                        .filter(|l| l.1.contains(t))
                        .map(|(l, life, tr)| tr.as_ref().map_or(l.radiance, |tr| tr[(t - life.start) as usize]).as_dvec3())
                        .sum();
                    let want = sum_c(&mut samples.iter().filter(|s| s.frame == t));
                    assert!(close(alive, want), "{name}, frame {t}: alive lights carry {alive}, the frame's samples {want}");
                }
            }
            Energy::Windowed { before, after } => {
                // Frame t's alive lights carry the mean of the frames' Σc over the window
                // [t − before, t + after] clipped to the sequence.
                let frame_sum = |f: u32| sum_c(&mut samples.iter().filter(|s| s.frame == f));
                for t in 0..frames {
                    let (lo, hi) = (t.saturating_sub(before), (t + after).min(frames - 1));
                    let want = (lo..=hi).map(frame_sum).sum::<DVec3>() / (hi - lo + 1) as f64;
                    let alive: DVec3 = lights
                        .iter()
                        .filter(|l| l.1.contains(t))
                        .map(|(l, life, tr)| tr.as_ref().map_or(l.radiance, |tr| tr[(t - life.start) as usize]).as_dvec3())
                        .sum();
                    assert!(close(alive, want), "{name}, frame {t}: alive lights carry {alive}, the window's mean {want}");
                }
            }
            Energy::Exact | Energy::Moment => {
                // Against the maps themselves: every frame's power, exactly, or (moments: a
                // cell's moment along its light is at most its power) at most and not nothing.
                let maps: Vec<(u32, DVec3)> = (0..frames).map(|t| (t, res.vem.load(t).expect("frame").0.power())).collect();
                for (t, want) in maps {
                    let alive: DVec3 = lights
                        .iter()
                        .filter(|l| l.1.contains(t))
                        .map(|(l, life, tr)| tr.as_ref().map_or(l.radiance, |tr| tr[(t - life.start) as usize]).as_dvec3())
                        .sum();
                    let holds = match preset.energy() {
                        Energy::Exact => close(alive, want),
                        _ => alive.cmple(want * (1.0 + 1e-5)).all() && alive.max_element() > 0.0,
                    };
                    assert!(holds, "{name}, frame {t}: alive lights carry {alive}, the map's power is {want}");
                }
            }
            Energy::OverLifetime => {
                let total: DVec3 = lights.iter().map(|(l, life, _)| l.radiance.as_dvec3() * life.frames() as f64).sum();
                let want = sum_c(&mut samples.iter());
                assert!(close(total, want), "{name}: Σ R·frames = {total}, Σ c = {want}");
            }
        }
        // What activation handed to shading in the last frame is what the lights say.
        let last = frames - 1;
        let alive: Vec<u32> = lights.iter().filter(|l| l.1.contains(last)).map(|l| l.0.id).collect();
        assert_eq!(res.active.ids, alive, "{name}: active lights of the last frame");
        let bits = |l: &[LightRow]| format!("{l:?}");
        let one = on_threads(1, || {
            let w = preprocess(&text, &dir).0;
            (lights_of(&w), dirs_of(&w))
        });
        let two = on_threads(2, || {
            let w = preprocess(&text, &dir).0;
            (lights_of(&w), dirs_of(&w))
        });
        assert_eq!(bits(&one.0), bits(&two.0), "{name}: lights depend on the thread count");
        assert_eq!(format!("{:?}", one.1), format!("{:?}", two.1), "{name}: direction tracks depend on the thread count");
    }
}

// ---------------------------------------------------------------------------------------
// Shading × every light source

/// Every light source a shader can be lit by: each clusterer preset on importance samples
/// (256 per frame); `None` for shaders that sample the environment themselves.
fn light_sources(shading: &ShadingConfig) -> Vec<Option<(&'static str, ClustererConfig)>> {
    if shading.uses_lights() {
        ClustererConfig::presets().into_iter().map(Some).collect()
    } else {
        vec![None]
    }
}

#[test]
fn every_shader_with_every_light_source_passes_the_white_furnace() {
    // Constant environment 1, albedo a = 0.5, a closed convex sphere: every surface pixel has
    // expected value a, and every background pixel shows exactly 1. The bound per
    // combination: the mean over surface pixels within min(a · 1.5/√M, a/5) of a, M the
    // estimator's samples per pixel (lights alive per frame, or spp); a · 1.5/√M is 3σ of the
    // mean of a cosine-weighted M-sample estimate (σ ≈ 1.3a/√M per pixel, less after
    // averaging), and the cap a/5 rejects every normalisation error (π, 2, 4π) by far.
    // With sub-pixel samples (box filter), pixels wholly on the sphere or wholly off it obey
    // the same rules; silhouette pixels mix the two.
    let dir = temp_dir("contract-furnace");
    let a = 0.5;
    for (shader, shading) in ShadingConfig::presets() {
        for (source, pixel_samples) in light_sources(&shading).into_iter().flat_map(|s| [(s.clone(), 1), (s, 4)]) {
            let clusterer = source.as_ref().map_or(ClustererConfig::PerFrame, |s| s.1.clone());
            let label = format!("{shader} × {}, {pixel_samples} rays/pixel", source.as_ref().map_or("its own samples", |s| s.0));
            let text = format!(
                r#"Scene(name: "furnace",
                    camera: (eye: (0.0, 0.0, 4.0), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 24, height: 24, pixel_samples: {pixel_samples}),
                    geometry: [ Sphere(center: (0.0, 0.0, 0.0), radius: 1.0, albedo: ({a}, {a}, {a}), segments: 32) ],
                    environment: Constant(radiance: (1.0, 1.0, 1.0), frames: 2),
                    output: (formats: []),
                    schedule: (seed: 11, sampler: Importance(samples: 256, same_every_frame: {}), clusterer: {}, shading: {}))"#,
                clusterer.needs_same_points_every_frame(),
                to_ron(&clusterer),
                to_ron(&shading)
            );
            let (_, res, frames) = play_frames(&text, &dir);
            let gb = res.gbuffer.as_ref().expect("G-buffer");
            let hits = hit_fractions(gb);
            let m = match shading.samples_per_pixel() {
                Some(spp) => spp as f64,
                None => {
                    let alive = &res.stats.lights_active;
                    alive.iter().map(|&x| x as f64).sum::<f64>() / alive.len() as f64
                }
            };
            let bound = (a * 1.5 / m.sqrt()).min(a / 5.0);
            for (t, img) in frames.iter().enumerate() {
                assert!(img.iter().all(|c| c.is_finite()), "{label}: non-finite pixel in frame {t}");
                let mut lit = Vec::new();
                for (&h, c) in hits.iter().zip(img) {
                    if h == 1.0 {
                        lit.push(luminance(*c) as f64);
                    } else if h == 0.0 {
                        assert_eq!(*c, Vec3::ONE, "{label}: background must show the environment");
                    }
                }
                assert!(lit.len() > 100, "{label}: the sphere covers {} pixels", lit.len());
                let mean = lit.iter().sum::<f64>() / lit.len() as f64;
                assert!((mean - a).abs() <= bound, "{label}, frame {t}: mean {mean:.4}, want {a} ± {bound:.4} (M = {m:.0})");
            }
        }
    }
}

/// Per image pixel, the fraction of its primary samples that hit geometry.
fn hit_fractions(gb: &dibl_ecs::resources::GBuffer) -> Vec<f64> {
    let s = gb.sub;
    let (w, h) = (gb.width / s, gb.height / s);
    (0..w * h)
        .map(|k| {
            let (i, j) = (k % w, k / w);
            let hit =
                (0..s * s).filter(|q| matches!(gb.pixels[(j * s + q / s) * gb.width + i * s + q % s], PrimaryHit::Hit { .. })).count();
            hit as f64 / (s * s) as f64
        })
        .collect()
}

#[test]
fn where_reuse_is_scheduled_it_is_bit_identical_to_tracing() {
    // A box over a ground plane under a moving sun: shadows everywhere. For every shader and
    // light source whose schedule keeps visibility masks, the frames equal those of tracing
    // every shadow ray (`--no-reuse`), bit for bit.
    // Also with sub-pixel samples (a mask bit per sample).
    let dir = temp_dir("contract-reuse");
    let mut checked = 0;
    for (shader, shading) in ShadingConfig::presets() {
        for (source, pixel_samples) in light_sources(&shading).into_iter().flat_map(|s| [(s.clone(), 1), (s, 9)]) {
            let clusterer = source.as_ref().map_or(ClustererConfig::PerFrame, |s| s.1.clone());
            let text = format!(
                r#"Scene(name: "reuse",
                    camera: (eye: (4.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 24, height: 16, pixel_samples: {pixel_samples}),
                    geometry: [
                        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
                        Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2)),
                    ],
                    environment: SunSky(width: 32, height: 16, frames: 4, sun_path: [(90.0, 20.0), (200.0, 40.0)]),
                    output: (formats: []),
                    schedule: (seed: 2, sampler: Importance(samples: 32, same_every_frame: {}), clusterer: {}, shading: {}))"#,
                clusterer.needs_same_points_every_frame(),
                to_ron(&clusterer),
                to_ron(&shading)
            );
            let scene = scene_in(&text, &dir);
            if !build_schedule(&scene).entries().iter().any(|e| e.system == "cache_visibility") {
                continue;
            }
            let label = format!("{shader} × {}, {pixel_samples} rays/pixel", source.as_ref().map_or("-", |s| s.0));
            let (_, _, with) = play_frames(&text, &dir);
            let (mut world, mut res, mut sched) = {
                let scene =
                    scene_in(&text, &dir).resolve(&dibl_ecs::scene::Overrides { no_reuse: true, ..Default::default() }).expect("resolve");
                let mut sched = build_schedule(&scene);
                std::fs::create_dir_all(dir.join("out")).expect("out dir");
                let (mut world, mut res) = world_for(scene, &dir.join("out"));
                sched.run_preprocess(&mut world, &mut res).expect("preprocess");
                (world, res, sched)
            };
            assert!(!sched.entries().iter().any(|e| e.system == "cache_visibility"));
            for (t, img) in with.iter().enumerate() {
                sched.run_frame(&mut world, &mut res, t as u32).expect("frame");
                let same = img.iter().zip(&res.framebuffer).all(|(x, y)| x.to_array().map(f32::to_bits) == y.to_array().map(f32::to_bits));
                assert!(same, "{label}: frame {t} differs with reuse");
            }
            checked += 1;
        }
    }
    assert!(checked >= 4, "reuse was scheduled for {checked} combinations only");
}

// ---------------------------------------------------------------------------------------
// The seed

/// Every family says truly whether its output depends on the schedule's seed (what
/// `compare --seeds` asks to know which variants to repeat): for every preset, another seed
/// changes the output exactly when `uses_seed` says so. Each family is tested on its own
/// input held fixed: the sampler on the map, the clusterer on the same samples, the shader on
/// the same active lights.
#[test]
fn every_family_says_truly_whether_it_uses_the_seed() {
    let dir = temp_dir("contract-seed");
    write_test_map(&dir);
    for (name, preset) in SamplerConfig::presets() {
        let text = |seed: u64| {
            format!(
                r#"Scene(name: "s", {SMALL_GEOMETRY} environment: Rotating(path: "map.exr", frames: 2, turns: 0.5),
                    schedule: (seed: {seed}, sampler: {}, clusterer: PerFrame))"#,
                to_ron(&preset)
            )
        };
        let (a, b) = (samples_of(&preprocess(&text(3), &dir).0), samples_of(&preprocess(&text(4), &dir).0));
        assert_eq!(format!("{a:?}") != format!("{b:?}"), preset.uses_seed(), "sampler {name}: uses_seed() = {}", preset.uses_seed());
    }
    let mut clusterers = ClustererConfig::presets();
    let mut own = dibl_ecs::systems::clustering::KMeans::paper(24);
    own.seed = Some(7);
    clusterers.push(("kmeans-own-seed", ClustererConfig::KMeans(own)));
    for (name, preset) in clusterers {
        let text = format!(
            r#"Scene(name: "c", {SMALL_GEOMETRY}
                environment: SunSky(width: 32, height: 16, frames: 4, sun_path: [(90.0, 20.0), (200.0, 50.0)]),
                schedule: (seed: 5, sampler: Importance(samples: 256, same_every_frame: {}), clusterer: {}))"#,
            preset.needs_same_points_every_frame(),
            to_ron(&preset)
        );
        let (world, _, _) = preprocess(&text, &dir);
        let samples = samples_of(&world);
        let lights = |seed: u64| {
            let (mut w, mut res) = world_for(scene_in(&text, &dir), &dir.join("out"));
            w.spawn_batch(samples.iter().map(|s| (*s,)));
            preset.build(seed).run(&mut w, &mut res).unwrap_or_else(|e| panic!("{name}: {e}"));
            format!("{:?}", lights_of(&w))
        };
        let (a, b) = (lights(5), lights(6));
        assert_eq!(a, lights(5), "{name}: lights differ between runs");
        assert_eq!(a != b, preset.uses_seed(), "clusterer {name}: uses_seed() = {}", preset.uses_seed());
    }
    for (name, preset) in ShadingConfig::presets() {
        let text = format!(
            r#"Scene(name: "sh", {SMALL_GEOMETRY}
                environment: SunSky(width: 32, height: 16, frames: 2, sun_path: [(90.0, 20.0), (200.0, 50.0)]),
                schedule: (seed: 5, sampler: Importance(samples: 16), clusterer: PerFrame, shading: {}))"#,
            to_ron(&preset)
        );
        let (mut world, mut res, mut schedule) = preprocess(&text, &dir);
        schedule.run_frame(&mut world, &mut res, 0).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut frame = |seed: u64| {
            preset.build(seed).run(&mut world, &mut res).unwrap_or_else(|e| panic!("{name}: {e}"));
            format!("{:?}", res.framebuffer)
        };
        let (a, b) = (frame(5), frame(6));
        assert_eq!(a, frame(5), "{name}: frames differ between runs");
        assert_eq!(a != b, preset.uses_seed(), "shader {name}: uses_seed() = {}", preset.uses_seed());
    }
}

/// The schedule combines its families' answers as `build_schedule` runs them: without
/// geometry nothing is lit and every pixel shows the environment, so no schedule draws and
/// every shader renders the same frames with any seed; with geometry each depends on the
/// seed exactly as `systems::uses_seed` says.
#[test]
fn a_schedule_uses_the_seed_as_its_scheduled_systems_do() {
    let dir = temp_dir("contract-seed-schedule");
    let text = |geometry: &str, shading: &ShadingConfig, seed: u64| {
        format!(
            r#"Scene(name: "g", camera: (eye: (0.0, 1.0, 5.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 8, height: 8),
                geometry: [{geometry}], output: (formats: []),
                environment: SunSky(width: 32, height: 16, frames: 2, sun_path: [(90.0, 20.0), (200.0, 50.0)]),
                schedule: (seed: {seed}, sampler: Importance(samples: 16), clusterer: PerFrame, shading: {}))"#,
            to_ron(shading)
        )
    };
    let plane = "Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 10.0, albedo: (0.5, 0.5, 0.5))";
    for (name, shading) in ShadingConfig::presets() {
        for geometry in ["", plane] {
            let uses = dibl_ecs::systems::uses_seed(&scene_in(&text(geometry, &shading, 1), &dir));
            assert_eq!(uses, !geometry.is_empty(), "{name}, geometry [{geometry}]: every preset with geometry draws from the seed");
            let (a, b) = (play_frames(&text(geometry, &shading, 1), &dir).2, play_frames(&text(geometry, &shading, 2), &dir).2);
            assert_eq!(a != b, uses, "{name}, geometry [{geometry}]: frames with seeds 1 and 2");
        }
    }
}
