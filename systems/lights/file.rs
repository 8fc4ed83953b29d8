//! `save_lights` and `load_lights` — the light file, `lights.ron`:
//!
//! ```ron
//! LightFile(
//!     frame_count: 48,
//!     made_by: "cluster_per_frame",
//!     environment: Some((hash: "9f3c2a61d04b7e15", scene: "scenes/sun-sky.ron")),
//!     lights: [
//!         (id: 0, dir: (0.99, 0.10, 0.09), radiance: (3.1, 2.9, 2.5), start: 0, end: 0, members: 1, track: None),
//!     ],
//! )
//! ```
//! `dir` is the unit direction towards the light; `radiance` the weight of
//! [`Light`]; `start..=end` the lifetime (frames); `members` the samples it was made from;
//! `track` the per-frame radiance over the lifetime when the clusterer made one; `dirs`, present
//! only for lights that move, the per-frame unit direction over the lifetime.
//! `environment` is the fingerprint of the environment the lights were made for
//! ([`EnvFingerprint`]: its configuration, input policy, the bytes of its files and its
//! frame count, with the scene file it was taken from): `load_lights` refuses a file whose
//! fingerprint differs from the scene's, naming both scenes. A file without one (written
//! before it was recorded, or by hand) loads with a warning. Floats are
//! written in their shortest round-trip form, so a saved and reloaded light set renders the
//! same bytes.

use crate::components::{DirectionTrack, Lifetime, Light, RadianceTrack};
use crate::fingerprint::EnvFingerprint;
use crate::io::write_bytes_atomic;
use crate::resources::Resources;
use crate::schedule::{Role, System};
use crate::{Error, Result};
use glam::Vec3;
use hecs::World;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The whole light file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightFile {
    /// Frames of the VEM the lights were made for.
    pub frame_count: u32,
    /// The system that made the lights.
    pub made_by: String,
    /// The fingerprint of the environment the lights were made for (`None` in files that
    /// predate it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub environment: Option<EnvFingerprint>,
    /// The lights, in id order.
    pub lights: Vec<LightRecord>,
}

/// One light of a [`LightFile`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightRecord {
    /// Light id.
    pub id: u32,
    /// Unit direction towards the light.
    pub dir: [f32; 3],
    /// Radiance weight (RGB radiance × sr).
    pub radiance: [f32; 3],
    /// First frame.
    pub start: u32,
    /// Last frame (inclusive).
    pub end: u32,
    /// Samples the light was made from.
    pub members: u32,
    /// Per-frame radiance over the lifetime, if any.
    #[serde(default)]
    pub track: Option<Vec<[f32; 3]>>,
    /// Per-frame unit direction over the lifetime, for lights that move.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dirs: Option<Vec<[f32; 3]>>,
}

/// Gather the world's lights as records, in id order.
pub fn collect(world: &World) -> Vec<LightRecord> {
    let mut lights: Vec<LightRecord> = world
        .query::<(&Light, &Lifetime, Option<&RadianceTrack>, Option<&DirectionTrack>)>()
        .iter()
        .map(|(l, life, track, dirs)| LightRecord {
            id: l.id,
            dir: l.dir.into(),
            radiance: l.radiance.into(),
            start: life.start,
            end: life.end,
            members: l.members,
            track: track.map(|t| t.0.iter().map(|&v| v.into()).collect()),
            dirs: dirs.map(|t| t.0.iter().map(|&v| v.into()).collect()),
        })
        .collect();
    lights.sort_by_key(|l| l.id);
    lights
}

/// Writes `lights.ron` with the lights the clusterer made.
pub struct SaveLights {
    /// Name of the clusterer system, recorded in the file.
    pub made_by: &'static str,
}

impl System for SaveLights {
    fn name(&self) -> &'static str {
        "save_lights"
    }

    fn role(&self) -> Role {
        Role::Output
    }

    fn params(&self) -> serde_json::Value {
        "lights.ron".into()
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let environment = Some(res.environment.clone().unwrap_or_else(|| EnvFingerprint::of(&res.scene)));
        let file = LightFile { frame_count: res.frame_count, made_by: self.made_by.into(), environment, lights: collect(world) };
        let path = res.out_dir.join("lights.ron");
        let text = ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default().depth_limit(2))
            .map_err(|e| Error::System { system: "save_lights", message: e.to_string() })?;
        write_bytes_atomic(&path, text.as_bytes())?;
        res.written.push(path);
        Ok(())
    }
}

/// Spawns the lights of a saved light file, replacing sampling and clustering.
pub struct LoadLights {
    /// The light file.
    pub path: PathBuf,
}

