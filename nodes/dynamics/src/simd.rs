//! Elementwise kernels compiled for AVX where the CPU has it: four lanes a
//! vector instruction instead of the baseline SSE2's two. Each element gets
//! the same IEEE operations in the same order as the plain loop (no fused
//! multiply-add, which rounds once, and no reordered sums), so every
//! machine gives the same bits; only the instructions a step counts fall
//! (issue 30).

/// `$vis fn $name(args)` that runs `$body(args)` compiled with AVX where the
/// CPU has it.
macro_rules! with_avx {
    ($(#[$m:meta])* $vis:vis fn $name:ident / $fast:ident => $body:ident ($($arg:ident : $ty:ty),* $(,)?)) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx") {
                // SAFETY: the CPU has the feature `$fast` is compiled for.
                return unsafe { $fast($($arg),*) };
            }
            $body($($arg),*)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx")]
        fn $fast($($arg: $ty),*) {
            $body($($arg),*)
        }
    };
}

with_avx!(
    /// y_i += k · x_i (as many as the shorter has).
    pub fn axpy / axpy_avx => axpy_body(k: f64, x: &[f64], y: &mut [f64]));

#[inline(always)]
fn axpy_body(k: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += k * xi;
    }
}

with_avx!(
    /// out_i = c₀·u_i + c₁·v_i + c₂·a_i, left to right (a Newmark
    /// right-hand side's combination of the committed state).
    pub fn combine3 / combine3_avx => combine3_body(c: [f64; 3], u: &[f64], v: &[f64], a: &[f64], out: &mut [f64]));

#[inline(always)]
fn combine3_body(c: [f64; 3], u: &[f64], v: &[f64], a: &[f64], out: &mut [f64]) {
    for (((x, u), v), a) in out.iter_mut().zip(u).zip(v).zip(a) {
        *x = c[0] * u + c[1] * v + c[2] * a;
    }
}

with_avx!(
    /// The Newmark update of rows side by side: (v, a) at n+1 from (u, v,
    /// a) at n and u₁ at n+1 by [`crate::NewmarkCoeffs::update`]'s
    /// arithmetic, and u ← u₁.
    pub fn newmark_update / newmark_update_avx => newmark_update_body(c: &crate::NewmarkCoeffs, u: &mut [f64], v: &mut [f64], a: &mut [f64], u1: &[f64]));

#[inline(always)]
fn newmark_update_body(
    c: &crate::NewmarkCoeffs,
    u: &mut [f64],
    v: &mut [f64],
    a: &mut [f64],
    u1: &[f64],
) {
    for (((u, v), a), u1) in u.iter_mut().zip(v).zip(a).zip(u1) {
        (*v, *a) = c.update(*u, *v, *a, *u1);
        *u = *u1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dispatched kernels give the plain loops' bits (on a machine with
    /// AVX the vector code runs; the loop below is the scalar reference).
    #[test]
    fn the_avx_kernels_give_the_plain_loops_bits() {
        let n = 1003;
        let x: Vec<f64> = (0..n).map(|i| (0.37 * i as f64).sin() * 1e-3).collect();
        let z: Vec<f64> = (0..n).map(|i| (0.11 * i as f64).cos()).collect();
        let w: Vec<f64> = (0..n).map(|i| 1.0 / (1.0 + i as f64)).collect();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();

        let (mut y, mut r) = (z.clone(), z.clone());
        axpy(0.2917, &x, &mut y);
        for (ri, xi) in r.iter_mut().zip(&x) {
            *ri += 0.2917 * xi;
        }
        assert_eq!(bits(&y), bits(&r));

        let c = [2.5e7, 1.0e4, 0.25];
        let (mut out, mut reference) = (vec![0.0; n], vec![0.0; n]);
        combine3(c, &x, &z, &w, &mut out);
        for i in 0..n {
            reference[i] = c[0] * x[i] + c[1] * z[i] + c[2] * w[i];
        }
        assert_eq!(bits(&out), bits(&reference));

        let k = crate::Newmark {
            beta: 0.25,
            gamma: 0.5,
        }
        .coeffs(4e-4);
        let (mut u, mut v, mut a) = (x.clone(), z.clone(), w.clone());
        let u1: Vec<f64> = x.iter().map(|x| x * 1.01 + 1e-6).collect();
        newmark_update(&k, &mut u, &mut v, &mut a, &u1);
        for i in 0..n {
            let (vi, ai) = k.update(x[i], z[i], w[i], u1[i]);
            assert_eq!(
                (v[i].to_bits(), a[i].to_bits()),
                (vi.to_bits(), ai.to_bits())
            );
            assert_eq!(u[i].to_bits(), u1[i].to_bits());
        }
    }
}
