//! Light-lifetime activation: inclusive boundaries, id order, per-frame radiance tracks.

use crate::common::{scene_in, temp_dir, world_for};
use dibl_ecs::components::{Lifetime, Light, RadianceTrack};
use dibl_ecs::schedule::System;
use dibl_ecs::systems::activation::ActivateLights;
use glam::Vec3;

#[test]
fn lifetimes_are_inclusive_and_lights_come_in_id_order() {
    let dir = temp_dir("activation");
    let text = r#"Scene(name: "a", camera: (eye: (0.0, 0.0, 1.0), target: (0.0, 0.0, 0.0), fov_y: 40.0, width: 2, height: 2),
        environment: Constant(radiance: (1.0, 1.0, 1.0), frames: 10), schedule: (sampler: Importance(samples: 1), clusterer: PerFrame))"#;
    let (mut world, mut res) = world_for(scene_in(text, &dir), &dir);
    let light = |id: u32| Light { id, dir: Vec3::Y, radiance: Vec3::splat(id as f32), members: 1 };
    world.spawn((light(7), Lifetime { start: 2, end: 4 }));
    world.spawn((light(3), Lifetime { start: 0, end: 0 }));
    world.spawn((light(5), Lifetime { start: 4, end: 9 }));
    world.spawn((light(1), Lifetime { start: 3, end: 5 }, RadianceTrack(vec![Vec3::splat(10.0), Vec3::splat(11.0), Vec3::splat(12.0)])));
    let expect: [&[u32]; 10] = [&[3], &[], &[7], &[1, 7], &[1, 5, 7], &[1, 5], &[5], &[5], &[5], &[5]];
    for (t, ids) in expect.iter().enumerate() {
        res.frame = t as u32;
        ActivateLights::default().run(&mut world, &mut res).unwrap();
        assert_eq!(res.active.ids, *ids, "frame {t}");
        assert_eq!(res.active.len(), ids.len(), "active lights at frame {t}");
        assert_eq!((res.active.dirs.len(), res.active.radiance.len()), (ids.len(), ids.len()), "active columns at frame {t}");
        if let Some(k) = res.active.ids.iter().position(|&id| id == 1) {
            assert_eq!(res.active.radiance[k], Vec3::splat(10.0 + (t - 3) as f32), "track entry at frame {t}");
        }
    }
    assert_eq!(res.stats.lights_active, vec![1, 0, 1, 2, 3, 2, 1, 1, 1, 1]);
}
