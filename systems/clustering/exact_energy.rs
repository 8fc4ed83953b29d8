//! Exact per-frame energy for persistent lights: in every frame `t`, each light alive at `t`
//! carries the exact integral `∫ L(ω, t) dω` of frame `t`'s map over its cell of the sphere,
//! instead of its members' sampled Σc (noisy) or their average over its lifetime (paper
//! Eq. 8, wrong in every frame where the map changes). The cells partition the sphere, so
//! the lights alive at `t` carry exactly frame `t`'s power, and nothing is drawn at random:
//! the energies have no sampling noise at all.
//!
//! The cells are built on the map's own cell grid ([`EnvMap::cells`]: its texels, or for a
//! `Bilinear` map the cells between texel centres, whose integrals are in closed form), each
//! map cell going, by its centre direction, to the alive light of largest `ω · d` (ties to
//! the lowest light index): the spherical Voronoi cells of the alive lights' directions.
//!
//! **Moment lights** ([`moment_lights`]) go one step further for shading: a directional
//! light of power `P` along `d` lights a Lambertian point with normal `n` by `P·(n·d)`,
//! while its cell lights it by `n · M` with `M = ∫_cell L(ω) ω dω` the cell's first moment,
//! for every `n` that sees the whole cell. A light along `M/|M|` with power `|M|` is
//! therefore exact for those normals, where power matching over-lights by `P/|M| ≥ 1` (a
//! few per cent for a cell 40° wide). A light keeps one direction over its life (its
//! shadows are traced once): the direction of its cells' moment summed over the lifetime
//! (the cells are then rebuilt around these directions), and in each frame it carries the
//! component of that frame's moment along it, `M_t · d`, per colour channel (at most the
//! cell's power in that channel). That is exact as far as `M_t` points along `d`; where a
//! frame's moment turns away from the light's direction (a feature moving within the
//! light's life), the normals across the turn get less than their cell gives. `M` is taken
//! on the map's cell grid, each map cell's power at its centre (a midpoint rule, with an
//! error of the order of a map cell's angular size squared).
//!
//! The directions are those the lights shade with in that frame (a direction track's entry
//! where the light moves). Work: map cells × alive lights per frame, frames in parallel,
//! each frame's sums in a fixed order (deterministic on any thread count).

use crate::color::LUMINANCE_WEIGHTS;
use crate::components::Lifetime;
use crate::envmap::EnvMap;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// One light's path through the sequence: its lifetime and its direction in every frame of
/// it (`dirs[t − start]`, unit vectors).
#[derive(Clone, Debug, PartialEq)]
pub struct LightPath {
    /// The frames it lives in.
    pub lifetime: Lifetime,
    /// Its direction in each frame of the lifetime.
    pub dirs: Vec<Vec3>,
}

/// What one light's cell holds in one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CellEnergy {
    /// `∫_cell L dω`, RGB power (radiance × sr, the units of a sample's weight).
    pub power: DVec3,
    /// `Σ P_c[k] ω_c` over the map cells `c` of the light's cell (RGB power `P_c`, centre
    /// `ω_c`), one vector per colour channel `k`: the cell's first moment, by the midpoint
    /// rule.
    pub moment: [DVec3; 3],
}

impl CellEnergy {
    /// The first moment of the cell's luminance (the Rec. 709 mix of the channels').
    pub fn luminance_moment(&self) -> DVec3 {
        (0..3).map(|k| self.moment[k] * LUMINANCE_WEIGHTS[k]).sum()
    }

    /// The moment's component along the unit direction `d`, per channel, clamped to
    /// `[0, power]`.
    pub fn along(&self, d: DVec3) -> DVec3 {
        DVec3::from_array(std::array::from_fn(|k| self.moment[k].dot(d).clamp(0.0, self.power[k].max(0.0))))
    }
}

/// The maps of frames `0..count`, each made on demand by `load(t)` and dropped once used
/// (so a pass over a long sequence holds one map per thread).
#[derive(Clone, Copy)]
pub struct FrameMaps<'a> {
    /// Number of frames.
    pub count: u32,
    /// Frame `t`'s map.
    pub load: &'a (dyn Fn(u32) -> crate::Result<std::sync::Arc<EnvMap>> + Sync),
}

