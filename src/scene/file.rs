//! Raw scene types, exactly as written in RON. Every struct denies unknown fields.
//!
//! ```ron
//! Scene(
//!     name: "tiny",
//!     camera: (eye: (0, 1, 5), target: (0, 1, 0), fov_y: 40, width: 64, height: 64),
//!     geometry: [ Sphere(center: (0, 1, 0), radius: 1, albedo: (0.5, 0.5, 0.5)) ],
//!     environment: Constant(radiance: (1, 1, 1)),
//!     schedule: (sampler: Importance(samples: 64), clusterer: PerFrame),
//! )
//! ```

use super::motion::{CameraMotion, MeshMotion};
use crate::color::ToneMap;
use crate::envmap::Interpolation;
use crate::systems::{clustering::ClustererConfig, sampling::SamplerConfig, shading::ShadingConfig};
use serde::{Deserialize, Serialize};

/// A 3-vector as written in RON: `(x, y, z)`.
pub type V3 = [f32; 3];

/// The whole scene file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Scene")]
pub struct SceneFile {
    /// Name; the default output folder is `out/<name>/`.
    pub name: String,
    /// The pinhole camera (static, or moving with `camera.motion`).
    pub camera: CameraConfig,
    /// Meshes and primitives; empty means only the environment is seen (no BVH is built).
    #[serde(default)]
    pub geometry: Vec<GeometryConfig>,
    /// The video environment map.
    pub environment: EnvironmentConfig,
    /// What is written and how previews look.
    #[serde(default)]
    pub output: OutputConfig,
    /// Limits and policies for input files.
    #[serde(default)]
    pub input: InputConfig,
    /// The default schedule (variant `default`).
    pub schedule: ScheduleConfig,
    /// Named alternative schedules, selected with `play --variant NAME`.
    #[serde(default)]
    pub variants: Vec<VariantConfig>,
}

/// Pinhole camera. Image x grows to the viewer's right, y downward; pixel centres at +0.5.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Eye position (world units).
    pub eye: V3,
    /// Point looked at.
    pub target: V3,
    /// Up vector (need not be orthogonal to the view direction); default +Y.
    #[serde(default = "up")]
    pub up: V3,
    /// Vertical field of view, degrees, in (0, 180).
    pub fov_y: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Primary rays per pixel, N = s² (1, 4, 9, 16, …): an s × s grid of strata, one
    /// jittered ray in each, averaged by a box filter. The positions are the same in every
    /// frame and for every shading, the reference included. 1 (the default) is one ray
    /// through the pixel centre.
    #[serde(default = "one_sample", skip_serializing_if = "is_one_sample")]
    pub pixel_samples: u32,
    /// Keyframes of eye, target, up and fov_y over the frames ([`CameraMotion`]); none: a
    /// static camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<CameraMotion>,
}

fn one_sample() -> u32 {
    1
}

fn is_one_sample(n: &u32) -> bool {
    *n == 1
}

fn up() -> V3 {
    [0.0, 1.0, 0.0]
}

/// A mesh file or a built-in primitive. Albedo is linear RGB in [0, 1], Lambertian.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum GeometryConfig {
    /// A Wavefront OBJ (triangulated on load). Albedo is the scene's, else the MTL's `Kd`, else 0.8.
    Obj {
        /// Path relative to the scene file.
        path: String,
        /// Overrides every material's `Kd`.
        #[serde(default)]
        albedo: Option<Albedo>,
        /// Uniform scale applied first.
        #[serde(default = "one")]
        scale: f32,
        /// Translation applied after scaling.
        #[serde(default)]
        translate: V3,
        /// Interpolate the file's vertex normals (if it has them) instead of flat normals.
        #[serde(default)]
        smooth: bool,
        /// A rigid motion over the frames ([`MeshMotion`]); none: static.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        motion: Option<MeshMotion>,
    },
    /// A square of side `size` centred at `center`, facing `normal`.
    Plane {
        /// Centre.
        center: V3,
        /// Normal (normalised on load).
        normal: V3,
        /// Side length (world units).
        size: f32,
        /// Albedo.
        albedo: V3,
        /// A rigid motion over the frames ([`MeshMotion`]); none: static.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        motion: Option<MeshMotion>,
    },
    /// The parallelogram `corner + s·edge_u + t·edge_v`, s, t ∈ [0, 1].
    Quad {
        /// One corner.
        corner: V3,
        /// First edge.
        edge_u: V3,
        /// Second edge.
        edge_v: V3,
        /// Albedo.
        albedo: V3,
        /// A rigid motion over the frames ([`MeshMotion`]); none: static.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        motion: Option<MeshMotion>,
    },
    /// A UV sphere tessellated into `segments × segments/2` quads.
    Sphere {
        /// Centre.
        center: V3,
        /// Radius (world units).
        radius: f32,
        /// Albedo.
        albedo: V3,
        /// Segments around the equator (≥ 3).
        #[serde(default = "sphere_segments")]
        segments: u32,
        /// A rigid motion over the frames ([`MeshMotion`]); none: static.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        motion: Option<MeshMotion>,
    },
    /// An axis-aligned box.
    Box {
        /// Minimum corner.
        min: V3,
        /// Maximum corner.
        max: V3,
        /// Albedo.
        albedo: V3,
        /// A rigid motion over the frames ([`MeshMotion`]); none: static.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        motion: Option<MeshMotion>,
    },
}

