//! The RON scene format. A scene file is parsed strictly into the raw types of [`file`](mod@file)
//! (unknown fields and names are errors with `line:col`), then validated into a
//! [`Scene`] whose values are known to be in range ([`validate`]).
//!
//! Files a scene names (OBJ, EXR, HDR) are resolved relative to the scene file's folder, or,
//! for the scene built into the binary, from the assets built in with it ([`Assets`]).

pub mod file;
pub mod motion;
pub mod validate;

use crate::systems::shading::ShadingConfig;
use crate::{Error, Result};
use std::ops::Range;
use std::path::{Path, PathBuf};

pub use file::*;
pub use motion::{CameraKey, CameraMotion, KeyInterpolation, MeshMotion, RigidTransform, TransformKey};

/// The default scene, built into the binary so `dibl-ecs play` works from any folder.
pub const EMBEDDED_SCENE: (&str, &str) = ("sun-sky.ron", include_str!("../../scenes/sun-sky.ron"));

/// Asset files built into the binary for [`EMBEDDED_SCENE`], by path relative to `scenes/`.
const EMBEDDED_ASSETS: &[(&str, &[u8])] = &[
    ("assets/church.obj", include_bytes!("../../scenes/assets/church.obj")),
    ("assets/church.mtl", include_bytes!("../../scenes/assets/church.mtl")),
];

/// Where the files a scene names are read from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Assets {
    /// Paths are relative to this folder (the scene file's).
    Dir(PathBuf),
    /// Paths are looked up in the assets built into the binary.
    Embedded,
}

impl Assets {
    /// The path to show for `rel` in messages.
    pub fn display_path(&self, rel: &str) -> PathBuf {
        match self {
            Assets::Dir(d) => d.join(rel),
            Assets::Embedded => PathBuf::from(format!("<built-in>/{rel}")),
        }
    }

    /// Check that the file `rel` exists, is a file and can be opened, without reading it.
    pub fn check(&self, rel: &str) -> Result<()> {
        match self {
            Assets::Dir(d) => {
                let p = d.join(rel);
                check_file(&p)
            }
            Assets::Embedded => {
                let key = rel.trim_start_matches("./");
                if EMBEDDED_ASSETS.iter().any(|(k, _)| *k == key) {
                    Ok(())
                } else {
                    Err(Error::io(
                        self.display_path(rel),
                        std::io::Error::new(std::io::ErrorKind::NotFound, "not among the built-in assets"),
                    ))
                }
            }
        }
    }

    /// Read the file `rel`.
    pub fn read(&self, rel: &str) -> Result<Vec<u8>> {
        match self {
            Assets::Dir(d) => {
                let p = d.join(rel);
                std::fs::read(&p).map_err(|e| Error::io(p, e))
            }
            Assets::Embedded => {
                let key = rel.trim_start_matches("./");
                EMBEDDED_ASSETS.iter().find(|(k, _)| *k == key).map(|(_, b)| b.to_vec()).ok_or_else(|| {
                    Error::io(self.display_path(rel), std::io::Error::new(std::io::ErrorKind::NotFound, "not among the built-in assets"))
                })
            }
        }
    }
}

/// Check that `path` is a file that can be opened for reading (a folder is not).
fn check_file(path: &Path) -> Result<()> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    match f.metadata() {
        Ok(m) if m.is_dir() => Err(Error::io(path, std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a folder, not a file"))),
        Ok(_) => Ok(()),
        Err(e) => Err(Error::io(path, e)),
    }
}

/// A scene that parsed and validated, with one schedule selected and the run's command-line
/// choices resolved ([`Scene::resolve`]). Systems read only this: the raw [`SceneFile`]
/// does not travel past validation.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file (or `<built-in>/sun-sky.ron`).
    pub path: PathBuf,
    /// Where the files it names are read from.
    pub assets: Assets,
    /// The scene's name.
    pub name: String,
    /// The pinhole camera.
    pub camera: CameraConfig,
    /// Meshes and primitives.
    pub geometry: Vec<GeometryConfig>,
    /// The video environment map.
    pub environment: EnvironmentConfig,
    /// What is written and how previews look.
    pub output: OutputConfig,
    /// Limits and policies for input files.
    pub input: InputConfig,
    /// Frames of the VEM.
    pub frame_count: u32,
    /// Every method schedule of the file by name: `default` (the file's `schedule`) first,
    /// then the variants in file order, except `reference`.
    pub schedules: Vec<(String, ScheduleConfig)>,
    /// Ground truth for `compare`: the variant named `reference` (its shading is a
    /// `Reference`), else `Reference(spp: 1024)` with the default schedule's seed.
    pub reference: ScheduleConfig,
    /// Name of the selected schedule (`default`, a variant, or `reference`).
    pub variant: String,
    /// The selected schedule.
    pub schedule: ScheduleConfig,
    /// What this run renders and how.
    pub run: RunSettings,
}

