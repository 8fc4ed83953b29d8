//! Shared test helpers: scenes from text, worlds run through chosen systems, chi-square.

use dibl_ecs::resources::Resources;
use dibl_ecs::scene::{Assets, Scene};
use dibl_ecs::schedule::System;
use hecs::World;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A fresh empty folder under the system temp dir, unique per test name.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dibl-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Parse scene text whose relative paths resolve against `dir`.
pub fn scene_in(text: &str, dir: &Path) -> Scene {
    Scene::parse(text, &dir.join("test.ron"), Assets::Dir(dir.to_path_buf())).unwrap_or_else(|e| panic!("{e}"))
}

/// A world and resources for `scene`, writing into `out`.
pub fn world_for(scene: Scene, out: &Path) -> (World, Resources) {
    (World::new(), Resources::new(Arc::new(scene), out.to_path_buf()))
}

/// Run systems in order.
pub fn run(world: &mut World, res: &mut Resources, systems: &mut [&mut dyn System]) {
    for s in systems.iter_mut() {
        s.run(world, res).unwrap_or_else(|e| panic!("{}: {e}", s.name()));
    }
}

/// Upper tail `P(X² ≥ x)` of the chi-square distribution with `dof` degrees of freedom,
/// `Q(dof/2, x/2)` by the series or continued fraction of the incomplete gamma function.
pub fn chi2_p_value(x: f64, dof: f64) -> f64 {
    let (a, x) = (dof / 2.0, x / 2.0);
    if x <= 0.0 {
        return 1.0;
    }
    let ln_gamma_a = ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut term, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        1.0 - sum * (-x + a * x.ln() - ln_gamma_a).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        (-x + a * x.ln() - ln_gamma_a).exp() * h
    }
}

/// Lanczos approximation of ln Γ(x), x > 0.
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 6] =
        [76.18009172947146, -86.50532032941677, 24.01409824083091, -1.231739572450155, 0.1208650973866179e-2, -0.5395239384953e-5];
    let mut y = x;
    let tmp = x + 5.5 - (x + 0.5) * (x + 5.5).ln();
    let mut ser = 1.000000000190015;
    for g in G {
        y += 1.0;
        ser += g / y;
    }
    -tmp + (2.5066282746310005 * ser / x).ln()
}

/// Pearson's chi-square of observed counts against expected counts; bins with expected
/// count below 5 are pooled into one. Returns `(statistic, degrees of freedom)`.
pub fn chi2(observed: &[f64], expected: &[f64]) -> (f64, f64) {
    let (mut stat, mut bins) = (0.0, 0usize);
    let (mut pool_o, mut pool_e) = (0.0, 0.0);
    for (&o, &e) in observed.iter().zip(expected) {
        if e < 5.0 {
            pool_o += o;
            pool_e += e;
        } else {
            stat += (o - e) * (o - e) / e;
            bins += 1;
        }
    }
    if pool_e > 0.0 {
        stat += (pool_o - pool_e) * (pool_o - pool_e) / pool_e.max(1e-300);
        bins += 1;
    }
    (stat, (bins.max(2) - 1) as f64)
}

#[test]
fn chi2_p_value_matches_tables() {
    // Critical values: P(X² ≥ 3.841 | 1 dof) = 0.05, P(X² ≥ 18.307 | 10) = 0.05, P(≥ 23.209 | 10) = 0.01.
    assert!((chi2_p_value(3.841, 1.0) - 0.05).abs() < 1e-3);
    assert!((chi2_p_value(18.307, 10.0) - 0.05).abs() < 1e-3);
    assert!((chi2_p_value(23.209, 10.0) - 0.01).abs() < 1e-3);
    assert!((chi2_p_value(100.0, 100.0) - 0.4813).abs() < 2e-3);
}
