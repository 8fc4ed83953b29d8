//! Shading: the white furnace, exact shadows, the background's lat-long convention, and
//! the camera's handedness.

use crate::common::{run, scene_in, temp_dir, world_for};
use dibl_ecs::envmap::io::write_exr;
use dibl_ecs::envmap::{texel_center_dir, EnvMap};
use dibl_ecs::resources::{PrimaryHit, Resources};
use dibl_ecs::systems::{activation::ActivateLights, environment::LoadEnvironment, geometry::LoadGeometry, shading};
use glam::{Vec3, Vec3A};
use hecs::World;

/// Run a scene's preprocess systems by hand (environment, geometry, BVH, primary hits).
fn prepare(text: &str, name: &str) -> (World, Resources) {
    let dir = temp_dir(name);
    let (mut world, mut res) = world_for(scene_in(text, &dir), &dir.join("out"));
    run(
        &mut world,
        &mut res,
        &mut [&mut LoadEnvironment { all_frames: true }, &mut LoadGeometry, &mut shading::BuildBvh, &mut shading::TracePrimary],
    );
    (world, res)
}

fn shade(world: &mut World, res: &mut Resources, shadows: bool) {
    let mut s = shading::ShadingConfig::Tiles(shading::Tiles { tile_size: 8, shadows, masks: shading::Masks::OnBirth }).build(0);
    s.run(world, res).unwrap();
}

#[test]
fn white_furnace_sphere_reflects_its_albedo() {
    // Constant environment 1, albedo 0.5, convex sphere: every lit pixel → 0.5.
    let text = r#"Scene(name: "furnace",
        camera: (eye: (0.0, 0.0, 4.0), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 48, height: 48),
        geometry: [ Sphere(center: (0.0, 0.0, 0.0), radius: 1.0, albedo: (0.5, 0.5, 0.5), segments: 64) ],
        environment: Constant(radiance: (1.0, 1.0, 1.0)),
        schedule: (seed: 4, sampler: Importance(samples: 16384, xi: Stratified), clusterer: PerFrame))"#;
    let (mut world, mut res) = prepare(text, "furnace");
    let sched = res.scene.schedule.clone();
    let mut sampler = sched.sampler().build(sched.seed);
    let mut clusterer = sched.clusterer().build(sched.seed);
    run(&mut world, &mut res, &mut [sampler.as_mut(), clusterer.as_mut(), &mut ActivateLights::default()]);
    shade(&mut world, &mut res, true);
    let gb = res.gbuffer.as_ref().unwrap();
    let lit: Vec<f64> =
        gb.pixels.iter().zip(&res.framebuffer).filter(|(p, _)| matches!(p, PrimaryHit::Hit { .. })).map(|(_, c)| c.y as f64).collect();
    assert!(lit.len() > 500);
    let mean = lit.iter().sum::<f64>() / lit.len() as f64;
    assert!((mean - 0.5).abs() < 0.005, "mean lit radiance {mean}");
    // Self-shadowing of a convex object would darken the rim: no pixel far from 0.5.
    assert!(lit.iter().all(|&x| (x - 0.5).abs() < 0.1), "a pixel strays from 0.5");
}

