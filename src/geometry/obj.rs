//! Wavefront OBJ meshes via `tobj`, triangulated on load, with MTL `Kd` as albedo.

use super::Mesh;
use crate::scene::Assets;
use crate::{Error, Result};
use glam::Vec3;
use std::io::{BufReader, Cursor};
use std::path::Path;

/// Albedo of faces with no material.
pub const DEFAULT_ALBEDO: Vec3 = Vec3::splat(0.8);

/// The MTL files the OBJ `path` names (`mtllib` lines), relative to the scene like `path`.
pub fn material_files(assets: &Assets, path: &str) -> Result<Vec<String>> {
    let text = String::from_utf8_lossy(&assets.read(path)?).into_owned();
    let base = Path::new(path).parent().unwrap_or(Path::new(""));
    Ok(text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("mtllib "))
        .map(|name| base.join(name.trim()).to_string_lossy().into_owned())
        .collect())
}

/// The MTL files the OBJ `path` names that cannot be read (their faces get
/// [`DEFAULT_ALBEDO`]), as shown in messages.
pub fn missing_material_files(assets: &Assets, path: &str) -> Result<Vec<String>> {
    Ok(material_files(assets, path)?
        .into_iter()
        .filter(|m| assets.check(m).is_err())
        .map(|m| assets.display_path(&m).display().to_string())
        .collect())
}

/// Load `path` (relative to the scene) as one mesh: positions scaled by `scale` then
/// translated; albedo from `albedo`, else the face's MTL `Kd` (clamped to [0, 1]), else
/// [`DEFAULT_ALBEDO`]. With `smooth`, the file's vertex normals become shading normals.
pub fn load(assets: &Assets, path: &str, albedo: Option<Vec3>, scale: f32, translate: Vec3, smooth: bool) -> Result<Mesh> {
    let shown = assets.display_path(path);
    let bytes = assets.read(path)?;
    let dir = Path::new(path).parent().map(Path::to_path_buf).unwrap_or_default();
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, materials) = tobj::load_obj_buf(&mut BufReader::new(Cursor::new(bytes)), &opts, |mtl| {
        let rel = dir.join(mtl);
        let data = assets.read(&rel.to_string_lossy()).map_err(|_| tobj::LoadError::OpenFileFailed)?;
        tobj::load_mtl_buf(&mut BufReader::new(Cursor::new(data)))
    })
    .map_err(|e| Error::Obj { path: shown.clone(), message: e.to_string() })?;
    // A missing or broken MTL leaves the faces with the default albedo rather than failing.
    let kd: Vec<Vec3> = materials
        .map(|ms| ms.iter().map(|m| m.diffuse.map(|d| Vec3::from(d).clamp(Vec3::ZERO, Vec3::ONE)).unwrap_or(DEFAULT_ALBEDO)).collect())
        .unwrap_or_default();

    let mut mesh = Mesh::default();
    let mut normals = Vec::new();
    let mut all_have_normals = true;
    for model in &models {
        let m = &model.mesh;
        let a = albedo.unwrap_or_else(|| m.material_id.and_then(|id| kd.get(id).copied()).unwrap_or(DEFAULT_ALBEDO));
        let pos = |k: usize| Vec3::new(m.positions[3 * k], m.positions[3 * k + 1], m.positions[3 * k + 2]) * scale + translate;
        let has_n = m.normals.len() == m.positions.len();
        all_have_normals &= has_n;
        for f in m.indices.chunks_exact(3) {
            let (i0, i1, i2) = (f[0] as usize, f[1] as usize, f[2] as usize);
            if [i0, i1, i2].iter().any(|&i| 3 * i + 2 >= m.positions.len()) {
                return Err(Error::Obj { path: shown, message: format!("model `{}`: face index out of range", model.name) });
            }
            mesh.push([pos(i0), pos(i1), pos(i2)], a);
            if has_n {
                let n = |k: usize| Vec3::new(m.normals[3 * k], m.normals[3 * k + 1], m.normals[3 * k + 2]).normalize_or_zero();
                normals.push([n(i0), n(i1), n(i2)]);
            }
        }
    }
    if mesh.is_empty() {
        return Err(Error::Obj { path: shown, message: "no triangles".into() });
    }
    if smooth && all_have_normals {
        mesh.normals = Some(normals);
    }
    Ok(mesh)
}