impl GeometryConfig {
    /// The entry's motion, if it has one.
    pub fn motion(&self) -> Option<&MeshMotion> {
        match self {
            GeometryConfig::Obj { motion, .. }
            | GeometryConfig::Plane { motion, .. }
            | GeometryConfig::Quad { motion, .. }
            | GeometryConfig::Sphere { motion, .. }
            | GeometryConfig::Box { motion, .. } => motion.as_ref(),
        }
    }

    /// True when the entry's transform changes over the frames.
    pub fn moves(&self) -> bool {
        self.motion().is_some_and(MeshMotion::moves)
    }
}

/// An albedo inside an `Option`, written `Some((r, g, b))`. (A newtype, so that the
/// scene syntax's unwrapped variant newtypes, see [`parse_ron`](super::parse_ron), do not
/// take the tuple's own parentheses for the `Some`'s.)
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Albedo(pub V3);

fn one() -> f32 {
    1.0
}
fn sphere_segments() -> u32 {
    48
}

/// The video environment map (VEM): where its lat-long frames come from.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum EnvironmentConfig {
    /// Numbered EXR or HDR files: `pattern` with a run of `#` replaced by the zero-padded
    /// frame number, for file numbers `start..=end`. VEM frame 0 is file `start`.
    Sequence {
        /// e.g. `"vem/sky_####.exr"`, relative to the scene file.
        pattern: String,
        /// First file number.
        start: u32,
        /// Last file number (inclusive).
        end: u32,
        /// How texels are interpolated, for the background, the lights and the reference
        /// alike (`Nearest` or `Bilinear`).
        #[serde(default, skip_serializing_if = "Interpolation::is_nearest")]
        interpolation: Interpolation,
        /// A static turn about +Y, degrees, right-handed (what the map shows along `d0` is
        /// seen along `R_y(rotation_y)·d0`), applied to every frame.
        #[serde(default, skip_serializing_if = "is_zero")]
        rotation_y: f32,
        /// Small bright discs added to the frames they are on in (after any turn).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        lamps: Vec<LampConfig>,
    },
    /// One static map: a single frame.
    Static {
        /// An `.exr` or `.hdr` file, relative to the scene file.
        path: String,
        /// How texels are interpolated, for the background, the lights and the reference
        /// alike (`Nearest` or `Bilinear`).
        #[serde(default, skip_serializing_if = "Interpolation::is_nearest")]
        interpolation: Interpolation,
        /// A static turn about +Y, degrees, right-handed (what the map shows along `d0` is
        /// seen along `R_y(rotation_y)·d0`), applied to every frame.
        #[serde(default, skip_serializing_if = "is_zero")]
        rotation_y: f32,
        /// Small bright discs added to the frames they are on in (after any turn).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        lamps: Vec<LampConfig>,
    },
    /// A static map rotated about +Y: frame t is turned by `turns · 360° · t / frames` (plus
    /// `rotation_y`), resampled linearly along rows (exact for whole-texel steps).
    Rotating {
        /// An `.exr` or `.hdr` file.
        path: String,
        /// Number of frames.
        frames: u32,
        /// Whole turns over the sequence.
        #[serde(default = "one")]
        turns: f32,
        /// How texels are interpolated, for the background, the lights and the reference
        /// alike (`Nearest` or `Bilinear`).
        #[serde(default, skip_serializing_if = "Interpolation::is_nearest")]
        interpolation: Interpolation,
        /// A static turn about +Y, degrees, right-handed (what the map shows along `d0` is
        /// seen along `R_y(rotation_y)·d0`), applied to every frame.
        #[serde(default, skip_serializing_if = "is_zero")]
        rotation_y: f32,
        /// Small bright discs added to the frames they are on in (after any turn).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        lamps: Vec<LampConfig>,
    },
    /// Preetham's analytic sky with a sun disc moving along `sun_path`.
    SunSky {
        /// Map width (texels).
        width: u32,
        /// Map height (texels).
        height: u32,
        /// Number of frames.
        frames: u32,
        /// Key positions `(azimuth°, elevation°)`, linearly interpolated over the frames.
        /// Azimuth is the lat-long φ: 0 towards −Z, 90 towards +X.
        sun_path: Vec<(f32, f32)>,
        /// Atmospheric turbidity, in [1.7, 10].
        #[serde(default = "turbidity")]
        turbidity: f32,
        /// Sun disc angular diameter, degrees (the real sun: 0.53).
        #[serde(default = "sun_diameter")]
        sun_diameter: f32,
        /// Sun disc luminance over zenith sky luminance.
        #[serde(default = "sun_to_sky")]
        sun_to_sky: f32,
        /// Zenith sky luminance (scales everything).
        #[serde(default = "one")]
        scale: f32,
        /// Ground radiance below the horizon, as a fraction of the zenith's.
        #[serde(default = "ground_albedo")]
        ground_albedo: f32,
        /// Time-keyed gain of the sun disc (the sky is left as it is), `[(frame, gain), …]`:
        /// linear between keys, the first key's gain before it and the last's after it;
        /// empty (the default) is 1 in every frame. Passing clouds: `[(8, 1.0), (11, 0.3),
        /// (14, 1.0)]`.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        sun_gain: Vec<(u32, f32)>,
        /// How texels are interpolated, for the background, the lights and the reference
        /// alike (`Nearest` or `Bilinear`).
        #[serde(default, skip_serializing_if = "Interpolation::is_nearest")]
        interpolation: Interpolation,
        /// A static turn about +Y, degrees, right-handed (what the map shows along `d0` is
        /// seen along `R_y(rotation_y)·d0`), applied to every frame.
        #[serde(default, skip_serializing_if = "is_zero")]
        rotation_y: f32,
        /// Small bright discs added to the frames they are on in (after any turn).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        lamps: Vec<LampConfig>,
    },
    /// A constant environment (the white furnace), one frame unless `frames` says otherwise.
    Constant {
        /// Radiance in every direction.
        radiance: V3,
        /// Map width (texels).
        #[serde(default = "const_w")]
        width: u32,
        /// Map height (texels).
        #[serde(default = "const_h")]
        height: u32,
        /// Number of frames.
        #[serde(default = "one_u32")]
        frames: u32,
        /// How texels are interpolated, for the background, the lights and the reference
        /// alike (`Nearest` or `Bilinear`).
        #[serde(default, skip_serializing_if = "Interpolation::is_nearest")]
        interpolation: Interpolation,
        /// A static turn about +Y, degrees, right-handed (what the map shows along `d0` is
        /// seen along `R_y(rotation_y)·d0`), applied to every frame.
        #[serde(default, skip_serializing_if = "is_zero")]
        rotation_y: f32,
        /// Small bright discs added to the frames they are on in (after any turn).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        lamps: Vec<LampConfig>,
    },
}