/// The choices of a run that are not part of the scene file, resolved and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSettings {
    /// Frames rendered, `[start, end)` inside the VEM.
    pub frames: Range<u32>,
    /// Take the lights from this file (`play --lights`) instead of sampling and clustering.
    pub lights: Option<PathBuf>,
    /// Reuse persistent lights' shadow tests across frames (`cache_visibility`); off only to
    /// measure what the reuse saves (`play --no-reuse`).
    pub reuse_visibility: bool,
    /// Whether frames are scored in memory as they are rendered (`compare`).
    pub scoring: Scoring,
    /// Run even when the memory estimate exceeds `input.max_memory` (`--force`).
    pub force: bool,
}

/// How a run's frames are scored (by the metrics family), set by `compare`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Scoring {
    /// Not scored.
    #[default]
    None,
    /// The run is ground truth: its frames are kept as the reference (`record_reference`).
    Record {
        /// Frames whose linear images are kept for the preview strips.
        previews: Vec<u32>,
    },
    /// The run is a method: each frame is scored against the reference (`measure`).
    Measure {
        /// Frames whose linear images are kept for the preview strips.
        previews: Vec<u32>,
    },
}

/// A range of frames as given on the command line: `A..B` (B exclusive), `A..` (to the
/// last frame) or `..B` (from frame 0).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameRange {
    /// First frame (0 when left out).
    pub start: u32,
    /// End, exclusive; `None`: the scene's frame count.
    pub end: Option<u32>,
}

impl FrameRange {
    /// Parse `A..B`, `A..` or `..B`.
    pub fn parse(s: &str) -> std::result::Result<FrameRange, String> {
        let (a, b) = s.split_once("..").ok_or_else(|| format!("`{s}` is not a range: write A..B (B exclusive), A.. or ..B"))?;
        let num = |x: &str| x.trim().parse::<u32>().map_err(|e| format!("`{s}`: `{x}` is not a frame number ({e})"));
        let start = if a.trim().is_empty() { 0 } else { num(a)? };
        let end = if b.trim().is_empty() { None } else { Some(num(b)?) };
        Ok(FrameRange { start, end })
    }

    /// The frames of a scene of `count` frames.
    pub fn resolve(&self, count: u32) -> Range<u32> {
        self.start..self.end.unwrap_or(count)
    }
}

impl std::fmt::Display for FrameRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.end {
            Some(e) => write!(f, "{}..{e}", self.start),
            None => write!(f, "{}..", self.start),
        }
    }
}

impl From<Range<u32>> for FrameRange {
    fn from(r: Range<u32>) -> Self {
        FrameRange { start: r.start, end: Some(r.end) }
    }
}

/// Command-line choices, applied to a scene once by [`Scene::resolve`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// `--variant NAME` (`default` is the file's schedule, `reference` the ground truth).
    pub variant: Option<String>,
    /// `--frames A..B`, `A..` or `..B`.
    pub frames: Option<FrameRange>,
    /// `--lights FILE`.
    pub lights: Option<PathBuf>,
    /// `--no-reuse`.
    pub no_reuse: bool,
    /// `--reference-spp N`: the reference's samples per pixel.
    pub reference_spp: Option<u32>,
    /// `--force`: run even when the memory estimate exceeds the limit.
    pub force: bool,
}

