//! The systems, one folder per family, in pipeline order:
//!
//! | family | systems | stage |
//! |---|---|---|
//! | [`environment`] | `load_environment` | preprocess |
//! | [`geometry`] | `load_geometry` (preprocess); `pose_meshes` (per frame, moving geometry only) | |
//! | [`camera`] | `pose_camera` (moving camera only) | per frame |
//! | [`sampling`] | `sample_importance` or `sample_uniform` | preprocess |
//! | [`clustering`] | `cluster_kmeans`, `cluster_frame_kmeans`, `cluster_coherent` or `cluster_per_frame` | preprocess |
//! | [`lights`] | `save_lights` or `load_lights` | preprocess |
//! | [`shading`] | `build_bvh`, `trace_primary` (preprocess, or per frame when something moves); `shade_tiles` or `shade_reference` (per frame) | |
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
pub mod camera;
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
/// - a moving camera (asked of the scene, `Scene::camera_moves`) → the camera is posed and
///   the primary hits traced every frame; moving geometry (`Scene::moving_geometry`) →
///   the meshes are posed and the BVH rebuilt and the primary hits traced every frame;
///   either → no shadow mask is kept across frames;
/// - shadow masks are kept across frames only where lights outlive a frame without moving,
///   the camera and geometry hold still, and the shader reads them, or where the shader asks
///   for them up front (`trace_masks`, also only where the camera and geometry hold still);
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
    // What motion leaves to each frame: the pose, the BVH, the primary hits.
    let camera_moves = scene.camera_moves();
    let moving = scene.moving_geometry();
    let geometry_moves = geometry && !moving.is_empty();
    let entries = moving.iter().map(|k| format!("geometry[{k}]")).collect::<Vec<_>>().join(", ");
    if geometry && !geometry_moves {
        s.add(Stage::Preprocess, shading::BuildBvh);
    }
    if camera_moves || geometry_moves {
        let why = match (camera_moves, geometry_moves) {
            (true, false) => "the camera moves (camera.motion): a pixel sees another point every frame".to_string(),
            (false, _) => format!("{entries} move: what a pixel sees can change every frame"),
            (true, true) => format!("the camera and {entries} move"),
        };
        s.leave_out("trace_primary (once)", format!("{why}; traced every frame instead"));
    } else {
        s.add(Stage::Preprocess, shading::TracePrimary);
    }
    if geometry_moves {
        s.leave_out("build_bvh (once)", format!("{entries} move (geometry[k].motion): the BVH is rebuilt every frame (not refit)"));
    }
    if camera_moves {
        s.add(Stage::PerFrame, camera::PoseCamera);
    }
    if geometry_moves {
        s.add(Stage::PerFrame, geometry::PoseMeshes);
        s.add(Stage::PerFrame, shading::BuildBvh);
    }
    if camera_moves || geometry_moves {
        s.add(Stage::PerFrame, shading::TracePrimary);
    }
    // Masks up front: every light's, before the first frame (then taken on birth); a mask
    // holds for a light's life only where nothing moves.
    let up_front = lights && sched.shading.masks_up_front() && scene.run.reuse_visibility && !camera_moves && !geometry_moves;
    if up_front {
        s.add(Stage::Preprocess, shading::TraceMasks);
    }
    if lights {
        s.add(Stage::PerFrame, activation::ActivateLights::default());
        // Lights that outlive a frame without moving keep their shadow tests (static camera
        // and geometry). Lights from a file persist unless each lives one frame; reusing
        // their masks is exact either way.
        let persistent = from_file || (sched.clusterer().lights_persist() && !sched.clusterer().lights_move());
        if geometry_moves {
            // A static point's shadow ray can meet a moving mesh in any frame, so no mask
            // holds for a light's life, not even one of a static mesh's pixels. Keeping the
            // static meshes' part (a mask per light against them, a trace per frame against
            // the moving ones) would be exact in exact arithmetic, but two BVHs round their
            // tests unlike the scene's one, so the frames would not be bit for bit those of
            // tracing every ray; the reuse is left out instead.
            s.leave_out(
                "cache_visibility",
                format!(
                    "{entries} move: a moving mesh can shadow any point in any frame, static meshes' points included, so no shadow test holds across frames"
                ),
            );
        } else if camera_moves {
            s.leave_out("cache_visibility", "the camera moves: a mask holds a bit per pixel, and a pixel sees another point every frame");
        } else if up_front {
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