/// A lamp: a disc of uniform radiance added to a source's frames `on..off` (frame `on`
/// lit, frame `off` not), at a fixed direction in the world (after any turn of the map).
/// Its power `radiance × 2π(1 − cos(diameter/2))` is splatted over the texels it overlaps as
/// the sun's is, so it is right at any map resolution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LampConfig {
    /// Lat-long azimuth of the disc's centre, degrees (as `sun_path`: 0 towards −Z, 90 towards +X).
    pub azimuth: f32,
    /// Elevation of the disc's centre above the horizon, degrees, in [−90, 90] (a lamp below
    /// the horizon is not occluded: it is part of the map).
    pub elevation: f32,
    /// Angular diameter, degrees, in (0, 90].
    #[serde(default = "lamp_diameter")]
    pub diameter: f32,
    /// Linear RGB radiance of the disc, each ≥ 0.
    pub radiance: V3,
    /// First frame it is on (inclusive).
    #[serde(default)]
    pub on: u32,
    /// First frame it is off again (exclusive end, > `on`, ≤ the frame count); `None`: on to
    /// the last frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub off: Option<u32>,
}

impl LampConfig {
    /// True when the lamp shines in frame `t`: `on ≤ t < off`.
    pub fn is_on(&self, t: u32) -> bool {
        t >= self.on && self.off.map_or(true, |off| t < off)
    }
}