/// The Voronoi cell energies of every light in every frame of its life:
/// `cells[l][t − start]`. Frame `t`'s map is `frames.load(t)`. In every frame with at least
/// one alive light the alive lights' powers add up to that frame's power (up to rounding).
pub fn cell_energies(frames: FrameMaps, lights: &[LightPath]) -> crate::Result<Vec<Vec<CellEnergy>>> {
    let per_frame: Vec<Vec<(usize, CellEnergy)>> =
        (0..frames.count).into_par_iter().map(|t| Ok(frame_energies(&*(frames.load)(t)?, t, lights))).collect::<crate::Result<_>>()?;
    let mut cells: Vec<Vec<CellEnergy>> = lights.iter().map(|l| vec![CellEnergy::default(); l.lifetime.frames() as usize]).collect();
    for (t, energies) in per_frame.into_iter().enumerate() {
        for (l, e) in energies {
            cells[l][t - lights[l].lifetime.start as usize] = e;
        }
    }
    Ok(cells)
}

/// The exact per-frame energy of every light (the power of its Voronoi cell in each frame
/// of its life, see [`cell_energies`]).
pub fn exact_tracks(frames: FrameMaps, lights: &[LightPath]) -> crate::Result<Vec<Vec<DVec3>>> {
    Ok(cell_energies(frames, lights)?.into_iter().map(|c| c.into_iter().map(|e| e.power).collect()).collect())
}

/// Moment lights (see the module doc): for every light, its one direction over its life and
/// its per-frame power, `(direction, track)`. A light whose summed moment vanishes keeps
/// its own direction.
pub fn moment_lights(frames: FrameMaps, lights: &[LightPath]) -> crate::Result<Vec<(Vec3, Vec<DVec3>)>> {
    let first = cell_energies(frames, lights)?;
    let dirs: Vec<Vec3> = lights
        .iter()
        .zip(&first)
        .map(|(l, cells)| {
            let m: DVec3 = cells.iter().map(|e| e.luminance_moment()).sum();
            if m.length() > 1e-300 {
                m.normalize().as_vec3()
            } else {
                l.dirs[0]
            }
        })
        .collect();
    let moved: Vec<LightPath> =
        lights.iter().zip(&dirs).map(|(l, &d)| LightPath { lifetime: l.lifetime, dirs: vec![d; l.lifetime.frames() as usize] }).collect();
    let cells = cell_energies(frames, &moved)?;
    Ok(dirs
        .into_iter()
        .zip(cells)
        .map(|(d, cells)| {
            let track = cells.iter().map(|e| e.along(d.as_dvec3())).collect();
            (d, track)
        })
        .collect())
}

/// The cell energies of the lights alive in frame `t`: `(light index, energy)`, in index
/// order.
fn frame_energies(map: &EnvMap, t: u32, lights: &[LightPath]) -> Vec<(usize, CellEnergy)> {
    let alive: Vec<(usize, Vec3)> = (0..lights.len())
        .filter(|&l| lights[l].lifetime.contains(t))
        .map(|l| (l, lights[l].dirs[(t - lights[l].lifetime.start) as usize]))
        .collect();
    voronoi_energies(map, &alive)
}

/// Map rows per parallel work item: fixed, so the sums do not depend on the thread count.
const ROWS_PER_ITEM: usize = 8;