#[test]
fn blocker_casts_an_exact_shadow() {
    // A light at atan(1/2) from the zenith over a ground plane with a floating box: a ground
    // point is black exactly when the ray towards the light hits the box, else it is
    // albedo/π · radiance · cos θ.
    let text = r#"Scene(name: "shadow",
        camera: (eye: (0.0, 20.0, 0.001), target: (0.0, 0.0, 0.0), up: (0.0, 0.0, -1.0), fov_y: 60.0, width: 64, height: 64),
        geometry: [
            Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 40.0, albedo: (0.6, 0.6, 0.6)),
            Box(min: (-2.0, 3.0, -2.0), max: (2.0, 4.0, 2.0), albedo: (0.2, 0.2, 0.2)),
        ],
        environment: Constant(radiance: (0.0, 0.0, 0.0)),
        schedule: (sampler: Importance(samples: 1), clusterer: PerFrame))"#;
    let (mut world, mut res) = prepare(text, "shadow");
    res.active.ids.push(0);
    let light = Vec3A::new(1.0, 2.0, 0.0).normalize();
    res.active.dirs.push(light);
    res.active.radiance.push(Vec3::splat(2.0));
    shade(&mut world, &mut res, true);
    let (w, cam) = (64usize, res.camera);
    let accel = res.accel.as_ref().unwrap();
    let mut checked = (0, 0);
    for (k, c) in res.framebuffer.iter().enumerate() {
        let d = cam.ray_dir((k % w) as f32 + 0.5, (k / w) as f32 + 0.5);
        let hit = accel.intersect(cam.eye.into(), d.into()).unwrap();
        let p = Vec3A::from(cam.eye) + hit.t * Vec3A::from(d);
        if p.y.abs() > 1e-3 {
            continue; // the box's top face
        }
        let blocked = |q: Vec3A| slab_hit(q, light, Vec3A::new(-2.0, 3.0, -2.0), Vec3A::new(2.0, 4.0, 2.0));
        let inside = blocked(p);
        let e = 0.05;
        if [Vec3A::X, Vec3A::Z, -Vec3A::X, -Vec3A::Z].iter().any(|&o| blocked(p + e * o) != inside) {
            continue; // within float noise of the shadow's edge
        }
        let lit = 0.6 / std::f32::consts::PI * 2.0 * light.y;
        if inside {
            assert_eq!(c.y, 0.0, "pixel {k} under the box is lit");
            checked.0 += 1;
        } else {
            assert!((c.y - lit).abs() < 1e-5, "pixel {k} outside the shadow: {} vs {lit}", c.y);
            checked.1 += 1;
        }
    }
    assert!(checked.0 > 20 && checked.1 > 200, "{checked:?}");
    // Without shadows the footprint is lit: the shadow came from the shadow rays.
    shade(&mut world, &mut res, false);
    assert!(res.framebuffer.iter().filter(|c| c.y == 0.0).count() < checked.0);
}

/// Does the ray `o + s·d`, s > 0, hit the box [lo, hi]?
fn slab_hit(o: Vec3A, d: Vec3A, lo: Vec3A, hi: Vec3A) -> bool {
    let inv = d.recip();
    let (t0, t1) = ((lo - o) * inv, (hi - o) * inv);
    let (tmin, tmax) = (t0.min(t1).max_element(), t0.max(t1).min_element());
    tmax >= tmin.max(0.0)
}

#[test]
fn background_pixels_show_the_environment_in_their_direction() {
    // An asymmetric map with a distinct value per texel, no geometry. A camera looking along
    // +X sees texel (W/4, H/2) at its centre pixel (docs/design.md §2: u = atan2(x, −z)/2π).
    let dir = temp_dir("background");
    let (w, h) = (16usize, 8usize);
    let texels: Vec<Vec3> = (0..w * h).map(|k| Vec3::new(k as f32, (k % w) as f32, (k / w) as f32)).collect();
    write_exr(&dir.join("map.exr"), w, h, &texels).unwrap();
    let map = EnvMap::new(w, h, texels.clone());
    for (target, texel) in [((1.0, 0.0, 0.0), (w / 4, h / 2)), ((0.0, 0.0, 1.0), (w / 2, h / 2)), ((-1.0, 0.0, 0.0), (3 * w / 4, h / 2))] {
        let text = format!(
            r#"Scene(name: "bg", camera: (eye: (0.0, 0.0, 0.0), target: ({:.1}, -0.01, {:.1}), fov_y: 90.0, width: 33, height: 33),
            environment: Static(path: "map.exr"), schedule: (sampler: Importance(samples: 1), clusterer: PerFrame))"#,
            target.0, target.2
        );
        let (mut world, mut res) = world_for(scene_in(&text, &dir), &dir.join("out"));
        run(&mut world, &mut res, &mut [&mut LoadEnvironment { all_frames: true }, &mut shading::TracePrimary]);
        assert!(res.accel.is_none());
        shade(&mut world, &mut res, true);
        let centre = res.framebuffer[16 * 33 + 16];
        assert_eq!(centre, map.texel(texel.0, texel.1), "looking at {target:?}");
        // Every pixel equals the map along its ray.
        for (k, c) in res.framebuffer.iter().enumerate() {
            let d = res.camera.ray_dir((k % 33) as f32 + 0.5, (k / 33) as f32 + 0.5);
            assert_eq!(*c, map.lookup(d));
        }
    }
    // The texel centre mapping agrees with the lookup.
    assert_eq!(map.lookup(texel_center_dir(3, 2, w, h)), map.texel(3, 2));
}