impl Scene {
    /// Load, parse and validate a scene file.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Scene::parse(&text, path, Assets::Dir(if dir.as_os_str().is_empty() { PathBuf::from(".") } else { dir }))
    }

    /// The scene built into the binary.
    pub fn embedded() -> Result<Scene> {
        Scene::parse(EMBEDDED_SCENE.1, &Assets::Embedded.display_path(EMBEDDED_SCENE.0), Assets::Embedded)
    }

    /// Parse and validate scene text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path, assets: Assets) -> Result<Scene> {
        let file: SceneFile =
            parse_ron(text).map_err(|e| Error::SceneSyntax { path: path.to_path_buf(), message: with_hint(e.to_string(), text) })?;
        validate::validate(&file).map_err(|(field, message)| Error::value(path, field, message))?;
        let frame_count = file.environment.frame_count();
        let mut reference = None;
        let mut schedules = vec![("default".to_string(), file.schedule.clone())];
        for (k, v) in file.variants.iter().enumerate() {
            if v.name == "reference" {
                if !v.schedule.shading.estimates_own_noise() {
                    return Err(Error::value(
                        path,
                        format!("variants[{k}].schedule.shading"),
                        "the variant named `reference` is ground truth: its shading must be `Reference(..)`",
                    ));
                }
                reference = Some(v.schedule.clone());
            } else {
                schedules.push((v.name.clone(), v.schedule.clone()));
            }
        }
        let reference = reference.unwrap_or_else(|| ScheduleConfig { shading: ShadingConfig::ground_truth(), ..file.schedule.clone() });
        Ok(Scene {
            path: path.to_path_buf(),
            assets,
            name: file.name,
            camera: file.camera,
            geometry: file.geometry,
            environment: file.environment,
            output: file.output,
            input: file.input,
            frame_count,
            variant: "default".into(),
            schedule: file.schedule,
            schedules,
            reference,
            run: RunSettings { frames: 0..frame_count, lights: None, reuse_visibility: true, scoring: Scoring::None, force: false },
        })
    }

    /// Apply the command line's choices, each checked and named by its flag on failure.
    pub fn resolve(self, o: &Overrides) -> Result<Scene> {
        let mut s = self;
        if let Some(spp) = o.reference_spp {
            // `Scene::parse` made sure the reference's shader has a per-pixel budget.
            if let Some(shading) = s.reference.shading.with_samples_per_pixel(spp) {
                shading.validate("shading").map_err(|(_, m)| Error::value(&s.path, "--reference-spp", m))?;
                s.reference.shading = shading;
            }
        }
        if let Some(v) = &o.variant {
            s = s.with_variant(v)?;
        }
        if let Some(given) = &o.frames {
            let frames = given.resolve(s.frame_count);
            let n = s.frame_count;
            let has = format!("the scene has {n} frame{} (0..{n}, B exclusive)", if n == 1 { "" } else { "s" });
            let problem = if frames.start >= frames.end {
                Some(format!("the range is empty; {has}"))
            } else if frames.end > n {
                Some(format!("the range ends past the last frame; {has}"))
            } else {
                None
            };
            if let Some(message) = problem {
                return Err(Error::Flag { path: s.path.clone(), flag: format!("--frames {given}"), message });
            }
            s.run.frames = frames;
        }
        if let Some(l) = &o.lights {
            if !s.schedule.shading.uses_lights() {
                return Err(Error::Flag {
                    path: s.path.clone(),
                    flag: format!("--lights {}", l.display()),
                    message: "the selected schedule's shading does not use lights (it is a Reference)".into(),
                });
            }
            s.run.lights = Some(l.clone());
        }
        s.run.reuse_visibility = !o.no_reuse;
        s.run.force = o.force;
        Ok(s)
    }

    /// Check that every file the run reads exists and can be opened, without loading pixels
    /// or meshes: OBJ files, the environment's files (every file of a sequence), the light
    /// file. Returns warnings for what the run can do without (an OBJ's missing MTL file).
    pub fn check_inputs(&self) -> Result<Vec<String>> {
        let mut warnings = Vec::new();
        for g in &self.geometry {
            if let GeometryConfig::Obj { path, albedo, .. } = g {
                self.assets.check(path)?;
                if albedo.is_none() {
                    for m in crate::geometry::obj::missing_material_files(&self.assets, path)? {
                        warnings.push(format!("{m} (named by {path}) cannot be read: its faces get the default albedo 0.8"));
                    }
                }
            }
        }
        match &self.environment {
            EnvironmentConfig::Sequence { pattern, start, end, .. } => {
                for n in *start..=*end {
                    self.assets.check(&crate::envmap::source::pattern_path(pattern, n))?;
                }
            }
            EnvironmentConfig::Static { path, .. } | EnvironmentConfig::Rotating { path, .. } => self.assets.check(path)?,
            EnvironmentConfig::SunSky { .. } | EnvironmentConfig::Constant { .. } => {}
        }
        if let Some(l) = &self.run.lights {
            check_file(l)?;
        }
        Ok(warnings)
    }

    /// Select a named schedule: `default` (the file's `schedule`), a variant, or
    /// `reference` (the ground truth of `compare`).
    pub fn with_variant(mut self, name: &str) -> Result<Scene> {
        self.schedule = if name == "reference" {
            self.reference.clone()
        } else {
            self.schedules.iter().find(|(n, _)| n == name).map(|(_, s)| s.clone()).ok_or_else(|| {
                let known: Vec<&str> = self.schedules.iter().map(|(n, _)| n.as_str()).chain(["reference"]).collect();
                Error::value(&self.path, "variants", format!("no variant named `{name}`; known: {}", known.join(", ")))
            })?
        };
        self.variant = name.to_string();
        Ok(self)
    }

    /// Replace the VEM, re-deriving what depends on it (the frame count; every frame is
    /// rendered).
    pub fn set_environment(&mut self, environment: EnvironmentConfig) {
        self.frame_count = environment.frame_count();
        self.run.frames = 0..self.frame_count;
        self.environment = environment;
    }

    /// True when the camera's pose changes over the frames (`camera.motion`): the primary
    /// hits then hold for one frame only.
    pub fn camera_moves(&self) -> bool {
        self.camera.moves()
    }

    /// The geometry entries whose transform changes over the frames (`geometry[k].motion`),
    /// by index: with any, the BVH and the primary hits hold for one frame only, and so does
    /// every shadow test.
    pub fn moving_geometry(&self) -> Vec<usize> {
        self.geometry.iter().enumerate().filter(|(_, g)| g.moves()).map(|(k, _)| k).collect()
    }

    /// True when neither the camera nor any geometry moves: what a pixel sees, and every
    /// shadow test from it, holds for the whole sequence (so shadow masks can be reused).
    pub fn holds_still(&self) -> bool {
        !self.camera_moves() && self.moving_geometry().is_empty()
    }

    /// The scene's name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// ron's message with a hint where ron's own words do not say what to write: an optional
