//! The systems, one folder per family, in pipeline order:
//!
//! | family | systems | stage |
//! |---|---|---|
//! | [`environment`] | `load_environment` | preprocess |
//! | [`geometry`] | `load_geometry` | preprocess |
//! | [`sampling`] | `sample_importance` | preprocess |
//! | [`clustering`] | `cluster_per_frame` | preprocess |
//! | [`lights`] | `save_lights` or `load_lights` | preprocess |
//! | [`shading`] | `build_bvh`, `trace_primary` (preprocess); `shade_tiles` (per frame) | |
//! | [`activation`] | `activate_lights` | per frame |
//! | [`output`] | `write_frame` (per frame); `write_gif`, `write_light_figure`, `write_run_report` (finish) | |
//!
//! A family talks to the others only through components and resources; it never imports
//! another family. [`build_schedule`] is the one place that knows them all: it turns a
//! scene's schedule into systems, leaving out what the scene does not need.

pub mod activation;
pub mod clustering;
pub mod environment;
pub mod geometry;
pub mod lights;
pub mod output;
pub mod sampling;
pub mod shading;

use crate::scene::{Format, Scene};
use crate::schedule::{Schedule, Stage};
use std::path::PathBuf;

/// Choices of a run that are not part of the scene file.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Take the lights from this file (`play --lights`) instead of sampling and clustering.
    pub lights: Option<PathBuf>,
}

/// Build the schedule a scene needs:
/// - no geometry → no meshes, no BVH, no lights (nothing is lit; the image is the
///   environment), so no sampling, clustering or activation either;
/// - `shadows: false` → no shadow rays;
/// - lights from a file → no sampling or clustering, and only the rendered VEM frames load;
/// - formats decide the writers (no `Gif` → no `write_gif`).
pub fn build_schedule(scene: &Scene, opts: &RunOptions) -> Schedule {
    let mut s = Schedule::default();
    let lit = !scene.file.geometry.is_empty();
    s.add(Stage::Preprocess, environment::LoadEnvironment { all_frames: lit && opts.lights.is_none() });
    if lit {
        s.add(Stage::Preprocess, geometry::LoadGeometry);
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
        s.add(Stage::Preprocess, shading::BuildBvh);
    }
    s.add(Stage::Preprocess, shading::TracePrimary);
    if lit {
        s.add(Stage::PerFrame, activation::ActivateLights);
    }
    s.add_boxed(Stage::PerFrame, shading::build(&scene.schedule.shading));
    let formats = &scene.file.output.formats;
    s.add(Stage::PerFrame, output::WriteFrame { exr: formats.contains(&Format::Exr), png: formats.contains(&Format::Png), keep_preview: formats.contains(&Format::Gif) });
    if formats.contains(&Format::Gif) {
        s.add(Stage::Finish, output::WriteGif);
    }
    if lit {
        s.add(Stage::Finish, output::WriteLightFigure);
    }
    s.add(Stage::Finish, output::WriteRunReport);
    s
}
