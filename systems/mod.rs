//! The systems, one folder per family, in pipeline order:
//!
//! | family | systems | stage |
//! |---|---|---|
//! | [`environment`] | `load_environment` | preprocess |
//! | [`geometry`] | `load_geometry` | preprocess |
//! | [`sampling`] | `sample_importance` | preprocess |
//! | [`clustering`] | `cluster_kmeans` or `cluster_per_frame` | preprocess |
//! | [`lights`] | `save_lights` or `load_lights` | preprocess |
//! | [`shading`] | `build_bvh`, `trace_primary` (preprocess); `shade_tiles` or `shade_reference` (per frame) | |
//! | [`activation`] | `activate_lights` | per frame |
//! | [`shading`] | `cache_visibility` (persistent lights only) | per frame |
//! | [`output`] | `write_frame` (per frame); `write_gif`, `write_light_figure`, `write_run_report` (finish) | |
//! | [`metrics`] | functions used by `compare` (no system) | |
//!
//! A family talks to the others only through components and resources; it never imports
//! another family. [`build_schedule`] is the one place that knows them all: it turns a
//! scene's schedule into systems, leaving out what the scene does not need.

pub mod activation;
pub mod clustering;
pub mod environment;
pub mod geometry;
pub mod lights;
pub mod metrics;
pub mod output;
pub mod sampling;
pub mod shading;

use crate::scene::{Format, Scene};
use crate::schedule::{Schedule, Stage};
use std::path::PathBuf;

/// Choices of a run that are not part of the scene file.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Take the lights from this file (`play --lights`) instead of sampling and clustering.
    pub lights: Option<PathBuf>,
    /// Reuse persistent lights' shadow tests across frames (`cache_visibility`); off only
    /// to measure what the reuse saves (`play --no-reuse`).
    pub reuse_visibility: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions { lights: None, reuse_visibility: true }
    }
}

/// Build the schedule a scene needs:
/// - no geometry → no meshes, no BVH, no lights (nothing is lit; the image is the
///   environment), so no sampling, clustering or activation either;
/// - `Reference` shading → no lights either (it samples the environment per pixel);
/// - `shadows: false` → no shadow rays;
/// - lights from a file → no sampling or clustering, and only the rendered VEM frames load;
/// - formats decide the writers (no `Gif` → no `write_gif`).
pub fn build_schedule(scene: &Scene, opts: &RunOptions) -> Schedule {
    let mut s = Schedule::default();
    let geometry = !scene.file.geometry.is_empty();
    // Lights are needed only to light geometry, and only by a shader that uses them
    // (`Reference` samples the environment per pixel itself).
    let lights = geometry && scene.schedule.shading.uses_lights();
    s.add(Stage::Preprocess, environment::LoadEnvironment { all_frames: lights && opts.lights.is_none() });
    if geometry {
        s.add(Stage::Preprocess, geometry::LoadGeometry);
    } else {
        s.leave_out("load_geometry, build_bvh", "no geometry: every pixel shows the environment");
    }
    if !lights {
        let why = if geometry { "Reference shading samples the environment per pixel" } else { "no geometry to light" };
        s.leave_out("sampling, clustering, activate_lights", why);
    } else if opts.lights.is_some() {
        s.leave_out("sampling, clustering", "lights come from the file given with --lights");
    }
    if lights {
        match &opts.lights {
            Some(path) => {
                s.add(Stage::Preprocess, lights::LoadLights { path: path.clone() });
            }
            None => {
                s.add_boxed(Stage::Preprocess, sampling::build(&scene.schedule.sampler, scene.schedule.seed));
                let clusterer = clustering::build(&scene.schedule.clusterer, scene.schedule.seed);
                let made_by = clusterer.name();
                s.add_boxed(Stage::Preprocess, clusterer);
                s.add(Stage::Preprocess, lights::SaveLights { made_by });
            }
        }
    }
    if geometry {
        s.add(Stage::Preprocess, shading::BuildBvh);
    }
    s.add(Stage::Preprocess, shading::TracePrimary);
    if lights {
        s.add(Stage::PerFrame, activation::ActivateLights);
        // Lights that outlive a frame keep their shadow tests (static camera and geometry).
        let persistent = opts.lights.is_some() || !matches!(scene.schedule.clusterer, clustering::ClustererConfig::PerFrame);
        if persistent && opts.reuse_visibility && matches!(scene.schedule.shading, shading::ShadingConfig::Tiles { shadows: true, .. }) {
            s.add(Stage::PerFrame, shading::CacheVisibility);
        } else if !persistent {
            s.leave_out("cache_visibility", "per-frame lights live one frame: a mask would be used once");
        } else if !opts.reuse_visibility {
            s.leave_out("cache_visibility", "--no-reuse");
        } else {
            s.leave_out("cache_visibility", "no shadow rays to reuse");
        }
    }
    s.add_boxed(Stage::PerFrame, shading::build(&scene.schedule.shading));
    let formats = &scene.file.output.formats;
    s.add(
        Stage::PerFrame,
        output::WriteFrame {
            exr: formats.contains(&Format::Exr),
            png: formats.contains(&Format::Png),
            keep_preview: formats.contains(&Format::Gif),
        },
    );
    if formats.contains(&Format::Gif) {
        s.add(Stage::Finish, output::WriteGif);
    } else {
        s.leave_out("write_gif", "Gif is not among output.formats");
    }
    if lights {
        s.add(Stage::Finish, output::WriteLightFigure);
    }
    s.add(Stage::Finish, output::WriteRunReport);
    s
}
