//! The schedule: an ordered list of named systems in three stages, built from the scene
//! file by [`crate::systems::build_schedule`]. A system the scene does not need is never
//! added, so the schedule is also the answer to "what will this run?" (`dibl-ecs plan`).

use crate::resources::Resources;
use crate::Result;
use hecs::World;
use std::time::Instant;

/// A system: one job over the world and the resources.
pub trait System: Send {
    /// Name as printed in the plan and in `run.json` (e.g. `sample_importance`).
    fn name(&self) -> &'static str;
    /// Parameters, one line, as printed in the plan (e.g. `samples=128 xi=Independent`).
    fn params(&self) -> String {
        String::new()
    }
    /// Run once (preprocess and finish stages) or once per frame `res.frame` (per-frame stage).
    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()>;
}

/// When a system runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Once, before the first frame: load, sample, cluster, make lights, build the BVH.
    Preprocess,
    /// Once per frame: activate, shade, write.
    PerFrame,
    /// Once, after the last frame: animations and the run report.
    Finish,
}

/// The systems of a run, by stage, in run order.
#[derive(Default)]
pub struct Schedule {
    /// Preprocess stage.
    pub preprocess: Vec<Box<dyn System>>,
    /// Per-frame stage.
    pub per_frame: Vec<Box<dyn System>>,
    /// Finish stage.
    pub finish: Vec<Box<dyn System>>,
    /// Systems the scene does not need, each with the reason it was left out.
    pub left_out: Vec<(&'static str, &'static str)>,
}

impl Schedule {
    /// Append a system to a stage.
    pub fn add(&mut self, stage: Stage, system: impl System + 'static) -> &mut Self {
        self.stage_mut(stage).push(Box::new(system));
        self
    }

    /// Record a system left out of the schedule and why (printed by the plan).
    pub fn leave_out(&mut self, system: &'static str, why: &'static str) -> &mut Self {
        self.left_out.push((system, why));
        self
    }

    /// Append an already boxed system to a stage.
    pub fn add_boxed(&mut self, stage: Stage, system: Box<dyn System>) -> &mut Self {
        self.stage_mut(stage).push(system);
        self
    }

    fn stage_mut(&mut self, stage: Stage) -> &mut Vec<Box<dyn System>> {
        match stage {
            Stage::Preprocess => &mut self.preprocess,
            Stage::PerFrame => &mut self.per_frame,
            Stage::Finish => &mut self.finish,
        }
    }

    /// Every scheduled system as `(stage, name, parameters)`, in run order; stages are
    /// named `preprocess`, `per_frame`, `finish` (as in `run.json`).
    pub fn entries(&self) -> Vec<(String, String, String)> {
        [("preprocess", &self.preprocess), ("per_frame", &self.per_frame), ("finish", &self.finish)]
            .iter()
            .flat_map(|(stage, systems)| systems.iter().map(move |s| (stage.to_string(), s.name().to_string(), s.params())))
            .collect()
    }

    /// The plan as text: one line per system with its parameters.
    pub fn describe(&self) -> String {
        let mut out = String::new();
        for (title, systems) in [("preprocess (once)", &self.preprocess), ("per frame", &self.per_frame), ("finish (once)", &self.finish)] {
            out.push_str(title);
            out.push_str(":\n");
            if systems.is_empty() {
                out.push_str("  (none)\n");
            }
            for s in systems {
                out.push_str(&format!("  {:<20} {}\n", s.name(), s.params()));
            }
        }
        if !self.left_out.is_empty() {
            out.push_str("left out:\n");
            for (name, why) in &self.left_out {
                out.push_str(&format!("  {name}: {why}\n"));
            }
        }
        out
    }

    /// Run the preprocess stage.
    pub fn run_preprocess(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        self.run_preprocess_with(world, res, |_| {})
    }

    /// Run the preprocess stage, calling `starting(name)` before each system (for progress).
    pub fn run_preprocess_with(&mut self, world: &mut World, res: &mut Resources, mut starting: impl FnMut(&str)) -> Result<()> {
        for s in &mut self.preprocess {
            starting(s.name());
            let t0 = Instant::now();
            s.run(world, res)?;
            res.timings.preprocess.push((s.name().to_string(), t0.elapsed().as_secs_f64()));
        }
        Ok(())
    }

    /// Run the per-frame stage for frame `t`.
    pub fn run_frame(&mut self, world: &mut World, res: &mut Resources, t: u32) -> Result<()> {
        res.frame = t;
        for s in &mut self.per_frame {
            let t0 = Instant::now();
            s.run(world, res)?;
            res.timings.per_frame.entry(s.name().to_string()).or_default().push(t0.elapsed().as_secs_f64());
        }
        Ok(())
    }

    /// Run the finish stage.
    pub fn run_finish(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        for s in &mut self.finish {
            let t0 = Instant::now();
            s.run(world, res)?;
            res.timings.finish.push((s.name().to_string(), t0.elapsed().as_secs_f64()));
        }
        Ok(())
    }
}
