//! Importance sampling of lat-long maps (docs/design.md §2): goodness of fit against the
//! sampler's own pdf, normalisation, extreme dynamic range, black frames, pdf consistency.

use crate::common::{chi2, chi2_p_value};
use dibl_ecs::envmap::{texel_solid_angle, uv_to_dir, Distribution2D, EnvMap, PiecewiseConstant2D};
use dibl_ecs::systems::sampling::{draw_frame, xi_points, Draw, XiPattern};
use glam::Vec3;
use std::f64::consts::PI;

/// A non-uniform, asymmetric 16×8 map with a few zero texels.
fn test_map() -> EnvMap {
    let (w, h) = (16, 8);
    let texels = (0..w * h)
        .map(|k| {
            let (i, j) = (k % w, k / w);
            if (i + 3 * j) % 11 == 0 {
                Vec3::ZERO
            } else {
                Vec3::new(1.0 + i as f32, 0.5 + (j * j) as f32, 0.2 + ((i * j) % 5) as f32)
            }
        })
        .collect();
    EnvMap::new(w, h, texels)
}

fn uv64(d: Vec3) -> (f64, f64) {
    let d = d.as_dvec3().normalize();
    let u = d.x.atan2(-d.z) / (2.0 * PI);
    (u - u.floor(), d.y.clamp(-1.0, 1.0).acos() / PI)
}

/// Counts of `n` samples over a grid twice as fine as the texels (so the within-texel
/// distribution is tested too) against the expected counts from the pdf in (u, v).
fn chi2_of_sampler(map: &EnvMap, n: u32, pattern: XiPattern) -> f64 {
    let dist = PiecewiseConstant2D::new(map);
    let (w, h) = (map.width, map.height);
    let (fw, fh) = (2 * w, 2 * h);
    let mut observed = vec![0.0; fw * fh];
    for s in xi_points(pattern, 7, 0, n).into_iter().filter_map(|xi| dist.sample(xi)) {
        // The texel is the sampler's own (its radiance sets the weight); the quarter inside
        // it comes from the direction. A direction within f32 rounding of a texel edge may
        // map across it, so the quarter is taken relative to the reported texel.
        let (u, v) = uv64(s.dir);
        let (i, j) = s.texel;
        let qu = ((u * w as f64 - i as f64).clamp(0.0, 0.999_999) * 2.0) as usize;
        let qv = ((v * h as f64 - j as f64).clamp(0.0, 0.999_999) * 2.0) as usize;
        observed[(2 * j + qv) * fw + 2 * i + qu] += 1.0;
    }
    // p(u, v) is constant inside a texel, so each quarter of a texel expects a quarter.
    let total: f64 = (0..h).map(|j| (0..w).map(|i| dist.rows[j].func[i]).sum::<f64>()).sum();
    let expected: Vec<f64> = (0..fw * fh).map(|k| n as f64 * dist.rows[(k / fw) / 2].func[(k % fw) / 2] / total / 4.0).collect();
    for (o, e) in observed.iter().zip(&expected) {
        assert!(*e > 0.0 || *o == 0.0, "a zero-pdf bin was sampled");
    }
    let (stat, dof) = chi2(&observed, &expected);
    chi2_p_value(stat, dof)
}

#[test]
fn chi_square_goodness_of_fit_for_every_xi_pattern() {
    let map = test_map();
    for pattern in [XiPattern::Independent, XiPattern::Stratified, XiPattern::Halton] {
        let p = chi2_of_sampler(&map, 200_000, pattern);
        // Stratified and Halton points fit better than chance; only reject a bad fit.
        assert!(p > 0.01, "{pattern:?}: chi-square p = {p}");
    }
}

#[test]
fn chi_square_rejects_a_wrong_pdf() {
    // The test has power: samples of one map judged against a different map's pdf fail.
    let map = test_map();
    let mut other = map.clone();
    other.texels[20] *= 3.0;
    let dist = Distribution2D::new(&map);
    let dist_other = PiecewiseConstant2D::new(&other);
    let n = 200_000;
    let mut observed = vec![0.0; map.width * map.height];
    for s in draw_frame(&map, &dist, 0, &Draw { samples: n, xi: XiPattern::Independent, same_every_frame: false }, 1) {
        observed[s.texel_index(&map)] += 1.0;
    }
    let total: f64 = dist_other.rows.iter().map(|r| r.func.iter().sum::<f64>()).sum();
    let expected: Vec<f64> =
        (0..map.width * map.height).map(|k| n as f64 * dist_other.rows[k / map.width].func[k % map.width] / total).collect();
    let (stat, dof) = chi2(&observed, &expected);
    assert!(chi2_p_value(stat, dof) < 1e-6);
}

trait TexelIndex {
    fn texel_index(&self, map: &EnvMap) -> usize;
}
impl TexelIndex for dibl_ecs::components::Sample {
    fn texel_index(&self, map: &EnvMap) -> usize {
        let uv = dibl_ecs::envmap::dir_to_uv(self.dir);
        let (i, j) = dibl_ecs::envmap::texel_of(uv, map.width, map.height);
        j * map.width + i
    }
}