/// The energies of the spherical Voronoi cells of `lights` (`(light index, direction)`) on
/// `map`'s cell grid: `(light index, energy)` in the order given.
fn voronoi_energies(map: &EnvMap, lights: &[(usize, Vec3)]) -> Vec<(usize, CellEnergy)> {
    if lights.is_empty() {
        return Vec::new();
    }
    let dirs: Vec<DVec3> = lights.iter().map(|l| l.1.as_dvec3()).collect();
    let cells = map.cells();
    let powers = map.cell_powers();
    let partial: Vec<Vec<CellEnergy>> = (0..cells.rows.div_ceil(ROWS_PER_ITEM))
        .into_par_iter()
        .map(|item| {
            let mut sums = vec![CellEnergy::default(); dirs.len()];
            for j in item * ROWS_PER_ITEM..((item + 1) * ROWS_PER_ITEM).min(cells.rows) {
                for i in 0..cells.columns {
                    let power = powers[j * cells.columns + i];
                    if power.max_element() <= 0.0 {
                        continue; // black: nothing to give
                    }
                    let c = cells.center(i, j).as_dvec3();
                    // The nearest light: largest cosine, ties to the lowest index.
                    let (mut best, mut cos) = (0, dirs[0].dot(c));
                    for (k, d) in dirs.iter().enumerate().skip(1) {
                        let x = d.dot(c);
                        if x > cos {
                            (best, cos) = (k, x);
                        }
                    }
                    let sum = &mut sums[best];
                    sum.power += power;
                    for k in 0..3 {
                        sum.moment[k] += power[k] * c;
                    }
                }
            }
            sums
        })
        .collect();
    let mut sums = vec![CellEnergy::default(); dirs.len()];
    for part in partial {
        for (s, p) in sums.iter_mut().zip(part) {
            s.power += p.power;
            for k in 0..3 {
                s.moment[k] += p.moment[k];
            }
        }
    }
    lights.iter().map(|l| l.0).zip(sums).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envmap::Interpolation;

    fn map(w: usize, h: usize, interpolation: Interpolation) -> EnvMap {
        let texels = (0..w * h).map(|k| Vec3::new(1.0 + (k % 7) as f32, 0.5 + (k % 3) as f32, (k % 5) as f32)).collect();
        EnvMap::new(w, h, texels).with_interpolation(interpolation)
    }

    fn path(start: u32, end: u32, d: Vec3) -> LightPath {
        LightPath { lifetime: Lifetime { start, end }, dirs: vec![d.normalize(); (end - start + 1) as usize] }
    }

    /// The slice's maps as the frames of a pass.
    fn tracks_of(frames: &[&EnvMap], lights: &[LightPath]) -> Vec<Vec<DVec3>> {
        let load = |t: u32| Ok(std::sync::Arc::new(frames[t as usize].clone()));
        exact_tracks(FrameMaps { count: frames.len() as u32, load: &load }, lights).unwrap()
    }

    fn moments_of(frames: &[&EnvMap], lights: &[LightPath]) -> Vec<(Vec3, Vec<DVec3>)> {
        let load = |t: u32| Ok(std::sync::Arc::new(frames[t as usize].clone()));
        moment_lights(FrameMaps { count: frames.len() as u32, load: &load }, lights).unwrap()
    }

    #[test]
    fn alive_lights_carry_exactly_each_frames_power() {
        for interpolation in [Interpolation::Nearest, Interpolation::Bilinear] {
            let frames = [map(16, 8, interpolation), map(16, 8, interpolation)];
            let refs: Vec<&EnvMap> = frames.iter().collect();
            let lights = [path(0, 1, Vec3::Y), path(0, 0, Vec3::X), path(1, 1, -Vec3::Z), path(0, 1, Vec3::new(-1.0, -1.0, 0.3))];
            let tracks = tracks_of(&refs, &lights);
            for t in 0..2u32 {
                let sum: DVec3 = (0..lights.len())
                    .filter(|&l| lights[l].lifetime.contains(t))
                    .map(|l| tracks[l][(t - lights[l].lifetime.start) as usize])
                    .sum();
                let want = frames[t as usize].power();
                assert!((sum - want).abs().max_element() < 1e-12 * want.max_element(), "{interpolation:?} {t}: {sum} vs {want}");
            }
        }
    }

    #[test]
    fn voronoi_cells_of_opposite_lights_are_the_two_hemispheres() {
        // Lights at ±Y on a map brighter in its upper half: each carries its hemisphere.
        let (w, h) = (8, 6);
        let texels = (0..w * h).map(|k| if k / w < h / 2 { Vec3::splat(3.0) } else { Vec3::ONE }).collect();
        let m = EnvMap::new(w, h, texels);
        let tracks = tracks_of(&[&m], &[path(0, 0, Vec3::Y), path(0, 0, -Vec3::Y)]);
        let hemisphere = 2.0 * std::f64::consts::PI;
        assert!((tracks[0][0].x - 3.0 * hemisphere).abs() < 1e-9 && (tracks[1][0].x - hemisphere).abs() < 1e-9, "{tracks:?}");
    }

    #[test]
    fn a_moment_light_lights_every_normal_that_sees_its_cell_exactly_on_the_cell_grid() {
        // One light off-centre over a bright cap around +Y (the rest black): the moment
        // light moves onto the cap's axis, and for normals that see the whole cap its
        // irradiance P·(n·d) equals the cap's ∫ L (n·ω) dω, which power matching misses.
        let (w, h) = (64, 32);
        let texels = (0..w * h).map(|k| if k / w < 6 { Vec3::new(2.0, 1.0, 0.5) } else { Vec3::ZERO }).collect();
        let m = EnvMap::new(w, h, texels);
        let light = path(0, 0, Vec3::new(0.3, 1.0, 0.0));
        let lights = moments_of(&[&m], std::slice::from_ref(&light));
        let (d, track) = &lights[0];
        assert!(d.y > 0.999_999, "moment direction {d}");
        let cells = m.cells();
        for n in [Vec3::Y, Vec3::new(0.3, 1.0, 0.2).normalize(), Vec3::new(-0.5, 1.0, 0.4).normalize()] {
            let mut exact = DVec3::ZERO;
            for (k, p) in m.cell_powers().into_iter().enumerate() {
                exact += p * cells.center(k % cells.columns, k / cells.columns).dot(n).max(0.0) as f64;
            }
            let light_gives = track[0] * d.dot(n).max(0.0) as f64;
            let power_gives = m.power() * light.dirs[0].dot(n).max(0.0) as f64;
            assert!((light_gives - exact).abs().max_element() < 1e-6 * exact.x, "n = {n}: {light_gives} vs {exact}");
            assert!((power_gives - exact).abs().max_element() > 1e-3 * exact.x, "n = {n}: power matching is exact too?");
        }
    }

    #[test]
    fn moment_lights_carry_each_channels_moment_along_them_in_every_frame() {
        // Two frames that differ, three lights with overlapping lives: against a direct
        // sum over the map cells nearest each light's final direction, per channel.
        let frames = [map(24, 12, Interpolation::Nearest), {
            let mut m = map(24, 12, Interpolation::Nearest);
            m.texels.iter_mut().enumerate().for_each(|(k, c)| *c *= 1.0 + (k % 4) as f32);
            m
        }];
        let refs: Vec<&EnvMap> = frames.iter().collect();
        let lights = [path(0, 1, Vec3::new(0.2, 1.0, 0.1)), path(0, 0, Vec3::new(1.0, -0.2, 0.3)), path(0, 1, Vec3::new(-0.6, -0.4, -1.0))];
        let made = moments_of(&refs, &lights);
        for t in 0..2u32 {
            let alive: Vec<usize> = (0..lights.len()).filter(|&l| lights[l].lifetime.contains(t)).collect();
            let m = &frames[t as usize];
            let cells = m.cells();
            let mut want = vec![[DVec3::ZERO; 3]; lights.len()];
            let mut power = vec![DVec3::ZERO; lights.len()];
            for (k, p) in m.cell_powers().into_iter().enumerate() {
                let c = cells.center(k % cells.columns, k / cells.columns).as_dvec3();
                let l = *alive
                    .iter()
                    .max_by(|&&a, &&b| made[a].0.as_dvec3().dot(c).total_cmp(&made[b].0.as_dvec3().dot(c)).then(b.cmp(&a)))
                    .unwrap();
                power[l] += p;
                for ch in 0..3 {
                    want[l][ch] += p[ch] * c;
                }
            }
            for &l in &alive {
                let d = made[l].0.as_dvec3();
                let got = made[l].1[(t - lights[l].lifetime.start) as usize];
                for ch in 0..3 {
                    let w = want[l][ch].dot(d).clamp(0.0, power[l][ch]);
                    assert!(
                        (got[ch] - w).abs() <= 1e-9 * power[l][ch].max(1e-12),
                        "light {l}, frame {t}, channel {ch}: {} vs {w}",
                        got[ch]
                    );
                }
            }
        }
    }

    #[test]
    fn each_colour_is_projected_on_its_own() {
        // Red straight along the light, blue of the same luminance far to its side: each
        // channel keeps its own projection (a luminance ratio would tint the light).
        let (w, h) = (64, 32);
        let mut texels = vec![Vec3::ZERO; w * h];
        let red = Vec3::new(1.0, 0.0, 0.0);
        let blue = Vec3::new(0.0, 0.0, 0.2126 / 0.0722);
        texels[16] = red; // top row, near the zenith
        texels[9 * w + 40] = blue;
        let m = EnvMap::new(w, h, texels);
        let made = moments_of(&[&m], &[path(0, 0, Vec3::Y)]);
        let (d, track) = &made[0];
        let cells = m.cells();
        let at = |i: usize, j: usize| cells.center(i, j).as_dvec3();
        let cell = m.cell_powers();
        let (r, b) = (cell[16].x * at(16, 0).dot(d.as_dvec3()), cell[9 * w + 40].z * at(40, 9).dot(d.as_dvec3()));
        assert!((track[0].x - r).abs() < 1e-9 * r && (track[0].z - b).abs() < 1e-9 * b, "{:?} vs ({r}, {b})", track[0]);
    }
}