impl System for LoadLights {
    fn name(&self) -> &'static str {
        "load_lights"
    }

    fn role(&self) -> Role {
        Role::Setup
    }

    fn params(&self) -> serde_json::Value {
        serde_json::json!({ "file": self.path.display().to_string() })
    }

    fn run(&mut self, world: &mut World, res: &mut Resources) -> Result<()> {
        let text = std::fs::read_to_string(&self.path).map_err(|e| Error::io(&self.path, e))?;
        let file: LightFile =
            ron::Options::default().from_str(&text).map_err(|e| Error::SceneSyntax { path: self.path.clone(), message: e.to_string() })?;
        if file.frame_count != res.frame_count {
            return Err(Error::value(
                &self.path,
                "frame_count",
                format!("lights are for {} frames but the scene's VEM has {}", file.frame_count, res.frame_count),
            ));
        }
        let here = res.environment.clone().unwrap_or_else(|| EnvFingerprint::of(&res.scene));
        match &file.environment {
            Some(made) if made.hash != here.hash => {
                return Err(Error::value(
                    &self.path,
                    "environment",
                    format!(
                        "the lights were made for the environment of {} (fingerprint {}), but {} renders another environment \
                         (fingerprint {}: its maps, their files, the input policy or the frame count differ); \
                         make the light file from this scene",
                        made.scene, made.hash, here.scene, here.hash
                    ),
                ));
            }
            Some(_) => {}
            None => {
                let warning = format!(
                    "{} records no environment fingerprint (an older or hand-written file): it is not checked against {}'s environment",
                    self.path.display(),
                    here.scene
                );
                eprintln!("warning: {warning}");
                res.reports.insert("load_lights".into(), serde_json::json!({ "warning": warning }));
            }
        }
        let mut ids = std::collections::HashSet::new();
        for (k, l) in file.lights.iter().enumerate() {
            let field = |f: &str| format!("lights[{k}].{f}");
            if !ids.insert(l.id) {
                return Err(Error::value(&self.path, field("id"), format!("id {} appears twice (ids key the shadow masks)", l.id)));
            }
            let dir = Vec3::from(l.dir);
            if !dir.is_finite() || (dir.length() - 1.0).abs() > 1e-3 {
                return Err(Error::value(&self.path, field("dir"), format!("must be a finite unit vector, got {:?}", l.dir)));
            }
            if l.members == 0 {
                return Err(Error::value(&self.path, field("members"), "must be ≥ 1 (a light is made from at least one sample)"));
            }
            if !Vec3::from(l.radiance).is_finite() {
                return Err(Error::value(&self.path, field("radiance"), "must be finite"));
            }
            if l.start > l.end || l.end >= res.frame_count {
                return Err(Error::value(
                    &self.path,
                    field("end"),
                    format!("lifetime {}..={} is reversed or past the last frame", l.start, l.end),
                ));
            }
            if let Some(t) = &l.track {
                if t.len() != (l.end - l.start + 1) as usize || t.iter().any(|v| !Vec3::from(*v).is_finite()) {
                    return Err(Error::value(&self.path, field("track"), "must hold one finite radiance per frame of the lifetime"));
                }
            }
            if let Some(d) = &l.dirs {
                let unit = |v: &[f32; 3]| Vec3::from(*v).is_finite() && (Vec3::from(*v).length() - 1.0).abs() < 1e-3;
                if d.len() != (l.end - l.start + 1) as usize || !d.iter().all(unit) {
                    return Err(Error::value(&self.path, field("dirs"), "must hold one finite unit direction per frame of the lifetime"));
                }
            }
        }
        res.stats.lights += file.lights.len() as u64;
        // Directions we saved are unit to f32 rounding and load unchanged, so a reloaded
        // light set renders the same bytes; hand-written ones are normalised.
        let unit = |v: [f32; 3]| {
            let d = Vec3::from(v);
            if (d.length() - 1.0).abs() > 4.0 * f32::EPSILON {
                d.normalize()
            } else {
                d
            }
        };
        // A shard spawns only the lights alive in its frames (all of them are checked above).
        let frames = res.frames.clone();
        let alive = |l: &LightRecord| l.start < frames.end && l.end >= frames.start;
        let spawned = file.lights.iter().filter(|l| alive(l)).count();
        res.reports.entry("load_lights".into()).or_insert_with(|| serde_json::json!({}))["lights_spawned"] = spawned.into();
        for l in file.lights.into_iter().filter(alive) {
            let light = Light { id: l.id, dir: unit(l.dir), radiance: Vec3::from(l.radiance), members: l.members };
            let mut entity = hecs::EntityBuilder::new();
            entity.add(light).add(Lifetime { start: l.start, end: l.end });
            if let Some(t) = l.track {
                entity.add(RadianceTrack(t.into_iter().map(Vec3::from).collect()));
            }
            if let Some(d) = l.dirs {
                entity.add(DirectionTrack(d.into_iter().map(unit).collect()));
            }
            world.spawn(entity.build());
        }
        Ok(())
    }
}