#[test]
fn object_at_plus_x_appears_in_the_right_half() {
    let text = r#"Scene(name: "handed",
        camera: (eye: (0.0, 0.0, 0.0), target: (0.0, 0.0, -1.0), fov_y: 60.0, width: 40, height: 20),
        geometry: [ Sphere(center: (3.0, 0.0, -10.0), radius: 1.0, albedo: (0.5, 0.5, 0.5)) ],
        environment: Constant(radiance: (1.0, 1.0, 1.0)),
        schedule: (sampler: Importance(samples: 1), clusterer: PerFrame))"#;
    let (_world, res) = prepare(text, "handed");
    let gb = res.gbuffer.as_ref().unwrap();
    let hits: Vec<usize> = (0..gb.pixels.len()).filter(|&k| matches!(gb.pixels[k], PrimaryHit::Hit { .. })).collect();
    assert!(!hits.is_empty());
    assert!(hits.iter().all(|&k| k % 40 >= 20), "hits must all be in the right half");
}

#[test]
fn tiny_and_huge_scenes_have_no_shadow_acne() {
    // The same lit ground plane at scale 1e-4 and 1e4: a light at 45° must light every
    // ground pixel (no self-shadowing from a ray offset that does not scale).
    for s in [1e-4f32, 1.0, 1e4] {
        let text = format!(
            r#"Scene(name: "scale", camera: (eye: (0.0, {e}, {z}), target: (0.0, 0.0, 0.0), fov_y: 50.0, width: 32, height: 32),
            geometry: [ Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: {size}, albedo: (0.5, 0.5, 0.5)) ],
            environment: Constant(radiance: (0.0, 0.0, 0.0)), schedule: (sampler: Importance(samples: 1), clusterer: PerFrame))"#,
            e = 3.0 * s,
            z = 4.0 * s,
            size = 1000.0 * s
        );
        let (mut world, mut res) = prepare(&text, "scale");
        res.active.ids.push(0);
        res.active.dirs.push(Vec3A::new(0.3, 1.0, 0.2).normalize());
        res.active.radiance.push(Vec3::ONE);
        shade(&mut world, &mut res, true);
        let gb = res.gbuffer.as_ref().unwrap();
        for (p, c) in gb.pixels.iter().zip(&res.framebuffer) {
            if let PrimaryHit::Hit { .. } = p {
                assert!(c.y > 0.0, "acne at scale {s}");
            }
        }
    }
}

#[test]
fn beam_culling_of_shadow_bundles_changes_no_pixel() {
    // The church scene's first frame with per-frame lights, shaded with the tile beam cull and
    // with culling disabled (one unbounded mesh box): identical pixels, fewer rays traced.
    use dibl_ecs::scene::{EnvironmentConfig, Scene};
    let mut scene = Scene::load(std::path::Path::new("scenes/sun-sky.ron")).unwrap().with_variant("per-frame").unwrap();
    if let EnvironmentConfig::SunSky { frames, .. } = &mut scene.environment {
        *frames = 2;
    }
    // Re-derive the frame count from the edited environment.
    let env = scene.environment.clone();
    scene.set_environment(env);
    let dir = temp_dir("beam");
    let (mut world, mut res) = world_for(scene, &dir);
    let sched = res.scene.schedule.clone();
    let mut sampler = sched.sampler().build(sched.seed);
    let mut clusterer = sched.clusterer().build(sched.seed);
    run(
        &mut world,
        &mut res,
        &mut [
            &mut LoadEnvironment { all_frames: true },
            &mut LoadGeometry,
            sampler.as_mut(),
            clusterer.as_mut(),
            &mut shading::BuildBvh,
            &mut shading::TracePrimary,
            &mut ActivateLights::default(),
        ],
    );
    shade(&mut world, &mut res, true);
    let (culled, culled_rays) = (res.framebuffer.clone(), res.stats.shadow_rays[0]);
    res.accel.as_mut().unwrap().mesh_boxes = vec![(Vec3A::splat(f32::MIN), Vec3A::splat(f32::MAX))];
    shade(&mut world, &mut res, true);
    assert!(culled == res.framebuffer, "culling changed pixels");
    assert!(culled_rays < res.stats.shadow_rays[1], "the cull traced {culled_rays} rays, tracing all {}", res.stats.shadow_rays[1]);
}

