//! `activate_lights` — light-lifetime activation. Per frame `t`, a light is alive when
//! `start ≤ t ≤ end` (inclusive). Alive lights get the [`Active`] marker (others lose it),
//! and [`ActiveLights`](crate::resources::ActiveLights) is filled in light-id order with the
//! radiance that applies at `t` (the light's [`RadianceTrack`] entry if it has one).
//!
//! No parameters.

use crate::components::{Active, Lifetime, Light, RadianceTrack};
use crate::resources::Resources;
use crate::schedule::System;
use crate::Result;
use glam::Vec3;
use hecs::{CommandBuffer, Entity, World};

/// Marks the lights alive in the current frame and lists them for shading.
pub struct ActivateLights;

impl System for ActivateLights {
    fn name(&self) -> &'static str {
        "activate_lights"
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let t = res.frame;
        let mut cmd = CommandBuffer::new();
        let mut alive: Vec<(u32, Vec3, Vec3)> = Vec::new();
        for (e, light, life, track, active) in world.query::<(Entity, &Light, &Lifetime, Option<&RadianceTrack>, Option<&Active>)>().iter()
        {
            let on = life.contains(t);
            if on {
                let radiance = track.and_then(|tr| tr.0.get((t - life.start) as usize).copied()).unwrap_or(light.radiance);
                alive.push((light.id, light.dir, radiance));
            }
            match (on, active.is_some()) {
                (true, false) => cmd.insert_one(e, Active),
                (false, true) => cmd.remove_one::<Active>(e),
                _ => {}
            }
        }
        cmd.run_on(world);
        alive.sort_unstable_by_key(|a| a.0);
        let act = &mut res.active;
        act.clear();
        for (id, dir, radiance) in alive {
            act.ids.push(id);
            act.dirs.push(dir.into());
            act.radiance.push(radiance);
        }
        res.stats.lights_active.push(act.len() as u32);
        Ok(())
    }
}
