//! Per-frame error against the reference: RMSE, relative MSE and brightness ratio.

/// `ε` of the relative MSE, in squared intensity units (both intensities are exposed so
/// that 1 is white: ε = 10⁻² keeps pixels darker than ~0.1 from dominating).
pub const REL_MSE_EPSILON: f64 = 1e-2;

/// `√((1/N) Σ (x − r)²)`; 0 for empty images. Sums in f64, in pixel order.
pub fn rmse(x: &[f32], r: &[f32]) -> f64 {
    assert_eq!(x.len(), r.len(), "rmse: images differ in size");
    if x.is_empty() {
        return 0.0;
    }
    let s: f64 = x.iter().zip(r).map(|(&a, &b)| (a as f64 - b as f64).powi(2)).sum();
    (s / x.len() as f64).sqrt()
}

/// `(1/N) Σ (x − r)² / (r² + ε)`; 0 for empty images.
pub fn rel_mse(x: &[f32], r: &[f32], eps: f64) -> f64 {
    assert_eq!(x.len(), r.len(), "rel_mse: images differ in size");
    if x.is_empty() {
        return 0.0;
    }
    let s: f64 = x.iter().zip(r).map(|(&a, &b)| (a as f64 - b as f64).powi(2) / ((b as f64).powi(2) + eps)).sum();
    s / x.len() as f64
}

/// `Σ_{i∈S} x_i / Σ_{i∈S} r_i` over the pixels where `mask` is true (all pixels when
/// `mask` is `None` or selects none). NaN when the reference sums to 0 there.
pub fn brightness(x: &[f32], r: &[f32], mask: Option<&[bool]>) -> f64 {
    assert_eq!(x.len(), r.len(), "brightness: images differ in size");
    let any = mask.is_some_and(|m| m.iter().any(|&b| b));
    let (mut sx, mut sr) = (0.0f64, 0.0f64);
    for (k, (&a, &b)) in x.iter().zip(r).enumerate() {
        if !any || mask.is_some_and(|m| m[k]) {
            sx += a as f64;
            sr += b as f64;
        }
    }
    if sr > 0.0 {
        sx / sr
    } else {
        f64::NAN
    }
}