/// field (`Option`) takes `Some(value)` (ron says only "Expected option").
fn with_hint(message: String, text: &str) -> String {
    if !message.contains("Expected option") {
        return message;
    }
    // The value ron stopped at, from its `line:col` position, for the example.
    let value = message
        .split(':')
        .take(2)
        .map(|n| n.trim().split('-').next().and_then(|d| d.parse::<usize>().ok()))
        .collect::<Option<Vec<_>>>()
        .and_then(|lc| text.lines().nth(lc[0].checked_sub(1)?).map(|l| l.chars().skip(lc[1].saturating_sub(1)).collect::<String>()))
        .map(|rest| rest.split([',', ')', '\n']).next().unwrap_or("").trim().to_string())
        .filter(|v| !v.is_empty());
    let example = value.map_or("Some(value)".to_string(), |v| format!("Some({v})"));
    format!("{message} (this field is optional: write `{example}`, or leave the field out for none)")
}

/// Parse RON scene text with the extension that lets a family's config be written
/// `Importance(samples: 64)` (a newtype variant around the system's parameter struct,
/// written like a struct variant).
pub fn parse_ron<T: serde::de::DeserializeOwned>(text: &str) -> std::result::Result<T, ron::error::SpannedError> {
    ron_options().from_str(text)
}

/// Write a value as RON in the scene format's syntax (see [`parse_ron`]), on one line.
pub fn to_ron<T: serde::Serialize>(value: &T) -> String {
    ron_options().to_string(value).unwrap_or_default()
}

/// `UNWRAP_VARIANT_NEWTYPES` (see [`parse_ron`]) and `IMPLICIT_SOME`: an optional field
/// takes its value as is (`dir: "rendered"`, `sampler: Importance(..)`) as well as
/// `Some(..)`.
fn ron_options() -> ron::Options {
    ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::UNWRAP_VARIANT_NEWTYPES)
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}
