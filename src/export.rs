//! A dibl-ecs scene as a Mitsuba 3 scene, for rendering one frame with Mitsuba's `direct`
//! integrator under the same conditions: camera, meshes and albedos, two-sided Lambertian
//! surfaces, the frame's environment map (our lat-long convention is Mitsuba's `envmap`
//! with the identity transform, which interpolates bilinearly as `interpolation: Bilinear`
//! does) and the pixel filter (box).
//!
//! Written: `scene.xml`, one binary PLY per (geometry entry, albedo) with unshared corners
//! (and the corners' normals where the mesh has smooth normals, else `face_normals`), and
//! `env.exr`, the frame exactly as dibl-ecs renders it (after any rotation). Mitsuba is not
//! a dependency: this writes files only.

use crate::envmap::io::write_exr;
use crate::envmap::source::load_frame;
use crate::envmap::Interpolation;
use crate::geometry::{self, Mesh};
use crate::io::{create_dir, write_bytes_atomic};
use crate::scene::Scene;
use crate::Result;
use glam::Vec3;
use std::fmt::Write as _;
use std::path::Path;

/// What [`export_mitsuba`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Exported {
    /// The scene file, `dir/scene.xml`.
    pub xml: std::path::PathBuf,
    /// Number of PLY shapes.
    pub shapes: usize,
    /// Number of triangles over all shapes.
    pub triangles: usize,
}

/// Write frame `frame` of `scene` into `dir` as a Mitsuba 3 scene rendering `spp` samples
/// per pixel (a `multijitter` sampler: stratified jittered positions in each pixel, as
/// `camera.pixel_samples` does, with a box filter).
pub fn export_mitsuba(scene: &Scene, frame: u32, spp: u32, dir: &Path) -> Result<Exported> {
    create_dir(dir)?;
    let (env, _) = load_frame(&scene.environment, &scene.input, &scene.assets, frame)?;
    write_exr(&dir.join("env.exr"), env.width, env.height, &env.texels)?;
    // The camera and meshes as they are posed in this frame.
    let c = &scene.camera.at(frame);
    let mut xml = String::new();
    let v = |a: [f32; 3]| format!("{:?}, {:?}, {:?}", a[0], a[1], a[2]);
    // `writeln!` into a String cannot fail.
    let _ = writeln!(xml, "<?xml version=\"1.0\" encoding=\"utf-8\"?>");
    // `--` may not appear inside an XML comment.
    let _ = writeln!(xml, "<!-- dibl-ecs scene \"{}\", frame {frame} -->", scene.name.replace('-', "_"));
    let _ = writeln!(xml, "<scene version=\"3.0.0\">");
    let _ = writeln!(xml, "  <integrator type=\"direct\"/>");
    let _ = writeln!(xml, "  <sensor type=\"perspective\">");
    let _ = writeln!(xml, "    <float name=\"fov\" value=\"{:?}\"/>", c.fov_y);
    let _ = writeln!(xml, "    <string name=\"fov_axis\" value=\"y\"/>");
    let _ = writeln!(xml, "    <float name=\"near_clip\" value=\"0.0001\"/>");
    let _ = writeln!(
        xml,
        "    <transform name=\"to_world\"><lookat origin=\"{}\" target=\"{}\" up=\"{}\"/></transform>",
        v(c.eye),
        v(c.target),
        v(c.up)
    );
    let _ = writeln!(xml, "    <sampler type=\"multijitter\"><integer name=\"sample_count\" value=\"{spp}\"/></sampler>");
    let _ = writeln!(xml, "    <film type=\"hdrfilm\">");
    let _ = writeln!(xml, "      <integer name=\"width\" value=\"{}\"/><integer name=\"height\" value=\"{}\"/>", c.width, c.height);
    let _ = writeln!(xml, "      <string name=\"pixel_format\" value=\"rgb\"/><rfilter type=\"box\"/>");
    let _ = writeln!(xml, "    </film>");
    let _ = writeln!(xml, "  </sensor>");
    if env.interpolation != Interpolation::Bilinear {
        // Mitsuba 3's envmap always interpolates bilinearly: a Nearest map is not the same
        // function there (the lighting differs by a fraction of a percent on smooth maps).
        let _ = writeln!(
            xml,
            "  <!-- the scene's map is Nearest; Mitsuba's envmap is bilinear: set interpolation: Bilinear to compare exactly -->"
        );
    }
    let _ = writeln!(xml, "  <emitter type=\"envmap\">");
    let _ = writeln!(xml, "    <string name=\"filename\" value=\"env.exr\"/>");
    let _ = writeln!(xml, "  </emitter>");
    let (mut shapes, mut triangles) = (0, 0);
    for (k, g) in scene.geometry.iter().enumerate() {
        let (mesh, _) = geometry::load_at(g, &scene.assets, frame)?;
        for (albedo, tris) in by_albedo(&mesh) {
            let name = format!("mesh_{k}_{shapes}.ply");
            write_bytes_atomic(&dir.join(&name), &ply(&mesh, &tris))?;
            let _ = writeln!(xml, "  <shape type=\"ply\">");
            let _ = writeln!(xml, "    <string name=\"filename\" value=\"{name}\"/>");
            if mesh.normals.is_none() {
                let _ = writeln!(xml, "    <boolean name=\"face_normals\" value=\"true\"/>");
            }
            let _ = writeln!(
                xml,
                "    <bsdf type=\"twosided\"><bsdf type=\"diffuse\"><rgb name=\"reflectance\" value=\"{:?}, {:?}, {:?}\"/></bsdf></bsdf>",
                albedo.x, albedo.y, albedo.z
            );
            let _ = writeln!(xml, "  </shape>");
            shapes += 1;
            triangles += tris.len();
        }
    }
    let _ = writeln!(xml, "</scene>");
    let path = dir.join("scene.xml");
    write_bytes_atomic(&path, xml.as_bytes())?;
    Ok(Exported { xml: path, shapes, triangles })
}

/// The mesh's triangles grouped by albedo, in order of first appearance (Mitsuba's BSDFs
/// are per shape).
fn by_albedo(mesh: &Mesh) -> Vec<(Vec3, Vec<usize>)> {
    let mut groups: Vec<(Vec3, Vec<usize>)> = Vec::new();
    for (t, a) in mesh.albedo.iter().enumerate() {
        match groups.iter_mut().find(|g| g.0.to_array().map(f32::to_bits) == a.to_array().map(f32::to_bits)) {
            Some(g) => g.1.push(t),
            None => groups.push((*a, vec![t])),
        }
    }
    groups
}

/// A binary little-endian PLY of triangles `tris` of `mesh`, three unshared corners each
/// (with the corners' normals when the mesh has them).
fn ply(mesh: &Mesh, tris: &[usize]) -> Vec<u8> {
    let normals = mesh.normals.as_ref();
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    let _ = writeln!(header, "element vertex {}", 3 * tris.len());
    header.push_str("property float x\nproperty float y\nproperty float z\n");
    if normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    let _ = writeln!(header, "element face {}", tris.len());
    header.push_str("property list uchar int vertex_indices\nend_header\n");
    let mut out = header.into_bytes();
    for &t in tris {
        for c in 0..3 {
            out.extend(mesh.triangles[t][c].to_array().iter().flat_map(|x| x.to_le_bytes()));
            if let Some(n) = normals {
                out.extend(n[t][c].to_array().iter().flat_map(|x| x.to_le_bytes()));
            }
        }
    }
    for k in 0..tris.len() as i32 {
        out.push(3);
        for c in 0..3 {
            out.extend((3 * k + c).to_le_bytes());
        }
    }
    out
}
