//! Stable fingerprints of what a scene renders: the files it names (hashed by their bytes)
//! and its environment. They name the reference cache, identify a run in its output
//! folder's manifest ([`crate::manifest`]) and tie a light file to the environment it was
//! made for (`lights.ron`).

use crate::envmap::source::pattern_path;
use crate::scene::{EnvironmentConfig, GeometryConfig, Scene};
use crate::Result;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// FNV-1a, 64 bit: a stable hash for cache and run names (not for security).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// `(hash of the bytes as 16 hex digits, name)` of every file the scene's geometry names
/// (OBJ and the MTL files they name), in scene order. A file that cannot be read hashes as
/// empty (loading it reports the error).
pub fn geometry_files(scene: &Scene) -> Result<Vec<(String, String)>> {
    let mut names: Vec<String> = Vec::new();
    for g in &scene.geometry {
        if let GeometryConfig::Obj { path, .. } = g {
            names.push(path.clone());
            // The MTL files it names change its albedo.
            let text = String::from_utf8_lossy(&scene.assets.read(path)?).into_owned();
            let base = Path::new(path).parent().unwrap_or(Path::new(""));
            for line in text.lines().filter_map(|l| l.trim().strip_prefix("mtllib ")) {
                names.push(base.join(line.trim()).to_string_lossy().into_owned());
            }
        }
    }
    Ok(hash_files(scene, names))
}

/// `(hash, name)` of every file the scene's environment names (each frame of a sequence).
pub fn environment_files(scene: &Scene) -> Vec<(String, String)> {
    let names: Vec<String> = match &scene.environment {
        EnvironmentConfig::Sequence { pattern, start, end, .. } => (*start..=*end).map(|n| pattern_path(pattern, n)).collect(),
        EnvironmentConfig::Static { path, .. } | EnvironmentConfig::Rotating { path, .. } => vec![path.clone()],
        _ => Vec::new(),
    };
    hash_files(scene, names)
}

fn hash_files(scene: &Scene, names: Vec<String>) -> Vec<(String, String)> {
    names.into_iter().map(|n| (format!("{:016x}", fnv1a(&scene.assets.read(&n).unwrap_or_default())), n)).collect()
}

/// The fingerprint of a scene's environment: a hash of its configuration, the input policy
/// that decodes it, the bytes of every file it names and its frame count, with the scene
/// file it was taken from (for messages). Two scenes with the same fingerprint light their
/// frames with the same maps, so lights made for one are valid for the other.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvFingerprint {
    /// 16 hex digits.
    pub hash: String,
    /// The scene file it was computed from.
    pub scene: String,
}

impl EnvFingerprint {
    /// The fingerprint of `scene`'s environment (reads every file it names).
    pub fn of(scene: &Scene) -> EnvFingerprint {
        #[derive(Serialize)]
        struct Key<'a> {
            environment: &'a EnvironmentConfig,
            // Only the policy that changes texels: the size and memory limits accept or
            // refuse a run, they never change what it renders.
            invalid_texels: &'a crate::scene::InvalidTexels,
            frame_count: u32,
            files: Vec<(String, String)>,
        }
        let key = Key {
            environment: &scene.environment,
            invalid_texels: &scene.input.invalid_texels,
            frame_count: scene.frame_count,
            files: environment_files(scene),
        };
        let text = serde_json::to_string(&key).unwrap_or_default();
        EnvFingerprint { hash: format!("{:016x}", fnv1a(text.as_bytes())), scene: scene.path.display().to_string() }
    }
}
