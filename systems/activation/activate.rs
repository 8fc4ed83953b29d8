//! `activate_lights` — light-lifetime activation. Per frame `t`, a light is alive when
//! `start ≤ t ≤ end` (inclusive). [`ActiveLights`](crate::resources::ActiveLights) is
//! filled with the alive lights in light-id order, with the radiance that applies at `t`
//! (the light's [`RadianceTrack`] entry if it has one) and the direction that applies at `t`
//! (its [`DirectionTrack`] entry if it has one). No component is added or removed:
//! a marker would move every light between archetypes each frame, and nothing reads it.
//!
//! No parameters.

use crate::components::{DirectionTrack, Lifetime, Light, RadianceTrack};
use crate::resources::{ActiveLights, Resources};
use crate::schedule::{Role, System};
use crate::Result;
use glam::Vec3;
use hecs::World;

/// Lists the lights alive in the current frame for shading.
#[derive(Default)]
pub struct ActivateLights {
    /// The quantum of the exact sum, once computed (from every light of the run).
    quantum: Option<f64>,
    /// The previous rendered frame's `(id, direction bits)`, to count the new lights.
    before: std::collections::HashMap<u32, [u32; 3]>,
}

impl System for ActivateLights {
    fn name(&self) -> &'static str {
        "activate_lights"
    }

    fn role(&self) -> Role {
        Role::Activation
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let t = res.frame;
        // Over every light of the run (not only the rendered frames'), so that a shard sums
        // with the quantum of the full run.
        let quantum = *self.quantum.get_or_insert_with(|| {
            let mut q = world.query::<(&Light, Option<&RadianceTrack>)>();
            let bound: f64 = q.iter().filter(|(_, track)| track.is_none()).map(|(l, _)| l.radiance.abs().max_element() as f64).sum();
            ActiveLights::quantum_for(bound)
        });
        let mut alive: Vec<(u32, Vec3, Vec3, bool)> = Vec::new();
        let mut query = world.query::<(&Light, &Lifetime, Option<&RadianceTrack>, Option<&DirectionTrack>)>();
        for (light, life, track, dirs) in query.iter() {
            if life.contains(t) {
                let k = (t - life.start) as usize;
                let radiance = track.and_then(|tr| tr.0.get(k).copied()).unwrap_or(light.radiance);
                let dir = dirs.and_then(|d| d.0.get(k).copied()).unwrap_or(light.dir);
                alive.push((light.id, dir, radiance, track.is_some()));
            }
        }
        alive.sort_unstable_by_key(|a| a.0);
        let act = &mut res.active;
        act.clear();
        act.quantum = quantum;
        let mut now = std::collections::HashMap::with_capacity(alive.len());
        let mut new = 0;
        for (id, dir, radiance, tracked) in alive {
            let bits = dir.to_array().map(f32::to_bits);
            new += u32::from(self.before.get(&id) != Some(&bits));
            now.insert(id, bits);
            act.ids.push(id);
            act.dirs.push(dir.into());
            act.radiance.push(radiance);
            act.tracked.push(tracked);
        }
        self.before = now;
        res.stats.lights_active.push(act.len() as u32);
        res.stats.lights_new.push(new);
        Ok(())
    }
}
