//! The RON scene format. A scene file is parsed strictly into the raw types of [`file`](mod@file)
//! (unknown fields and names are errors with `line:col`), then validated into a
//! [`Scene`] whose values are known to be in range ([`validate`]).
//!
//! Files a scene names (OBJ, EXR, HDR) are resolved relative to the scene file's folder, or,
//! for the scene built into the binary, from the assets built in with it ([`Assets`]).

pub mod file;
pub mod validate;

use crate::{Error, Result};
use std::path::{Path, PathBuf};

pub use file::*;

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

/// A scene that parsed and validated, with one schedule selected.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file (or `<built-in>/sun-sky.ron`).
    pub path: PathBuf,
    /// Where the files it names are read from.
    pub assets: Assets,
    /// The parsed file, every value in range.
    pub file: SceneFile,
    /// Name of the selected variant (`default` for the file's `schedule`).
    pub variant: String,
    /// The selected schedule.
    pub schedule: ScheduleConfig,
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
            ron::Options::default().from_str(text).map_err(|e| Error::SceneSyntax { path: path.to_path_buf(), message: e.to_string() })?;
        validate::validate(&file).map_err(|(field, message)| Error::value(path, field, message))?;
        let schedule = file.schedule.clone();
        Ok(Scene { path: path.to_path_buf(), assets, file, variant: "default".into(), schedule })
    }

    /// Select a named variant's schedule (`default` is the file's `schedule`).
    pub fn with_variant(mut self, name: &str) -> Result<Scene> {
        if name == "default" {
            self.schedule = self.file.schedule.clone();
        } else {
            let v = self.file.variants.iter().find(|v| v.name == name).ok_or_else(|| {
                let mut known: Vec<&str> = vec!["default"];
                known.extend(self.file.variants.iter().map(|v| v.name.as_str()));
                Error::value(&self.path, "variants", format!("no variant named `{name}`; known: {}", known.join(", ")))
            })?;
            self.schedule = v.schedule.clone();
        }
        self.variant = name.to_string();
        Ok(self)
    }

    /// The scene's name.
    pub fn name(&self) -> &str {
        &self.file.name
    }
}
