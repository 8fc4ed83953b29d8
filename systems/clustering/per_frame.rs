//! `cluster_per_frame` — the trivial clusterer and the paper's baseline: each
//! sample becomes a light with lifetime `[t, t]` and radiance `c`, with the sample's id.
//!
//! No parameters.
//!
//! ```ron
//! clusterer: PerFrame,
//! ```

use crate::components::{Lifetime, Light, Sample};
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::Result;
use hecs::World;

/// Makes one single-frame light per sample.
pub struct ClusterPerFrame;

impl System for ClusterPerFrame {
    fn name(&self) -> &'static str {
        "cluster_per_frame"
    }

    fn role(&self) -> Role {
        Role::Clusterer
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let lights: Vec<(Light, Lifetime)> = world
            .query::<&Sample>()
            .iter()
            .map(|s| (Light { id: s.id, dir: s.dir, radiance: s.weight, members: 1 }, Lifetime { start: s.frame, end: s.frame }))
            .collect();
        res.stats.lights += lights.len() as u64;
        world.spawn_batch(lights);
        Ok(())
    }
}
