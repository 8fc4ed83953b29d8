//! Temporal inconsistency E(t) (Wan et al. 2011; paper Eq. 9).

/// `E(t) = (1/N) Σ_i (|x_i(t) − r_i(t)| + 1) · |(x_i(t) − x_i(t+1)) − (r_i(t) − r_i(t+1))|`
/// from the intensities of frames `t` and `t+1` of a render (`x0`, `x1`) and of the
/// reference (`r0`, `r1`); 0 for empty images. Sums in f64, in pixel order.
pub fn inconsistency(x0: &[f32], x1: &[f32], r0: &[f32], r1: &[f32]) -> f64 {
    let n = x0.len();
    assert!(x1.len() == n && r0.len() == n && r1.len() == n, "inconsistency: images differ in size");
    if n == 0 {
        return 0.0;
    }
    let mut s = 0.0f64;
    for i in 0..n {
        let (a0, a1, b0, b1) = (x0[i] as f64, x1[i] as f64, r0[i] as f64, r1[i] as f64);
        let w = (a0 - b0).abs() + 1.0;
        s += w * ((a0 - a1) - (b0 - b1)).abs();
    }
    s / n as f64
}

/// `E(t)` for `t = 0 … F−2` of a sequence of `F` intensity frames against its reference.
pub fn inconsistency_series(x: &[Vec<f32>], r: &[Vec<f32>]) -> Vec<f64> {
    assert_eq!(x.len(), r.len(), "inconsistency_series: sequences differ in length");
    (0..x.len().saturating_sub(1)).map(|t| inconsistency(&x[t], &x[t + 1], &r[t], &r[t + 1])).collect()
}
