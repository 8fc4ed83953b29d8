//! Shared test helpers: scenes from text, worlds run through chosen systems, chi-square.

use dibl_ecs::resources::Resources;
use dibl_ecs::scene::{Assets, Scene};
use dibl_ecs::schedule::System;
use hecs::World;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A fresh empty folder under the system temp dir, unique per test name.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dibl-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Parse scene text whose relative paths resolve against `dir`.
pub fn scene_in(text: &str, dir: &Path) -> Scene {
    Scene::parse(text, &dir.join("test.ron"), Assets::Dir(dir.to_path_buf())).unwrap_or_else(|e| panic!("{e}"))
}

/// A world and resources for `scene`, writing into `out`.
pub fn world_for(scene: Scene, out: &Path) -> (World, Resources) {
    (World::new(), Resources::new(Arc::new(scene), out.to_path_buf()))
}

/// Run systems in order.
pub fn run(world: &mut World, res: &mut Resources, systems: &mut [&mut dyn System]) {
    for s in systems.iter_mut() {
        s.run(world, res).unwrap_or_else(|e| panic!("{}: {e}", s.name()));
    }
}

pub use dibl_ecs::stats::{chi2, chi2_p_value};