fn lamp_diameter() -> f32 {
    2.0
}

fn is_zero(x: &f32) -> bool {
    *x == 0.0
}
fn turbidity() -> f32 {
    3.0
}
fn sun_diameter() -> f32 {
    0.53
}
fn sun_to_sky() -> f32 {
    1.0e5
}
fn ground_albedo() -> f32 {
    0.2
}
fn const_w() -> u32 {
    64
}
fn const_h() -> u32 {
    32
}
fn one_u32() -> u32 {
    1
}

impl EnvironmentConfig {
    /// How the source's texels are interpolated.
    pub fn interpolation(&self) -> Interpolation {
        match self {
            EnvironmentConfig::Sequence { interpolation, .. }
            | EnvironmentConfig::Static { interpolation, .. }
            | EnvironmentConfig::Rotating { interpolation, .. }
            | EnvironmentConfig::SunSky { interpolation, .. }
            | EnvironmentConfig::Constant { interpolation, .. } => *interpolation,
        }
    }

    /// The source's static turn about +Y, degrees.
    pub fn rotation_y(&self) -> f32 {
        match self {
            EnvironmentConfig::Sequence { rotation_y, .. }
            | EnvironmentConfig::Static { rotation_y, .. }
            | EnvironmentConfig::Rotating { rotation_y, .. }
            | EnvironmentConfig::SunSky { rotation_y, .. }
            | EnvironmentConfig::Constant { rotation_y, .. } => *rotation_y,
        }
    }

    /// The source's lamps.
    pub fn lamps(&self) -> &[LampConfig] {
        match self {
            EnvironmentConfig::Sequence { lamps, .. }
            | EnvironmentConfig::Static { lamps, .. }
            | EnvironmentConfig::Rotating { lamps, .. }
            | EnvironmentConfig::SunSky { lamps, .. }
            | EnvironmentConfig::Constant { lamps, .. } => lamps,
        }
    }

    /// Number of frames in the VEM.
    pub fn frame_count(&self) -> u32 {
        match self {
            EnvironmentConfig::Sequence { start, end, .. } => end.saturating_sub(*start) + 1,
            EnvironmentConfig::Static { .. } => 1,
            EnvironmentConfig::Rotating { frames, .. }
            | EnvironmentConfig::SunSky { frames, .. }
            | EnvironmentConfig::Constant { frames, .. } => *frames,
        }
    }
}

/// An output file kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Format {
    /// `frames/NNNN.exr`, linear RGB f32.
    Exr,
    /// `frames/NNNN.png`, exposed, tone-mapped, sRGB 8-bit.
    Png,
    /// `preview.gif`, the PNG frames as an animation.
    Gif,
}

/// What `play` writes and how previews look.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Output folder, relative to the scene file's folder (the working directory for the
    /// built-in scene); default `out/<scene name>` relative to the working directory.
    #[serde(default)]
    pub dir: Option<String>,
    /// Files to write.
    #[serde(default = "formats")]
    pub formats: Vec<Format>,
    /// Preview exposure, stops (PNG/GIF = linear × 2^exposure, tone-mapped).
    #[serde(default)]
    pub exposure: f32,
    /// Preview tone map.
    #[serde(default = "tone_map")]
    pub tone_map: ToneMap,
    /// GIF frame delay, milliseconds.
    #[serde(default = "gif_delay")]
    pub gif_delay_ms: u32,
}

