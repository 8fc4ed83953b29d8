//! The schedule: an ordered list of named systems in three stages, built from the scene
//! file by [`crate::systems::build_schedule`]. A system the scene does not need is never
//! added, so the schedule is also the answer to "what will this run?" (`dibl-ecs plan`).

use crate::resources::Resources;
use crate::Result;
use hecs::World;
use serde::Serialize;
use std::time::Instant;

/// A system: one job over the world and the resources.
pub trait System: Send {
    /// Name as printed in the plan and in `run.json` (e.g. `sample_importance`).
    fn name(&self) -> &'static str;
    /// What the system is for; the framework (costs in `compare`, rays per second in the
    /// summary) asks this instead of comparing names.
    fn role(&self) -> Role;
    /// Parameters as data: the system's own serde parameter type, serialised (an object
    /// becomes `k=v` pairs in the plan), or a short description. Recorded in `run.json`.
    fn params(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    /// Run once (preprocess and finish stages) or once per frame `res.frame` (per-frame stage).
    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()>;
}

/// The serialised form of a system's parameter type, for [`System::params`].
pub fn params_of(p: &impl Serialize) -> serde_json::Value {
    serde_json::to_value(p).unwrap_or(serde_json::Value::Null)
}

/// [`params_of`] with the seed the system resolved at build time added as `seed` (in
/// place, where the parameters have their own optional `seed`).
pub fn params_with_seed(p: &impl Serialize, seed: u64) -> serde_json::Value {
    let mut v = params_of(p);
    v["seed"] = seed.into();
    v
}

/// What a system is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Loads or builds what every method of a scene shares: environment frames, meshes,
    /// the BVH, primary hits, lights from a file. Not counted as a method's cost.
    Setup,
    /// Draws samples from the environment frames.
    Sampler,
    /// Turns samples into lights.
    Clusterer,
    /// Selects the lights alive in the current frame.
    Activation,
    /// Shadow tests made ahead of shading (counted with shading).
    Visibility,
    /// Shades the current frame into the framebuffer.
    Shader,
    /// Scores frames against ground truth.
    Metrics,
    /// Writes files.
    Output,
}

impl Role {
    /// True for the work a method is charged for in `compare`: sampling, clustering,
    /// activation and shading; not the shared setup, scoring or file writing.
    pub fn is_method_cost(self) -> bool {
        !matches!(self, Role::Setup | Role::Metrics | Role::Output)
    }

    /// True for the systems that trace shadow rays and shade (the rays-per-second line).
    pub fn renders(self) -> bool {
        matches!(self, Role::Visibility | Role::Shader)
    }
}

/// Parameters as one line: an object's `k=v` pairs in order, a string as it is.
pub fn params_line(p: &serde_json::Value) -> String {
    fn value(v: &serde_json::Value) -> String {
        match v {
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Null => "None".into(),
            // An enum variant with data serialises as {"Variant": {..}}.
            serde_json::Value::Object(m) if m.len() == 1 => {
                let (k, inner) = m.iter().next().map(|(k, v)| (k.clone(), v)).unwrap_or_default();
                format!("{k}({})", params_line(inner).replace(' ', ", "))
            }
            other => other.to_string(),
        }
    }
    match p {
        serde_json::Value::Object(m) => m.iter().map(|(k, v)| format!("{k}={}", value(v))).collect::<Vec<_>>().join(" "),
        serde_json::Value::Null => String::new(),
        other => value(other),
    }
}

/// One scheduled system, as `run.json` records it.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct PlanEntry {
    /// `preprocess`, `per_frame` or `finish`.
    pub stage: String,
    /// The system's name.
    pub system: String,
    /// What it is for.
    pub role: Role,
    /// Its parameters ([`System::params`]).
    pub params: serde_json::Value,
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
    pub left_out: Vec<(String, String)>,
}

impl Schedule {
    /// Append a system to a stage.
    pub fn add(&mut self, stage: Stage, system: impl System + 'static) -> &mut Self {
        self.stage_mut(stage).push(Box::new(system));
        self
    }

    /// Record a system left out of the schedule and why (printed by the plan).
    pub fn leave_out(&mut self, system: impl Into<String>, why: impl Into<String>) -> &mut Self {
        self.left_out.push((system.into(), why.into()));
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

    /// Every scheduled system in run order, as recorded in `run.json`.
    pub fn entries(&self) -> Vec<PlanEntry> {
        [("preprocess", &self.preprocess), ("per_frame", &self.per_frame), ("finish", &self.finish)]
            .iter()
            .flat_map(|(stage, systems)| {
                systems.iter().map(move |s| PlanEntry {
                    stage: stage.to_string(),
                    system: s.name().to_string(),
                    role: s.role(),
                    params: s.params(),
                })
            })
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
                out.push_str(&format!("  {:<20} {}\n", s.name(), params_line(&s.params())));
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
        self.run_preprocess_with(world, res, |_| Ok(()))
    }

    /// Run the preprocess stage, calling `starting(name)` before each system (for progress;
    /// an error from it, such as an interrupt, stops the stage).
    pub fn run_preprocess_with(
        &mut self,
        world: &mut World,
        res: &mut Resources,
        mut starting: impl FnMut(&str) -> Result<()>,
    ) -> Result<()> {
        for s in &mut self.preprocess {
            starting(s.name())?;
            let secs = run_timed(s.as_mut(), world, res)?;
            res.timings.preprocess.push((s.name().to_string(), secs));
        }
        Ok(())
    }

    /// Run the per-frame stage for frame `t`.
    pub fn run_frame(&mut self, world: &mut World, res: &mut Resources, t: u32) -> Result<()> {
        res.frame = t;
        for s in &mut self.per_frame {
            let secs = run_timed(s.as_mut(), world, res)?;
            res.timings.per_frame.entry(s.name().to_string()).or_default().push(secs);
        }
        Ok(())
    }

    /// Run the finish stage.
    pub fn run_finish(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        for s in &mut self.finish {
            let secs = run_timed(s.as_mut(), world, res)?;
            res.timings.finish.push((s.name().to_string(), secs));
        }
        Ok(())
    }
}

/// Run one system, record its role, and return its wall time in seconds.
fn run_timed(s: &mut dyn System, world: &mut World, res: &mut Resources) -> Result<f64> {
    let t0 = Instant::now();
    s.run(world, res)?;
    res.timings.roles.insert(s.name().to_string(), s.role());
    Ok(t0.elapsed().as_secs_f64())
}