#[test]
fn solid_angle_pdf_integrates_to_one() {
    let map = test_map();
    let dist = Distribution2D::new(&map);
    // Midpoint rule on a grid 8× finer than the texels in each axis.
    let (gw, gh) = (8 * map.width, 8 * map.height);
    let mut integral = 0.0;
    for j in 0..gh {
        let omega = texel_solid_angle(j, gw, gh);
        for i in 0..gw {
            let d = uv_to_dir((i as f64 + 0.5) / gw as f64, (j as f64 + 0.5) / gh as f64);
            integral += dist.pdf(d) * omega;
        }
    }
    // p(u,v) ∝ sinθ at texel centres while dω ∝ sinθ exactly: the midpoint rule is within
    // the within-texel variation of sinθ of 1.
    assert!((integral - 1.0).abs() < 2e-3, "∫p dω = {integral}");
}

#[test]
fn pdf_of_sample_equals_pdf_function() {
    let map = test_map();
    let dist = Distribution2D::new(&map);
    for xi in xi_points(XiPattern::Independent, 3, 0, 5000) {
        let s = dist.sample(xi).unwrap();
        let p = dist.pdf(s.dir);
        assert!(((s.pdf - p) / p).abs() < 1e-4, "sample pdf {} vs pdf(dir) {p}", s.pdf);
        assert!(s.pdf > 0.0 && s.pdf.is_finite());
    }
}

#[test]
fn dim_texels_keep_their_rate_beside_a_1e9_texel() {
    // One texel 10⁹ × the rest. The ξ-measure of every dim texel must equal its probability
    // (f64 CDFs keep it); sampling the dim part of the marginal hits dim texels at their rate.
    let (w, h) = (8, 4);
    let mut map = EnvMap::constant(w, h, Vec3::ONE);
    map.texels[1 * w + 5] = Vec3::splat(1e9);
    let dist = PiecewiseConstant2D::new(&map);
    let total: f64 = dist.rows.iter().map(|r| r.func.iter().sum::<f64>()).sum();
    for j in 0..h {
        for i in 0..w {
            let measure = (dist.marginal.cdf[j + 1] - dist.marginal.cdf[j]) * (dist.rows[j].cdf[i + 1] - dist.rows[j].cdf[i]);
            let prob = dist.rows[j].func[i] / total;
            // f64 CDF differences near 1 resolve ~1e-16 absolute: ~1e-7 relative for a 1e-9 texel.
            assert!(((measure - prob) / prob).abs() < 1e-6, "texel ({i},{j}): measure {measure} vs prob {prob}");
        }
    }
    // Rows 2 and 3 hold only dim texels: ξ drawn inside their marginal interval.
    let (lo, hi) = (dist.marginal.cdf[2], dist.marginal.cdf[4]);
    assert!(hi > lo, "the dim rows kept a non-empty CDF interval");
    let n = 40_000;
    let mut counts = vec![0.0; 2 * w];
    for xi in xi_points(XiPattern::Independent, 11, 0, n) {
        let s = dist.sample((xi.0, lo + (hi - lo) * xi.1)).unwrap();
        assert!(s.texel.1 >= 2, "left the dim rows");
        counts[(s.texel.1 - 2) * w + s.texel.0] += 1.0;
    }
    let row_w: Vec<f64> = (2..4).map(|j| dist.rows[j].integral).collect();
    let expected: Vec<f64> = (0..2 * w).map(|k| n as f64 * row_w[k / w] / (row_w[0] + row_w[1]) / w as f64).collect();
    let (stat, dof) = chi2(&counts, &expected);
    assert!(chi2_p_value(stat, dof) > 0.01);
}

#[test]
fn black_frame_gives_no_samples_and_no_nan() {
    let map = EnvMap::constant(16, 8, Vec3::ZERO);
    let dist = Distribution2D::new(&map);
    assert!(draw_frame(&map, &dist, 0, &Draw { samples: 64, xi: XiPattern::Independent, same_every_frame: false }, 1).is_empty());
    assert_eq!(dist.pdf(Vec3::X), 0.0);
}

#[test]
fn weights_estimate_the_environment_integral() {
    // E[Σ c] = ∫ L dω: with a constant map of radiance 1 the sum is 4π for any N (the
    // pdf is proportional to L up to the sinθ-within-texel factor).
    let map = EnvMap::constant(32, 16, Vec3::ONE);
    let dist = Distribution2D::new(&map);
    let samples = draw_frame(&map, &dist, 0, &Draw { samples: 100_000, xi: XiPattern::Stratified, same_every_frame: false }, 5);
    let sum: f64 = samples.iter().map(|s| s.weight.x as f64).sum();
    assert!((sum - 4.0 * PI).abs() / (4.0 * PI) < 2e-3, "Σc = {sum}");
}

#[test]
fn common_random_numbers_repeat_xi_across_frames() {
    let map = test_map();
    let dist = Distribution2D::new(&map);
    let a = draw_frame(&map, &dist, 0, &Draw { samples: 32, xi: XiPattern::Independent, same_every_frame: true }, 9);
    let b = draw_frame(&map, &dist, 5, &Draw { samples: 32, xi: XiPattern::Independent, same_every_frame: true }, 9);
    assert!(a.iter().zip(&b).all(|(x, y)| x.dir == y.dir), "same map, same ξ → same directions");
    let c = draw_frame(&map, &dist, 5, &Draw { samples: 32, xi: XiPattern::Independent, same_every_frame: false }, 9);
    assert!(a.iter().zip(&c).any(|(x, y)| x.dir != y.dir));
}
