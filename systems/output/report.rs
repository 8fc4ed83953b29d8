//! `write_run_report` — `run.json`: what ran, with which parameters, how long each system
//! took, what it produced.

use crate::io::write_bytes_atomic;
use crate::resources::{Resources, Stats, Timings};
use crate::scene::ScheduleConfig;
use crate::schedule::{PlanEntry, Role, System};
use crate::{Error, Result};
use hecs::World;
use serde::Serialize;
use std::collections::BTreeMap;

/// The contents of `run.json`.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// `dibl-ecs` version.
    pub version: String,
    /// Scene file.
    pub scene: String,
    /// Scene name.
    pub name: String,
    /// Selected variant.
    pub variant: String,
    /// The selected schedule as configured.
    pub schedule: ScheduleConfig,
    /// The systems that ran, with their roles and parameters.
    pub plan: Vec<PlanEntry>,
    /// Frames of the VEM.
    pub frame_count: u32,
    /// Frames rendered, `[start, end)`.
    pub frames: (u32, u32),
    /// Pixel sampling of the shaded frames.
    pub pixel_filter: String,
    /// Rayon threads.
    pub threads: usize,
    /// Counters.
    pub stats: Stats,
    /// Total shadow rays.
    pub shadow_rays_total: u64,
    /// The most reusing shadow tests can speed up rendering over tracing every live light
    /// every frame: Σ_t lights alive ÷ lights traced (born or changed direction) in the
    /// rendered frames (`null` without lights).
    pub reuse_bound: Option<f64>,
    /// Frames per second of the rendered frames without file writing or scoring
    /// (activation, visibility and shading systems only).
    pub playback_frames_per_second: Option<f64>,
    /// Wall times.
    pub timings: Timings,
    /// Per-system reports.
    pub reports: BTreeMap<String, serde_json::Value>,
    /// Peak resident memory of the process (bytes), where the OS reports it.
    pub peak_memory_bytes: Option<u64>,
    /// Files written before this report.
    pub outputs: Vec<String>,
}

/// Peak resident set size (`VmHWM`) in bytes, on Linux.
pub fn peak_memory_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Writes `run.json`. The plan it records is set by the caller before the run.
pub struct WriteRunReport;

impl System for WriteRunReport {
    fn name(&self) -> &'static str {
        "write_run_report"
    }

    fn role(&self) -> Role {
        Role::Output
    }

    fn params(&self) -> serde_json::Value {
        "run.json".into()
    }

    fn run(&mut self, _world: &mut World, res: &mut Resources) -> Result<()> {
        let path = res.run_file("run", "json");
        let plan = res.reports.get("plan").and_then(|p| serde_json::from_value::<Vec<PlanEntry>>(p.clone()).ok()).unwrap_or_default();
        let mut reports = res.reports.clone();
        reports.remove("plan");
        let report = RunReport {
            version: env!("CARGO_PKG_VERSION").into(),
            scene: res.scene.path.display().to_string(),
            name: res.scene.name().into(),
            variant: res.scene.variant.clone(),
            schedule: res.scene.schedule.clone(),
            plan,
            frame_count: res.frame_count,
            frames: (res.frames.start, res.frames.end),
            pixel_filter: format!("{} ({} per pixel)", crate::camera::PIXEL_FILTER, res.camera.sub * res.camera.sub),
            threads: rayon::current_num_threads(),
            stats: res.stats.clone(),
            shadow_rays_total: res.stats.shadow_rays.iter().sum(),
            reuse_bound: res.stats.reuse_bound(),
            playback_frames_per_second: res.timings.playback_frames_per_second(),
            timings: res.timings.clone(),
            reports,
            peak_memory_bytes: peak_memory_bytes(),
            outputs: res.written.iter().map(|p| p.display().to_string()).collect(),
        };
        let json = serde_json::to_vec_pretty(&report).map_err(|e| Error::System { system: "write_run_report", message: e.to_string() })?;
        write_bytes_atomic(&path, &json)?;
        res.written.push(path);
        Ok(())
    }
}