#[test]
fn pixel_samples_box_filter_a_pixel_to_its_coverage() {
    // A square facing the camera, its left edge at x = 0.37 crossing the image vertically,
    // under a constant environment 1: every sample on the square shades to the same v (same
    // normal, same lights), every other sample shows 1. So each pixel is exactly
    // v·f + (1 − f), f the fraction of its samples on the square; with 4 × 4 strata the mean f
    // along the edge column is the analytic coverage of that column's pixels.
    let scene = |n: u32| {
        format!(
            r#"Scene(name: "edge",
            camera: (eye: (0.0, 0.0, 4.0), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 32, height: 24, pixel_samples: {n}),
            geometry: [ Plane(center: (2.37, 0.0, 0.0), normal: (0.0, 0.0, 1.0), size: 4.0, albedo: (0.5, 0.5, 0.5)) ],
            environment: Constant(radiance: (1.0, 1.0, 1.0)),
            schedule: (seed: 4, sampler: Importance(samples: 64), clusterer: PerFrame))"#
        )
    };
    let render = |n: u32| {
        let (mut world, mut res) = prepare(&scene(n), &format!("edge-{n}"));
        let sched = res.scene.schedule.clone();
        let mut sampler = sched.sampler().build(sched.seed);
        let mut clusterer = sched.clusterer().build(sched.seed);
        run(&mut world, &mut res, &mut [sampler.as_mut(), clusterer.as_mut(), &mut ActivateLights::default()]);
        shade(&mut world, &mut res, false);
        let gb = res.gbuffer.as_ref().unwrap();
        let v = gb.pixels.iter().zip(&res.framebuffer).find(|(p, _)| matches!(p, PrimaryHit::Hit { .. })).map(|(_, c)| c.y);
        (res.framebuffer.clone(), v, res.camera)
    };
    let (one, v1, _) = render(1);
    let v1 = v1.expect("the square is in view");
    assert!(one.iter().all(|c| c.y == v1 || c.y == 1.0), "one ray per pixel: every pixel is either the square or the sky");
    let (img, _, cam) = render(16);
    // The edge's image column: x = 0.37 at depth 4 on a 32-wide image.
    let half_w = 4.0 * (20f32).to_radians().tan() * 32.0 / 24.0;
    let edge = (0.37 / half_w + 1.0) * 0.5 * cam.width as f32;
    let col = edge.floor() as usize;
    let coverage = 1.0 - edge.fract();
    let (mut sum, mut rows) = (0.0f32, 0);
    for y in 0..cam.height as usize {
        let f = (1.0 - img[y * 32 + col].y) / (1.0 - v1);
        assert!((-1e-4..=1.0 + 1e-4).contains(&f), "row {y}: coverage {f}");
        // A whole number of sixteenths: each sample counts 1/16.
        assert!((f * 16.0 - (f * 16.0).round()).abs() < 1e-3, "row {y}: {f} is not a box filter of 16 samples");
        sum += f;
        rows += 1;
    }
    let mean = sum / rows as f32;
    assert!(mean > 0.02 && mean < 0.98, "the edge column is a mix: {mean}");
    assert!((mean - coverage).abs() < 0.06, "mean coverage of the edge column {mean}, exact {coverage}");
    // Away from the edge, pixels are whole: the same values as with one ray.
    for y in 0..24 {
        assert_eq!(img[y * 32 + 2].y, 1.0);
        assert!((img[y * 32 + 30].y - v1).abs() < 1e-6);
    }
}
