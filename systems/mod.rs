//! The systems, one folder per family, in pipeline order:
//!
//! | family | systems | stage |
//! |---|---|---|
//! | [`environment`] | `load_environment` | preprocess |
//! | [`geometry`] | `load_geometry` | preprocess |
//! | [`sampling`] | `sample_importance` or `sample_uniform` | preprocess |
//! | [`clustering`] | `cluster_kmeans`, `cluster_frame_kmeans`, `cluster_coherent` or `cluster_per_frame` | preprocess |
//! | [`lights`] | `save_lights` or `load_lights` | preprocess |
//! | [`shading`] | `build_bvh`, `trace_primary` (preprocess); `shade_tiles` or `shade_reference` (per frame) | |
//! | [`activation`] | `activate_lights` | per frame |
//! | [`shading`] | `cache_visibility` (persistent lights only) | per frame |
//! | [`output`] | `write_frame` (per frame); `write_gif`, `write_light_figure`, `write_run_report` (finish) | |
//! | [`metrics`] | `record_reference` or `measure` (per frame, when `compare` scores a run) | |
//!
//! A family talks to the others only through components and resources; it never imports
//! another family. [`build_schedule`] is the one place that knows them all: it turns a
//! scene's schedule into systems, leaving out what the scene does not need, by asking the
//! families' config enums (`SamplerConfig`, `ClustererConfig`, `ShadingConfig`) for their
//! contracts.
//!
//! **Adding a system to a family:** a file with its parameter struct (serde, the doc table)
//! and its `System`; a variant of the family's config enum; one arm in each of the enum's
//! contract methods and `build`; one entry in `presets()`. The family's contract tests then
//! run it through the user's path with no new test code.

pub mod activation;
pub mod clustering;
pub mod environment;
pub mod geometry;
pub mod lights;
pub mod metrics;
pub mod output;
pub mod sampling;
pub mod shading;

use crate::scene::{Format, Scene, Scoring};
use crate::schedule::{Schedule, Stage};

/// Lights are needed only to light geometry, and only by a shader that uses them.
fn needs_lights(scene: &Scene) -> bool {
    !scene.geometry.is_empty() && scene.schedule.shading.uses_lights()
}

/// True when the scene's run samples and clusters lights of its own (what
/// [`build_schedule`] schedules the sampler and clusterer for): with geometry, a shader that
/// uses lights and no light file.
pub fn draws_lights(scene: &Scene) -> bool {
    needs_lights(scene) && scene.run.lights.is_none()
}

/// True when the scene's run depends on its schedule's seed, asked of the families through
/// [`ScheduleConfig::uses_seed`](crate::scene::ScheduleConfig::uses_seed): `compare --seeds`
/// runs the others once. Without geometry no shader draws (every pixel shows the
/// environment, see [`ShadingConfig::uses_seed`](shading::ShadingConfig::uses_seed)).
pub fn uses_seed(scene: &Scene) -> bool {
    !scene.geometry.is_empty() && scene.schedule.uses_seed(draws_lights(scene))
}

/// Build the schedule a scene needs, asking each family's config what it needs (never
/// matching another family's variants):
/// - no geometry → no meshes, no BVH, no lights (nothing is lit; the image is the
///   environment), so no sampling, clustering or activation either;
/// - a shader that does not use lights (`Reference`) → no lights either;
/// - lights from a file → no sampling or clustering, and only the rendered VEM frames load;
/// - shadow masks are kept across frames only where lights outlive a frame without moving
///   and the shader reads them, or where the shader asks for them up front (`trace_masks`);
/// - formats decide the writers (no `Gif` → no `write_gif`);
/// - scoring (`compare`) adds the metrics family's per-frame system.
pub fn build_schedule(scene: &Scene) -> Schedule {
    let mut s = Schedule::default();
    let sched = &scene.schedule;
    let seed = sched.seed;
    let from_file = scene.run.lights.is_some();
    let geometry = !scene.geometry.is_empty();
    let lights = needs_lights(scene);
    s.add(Stage::Preprocess, environment::LoadEnvironment { all_frames: lights && !from_file });
    if geometry {
        s.add(Stage::Preprocess, geometry::LoadGeometry);
    } else {
        s.leave_out("load_geometry, build_bvh", "no geometry: every pixel shows the environment");
    }
    if !lights {
        let why = if geometry { "the shader samples the environment per pixel itself" } else { "no geometry to light" };
        s.leave_out("sampling, clustering, save_lights, activate_lights, cache_visibility, write_light_figure", why);
    } else if from_file {
        s.leave_out("sampling, clustering, save_lights", "lights come from the file given with --lights");
    }
    if lights {
        match &scene.run.lights {
            Some(path) => {
                s.add(Stage::Preprocess, lights::LoadLights { path: path.clone() });
            }
            None => {
                s.add_boxed(Stage::Preprocess, sched.sampler().build(seed));
                let clusterer = sched.clusterer().build(seed);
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
    // Masks up front: every light's, before the first frame (then taken on birth).
    let up_front = lights && sched.shading.masks_up_front() && scene.run.reuse_visibility;
    if up_front {
        s.add(Stage::Preprocess, shading::TraceMasks);
    }
    if lights {
        s.add(Stage::PerFrame, activation::ActivateLights::default());
        // Lights that outlive a frame without moving keep their shadow tests (static camera
        // and geometry). Lights from a file persist unless each lives one frame; reusing
        // their masks is exact either way.
        let persistent = from_file || (sched.clusterer().lights_persist() && !sched.clusterer().lights_move());
        if up_front {
            s.add(Stage::PerFrame, shading::CacheVisibility);
        } else if !persistent {
            let why = if sched.clusterer().lights_move() {
                "the clusterer's lights change direction every frame: a mask would be used once"
            } else {
                "the clusterer's lights live one frame: a mask would be used once"
            };
            s.leave_out("cache_visibility", why);
        } else if !sched.shading.reads_visibility_masks() {
            s.leave_out("cache_visibility", "no shadow rays to reuse");
        } else if !scene.run.reuse_visibility {
            s.leave_out("cache_visibility", "--no-reuse");
        } else {
            s.add(Stage::PerFrame, shading::CacheVisibility);
        }
    }
    s.add_boxed(Stage::PerFrame, sched.shading.build(seed));
    match &scene.run.scoring {
        Scoring::None => {}
        Scoring::Record { previews } => {
            s.add(Stage::PerFrame, metrics::RecordReference::new(scene, previews.clone()));
        }
        Scoring::Measure { previews } => {
            s.add(Stage::PerFrame, metrics::Measure::new(scene, previews.clone()));
        }
    }
    let formats = &scene.output.formats;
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
