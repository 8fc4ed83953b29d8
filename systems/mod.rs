//! The systems, one folder per family, in pipeline order:
//!
//! | family | systems | stage |
//! |---|---|---|
//! | [`environment`] | `load_environment` | preprocess |
//! | [`geometry`] | `load_geometry` | preprocess |
//! | [`sampling`] | `sample_importance` | preprocess |
//! | [`clustering`] | `cluster_per_frame` | preprocess |
//! | [`shading`] | `build_bvh`, `trace_primary` (preprocess); `shade_tiles` (per frame) | |
//! | [`activation`] | `activate_lights` | per frame |
//! | [`output`] | `write_frame` (per frame); `write_gif`, `write_run_report` (finish) | |
//!
//! A family talks to the others only through components and resources; it never imports
//! another family. [`build_schedule`] is the one place that knows them all: it turns a
//! scene's schedule into systems, leaving out what the scene does not need.

pub mod activation;
pub mod clustering;
pub mod environment;
pub mod geometry;
pub mod output;
pub mod sampling;
pub mod shading;

use crate::scene::{Format, Scene};
use crate::schedule::{Schedule, Stage};

/// Build the schedule a scene needs:
/// - no geometry → no meshes, no BVH, no lights (nothing is lit; the image is the
///   environment), so no sampling, clustering or activation either;
/// - `shadows: false` → no shadow rays;
/// - formats decide the writers (no `Gif` → no `write_gif`).
pub fn build_schedule(scene: &Scene) -> Schedule {
    let mut s = Schedule::default();
    let lit = !scene.file.geometry.is_empty();
    s.add(Stage::Preprocess, environment::LoadEnvironment);
    if lit {
        s.add(Stage::Preprocess, geometry::LoadGeometry);
        s.add_boxed(Stage::Preprocess, sampling::build(&scene.schedule.sampler, scene.schedule.seed));
        s.add_boxed(Stage::Preprocess, clustering::build(&scene.schedule.clusterer, scene.schedule.seed));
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
    s.add(Stage::Finish, output::WriteRunReport);
    s
}