fn formats() -> Vec<Format> {
    vec![Format::Exr, Format::Png, Format::Gif]
}
fn tone_map() -> ToneMap {
    ToneMap::Aces
}
fn gif_delay() -> u32 {
    80
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig { dir: None, formats: formats(), exposure: 0.0, tone_map: tone_map(), gif_delay_ms: gif_delay() }
    }
}

/// What to do with a texel that is negative, NaN or infinite in an input map.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum InvalidTexels {
    /// Refuse the file, naming it and the first bad texel.
    #[default]
    Error,
    /// Replace each bad texel by 0 and report how many were changed (in `run.json`).
    Zero,
}

/// Limits and policies for input files.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputConfig {
    /// Largest environment map accepted, in texels; checked against the file header before
    /// any pixel storage is allocated.
    #[serde(default = "max_texels")]
    pub max_texels: u64,
    /// Policy for negative, NaN and infinite texels.
    #[serde(default)]
    pub invalid_texels: InvalidTexels,
    /// Largest estimated peak memory of a run, bytes; `None`: 40% of the machine's physical
    /// memory. A run estimated above it is refused before it allocates (`--force` runs it).
    #[serde(default)]
    pub max_memory: Option<u64>,
}

fn max_texels() -> u64 {
    crate::envmap::io::DEFAULT_MAX_TEXELS
}

impl Default for InputConfig {
    fn default() -> Self {
        InputConfig { max_texels: max_texels(), invalid_texels: InvalidTexels::Error, max_memory: None }
    }
}

/// Which systems run and with what parameters.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Seed of every random stream.
    #[serde(default)]
    pub seed: u64,
    /// How each frame's environment is sampled; required for a shading that uses lights,
    /// optional (unused) for `Reference`. Read it with [`ScheduleConfig::sampler`].
    #[serde(default, skip_serializing_if = "Option::is_none", rename = "sampler")]
    pub sampler_config: Option<SamplerConfig>,
    /// How samples become lights; required for a shading that uses lights, optional
    /// (unused) for `Reference`. Read it with [`ScheduleConfig::clusterer`].
    #[serde(default, skip_serializing_if = "Option::is_none", rename = "clusterer")]
    pub clusterer_config: Option<ClustererConfig>,
    /// How frames are shaded.
    #[serde(default)]
    pub shading: ShadingConfig,
}

/// The sampler of a schedule that names none (a `Reference`, which draws no lights): what
/// the plan's shadow-ray probe draws its directions with.
static NO_SAMPLER: std::sync::LazyLock<SamplerConfig> = std::sync::LazyLock::new(|| {
    SamplerConfig::Importance(crate::systems::sampling::Draw {
        samples: 64,
        xi: crate::systems::sampling::XiPattern::Independent,
        same_every_frame: false,
    })
});

impl ScheduleConfig {
    /// The sampler; for a schedule that names none (validation allows that only where the
    /// shading uses no lights), 64 importance samples per frame, which only the plan's
    /// shadow-ray probe uses.
    pub fn sampler(&self) -> &SamplerConfig {
        self.sampler_config.as_ref().unwrap_or(&NO_SAMPLER)
    }

    /// The clusterer; `PerFrame` for a schedule that names none (where the shading uses no
    /// lights, nothing clusters).
    pub fn clusterer(&self) -> &ClustererConfig {
        self.clusterer_config.as_ref().unwrap_or(&ClustererConfig::PerFrame)
    }

    /// True when a run of this schedule depends on its `seed`, as its families say: the
    /// shader's own random numbers, and, when the run draws its lights (`draws_lights`, see
    /// [`crate::systems::draws_lights`]), the sampler's and the clusterer's. A schedule for
    /// which this is false renders the same frames whatever the seed.
    pub fn uses_seed(&self, draws_lights: bool) -> bool {
        self.shading.uses_seed() || (draws_lights && (self.sampler().uses_seed() || self.clusterer().uses_seed()))
    }
}

/// A named alternative schedule.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantConfig {
    /// Name for `--variant` (not `default`).
    pub name: String,
    /// The schedule.
    pub schedule: ScheduleConfig,
}
