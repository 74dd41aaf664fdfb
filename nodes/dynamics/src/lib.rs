//! Shared numerics: Newmark time integration (linear and nonlinear) and a
//! banded symmetric positive-definite solver with a dense border.
//!
//! Every step function takes the committed state as an argument and returns
//! the new state; nothing is kept between calls, so a step can be replayed
//! from its inputs and gives the same bits.

// Numerical kernels index vectors the way the equations do.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};

mod banded;
pub mod simd;
pub use banded::{
    BandRows, BandedCholesky, BandedSpd, BorderedCholesky, BorderedSpd, ForwardColumn, SparseRows,
};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    #[error("matrix is not positive definite (pivot {index} = {pivot:e})")]
    NotPositiveDefinite { index: usize, pivot: f64 },
    #[error("effective matrix is singular")]
    Singular,
    #[error("Newton iterations did not converge in {iterations} iterations (last increment {increment:e})")]
    NotConverged { iterations: usize, increment: f64 },
    #[error("non-finite value in the solution")]
    NonFinite,
}

/// Newmark's family: γ = 1/2, β = 1/4 is the average-acceleration
/// (trapezoidal) rule, unconditionally stable and without numerical damping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Newmark {
    pub beta: f64,
    pub gamma: f64,
}

impl Default for Newmark {
    fn default() -> Self {
        Newmark {
            beta: 0.25,
            gamma: 0.5,
        }
    }
}

/// The coefficients of one step size (Bathe's a0..a7 notation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewmarkCoeffs {
    pub dt: f64,
    pub a0: f64,
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
    pub a5: f64,
    pub a6: f64,
    pub a7: f64,
}

impl Newmark {
    pub fn coeffs(&self, dt: f64) -> NewmarkCoeffs {
        let (b, g) = (self.beta, self.gamma);
        NewmarkCoeffs {
            dt,
            a0: 1.0 / (b * dt * dt),
            a1: g / (b * dt),
            a2: 1.0 / (b * dt),
            a3: 1.0 / (2.0 * b) - 1.0,
            a4: g / b - 1.0,
            a5: dt / 2.0 * (g / b - 2.0),
            a6: dt * (1.0 - g),
            a7: g * dt,
        }
    }
}

impl NewmarkCoeffs {
    /// Acceleration and velocity at n+1 implied by a displacement at n+1 (scalar form).
    #[inline]
    pub fn update(&self, u: f64, v: f64, a: f64, u_new: f64) -> (f64, f64) {
        let a_new = self.a0 * (u_new - u) - self.a2 * v - self.a3 * a;
        let v_new = v + self.a6 * a + self.a7 * a_new;
        (v_new, a_new)
    }

    /// Displacement, velocity and acceleration that the step starts its Newton
    /// iterations from (constant-acceleration predictor).
    #[inline]
    pub fn predict(&self, u: f64, v: f64, a: f64) -> f64 {
        u + self.dt * v + 0.5 * self.dt * self.dt * a
    }
}

/// Displacement, velocity, acceleration of a system.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Kinematics {
    pub u: DVector<f64>,
    pub v: DVector<f64>,
    pub a: DVector<f64>,
}

impl Kinematics {
    pub fn zeros(n: usize) -> Self {
        Kinematics {
            u: DVector::zeros(n),
            v: DVector::zeros(n),
            a: DVector::zeros(n),
        }
    }

    /// Velocity and acceleration at n+1 from the displacement at n+1.
    pub fn advanced_to(&self, c: &NewmarkCoeffs, u_new: DVector<f64>) -> Kinematics {
        // Element by element (no temporaries).
        let n = u_new.len();
        let (mut v_new, mut a_new) = (DVector::zeros(n), DVector::zeros(n));
        for i in 0..n {
            (v_new[i], a_new[i]) = c.update(self.u[i], self.v[i], self.a[i], u_new[i]);
        }
        Kinematics {
            u: u_new,
            v: v_new,
            a: a_new,
        }
    }
}

/// Linear system M ü + C u̇ + K u = f(t), stepped with a factorised effective matrix.
#[derive(Debug, Clone)]
pub struct LinearNewmark {
    pub m: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub k: DMatrix<f64>,
    coeffs: NewmarkCoeffs,
    k_eff: nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    /// The step as one linear map, u_{n+1} = [S_f S_u S_v S_a]·[f; u; v; a]
    /// with S_f = K_eff⁻¹ and S_u = K_eff⁻¹(a0 M + a1 C), S_v = K_eff⁻¹(a2 M +
    /// a4 C), S_a = K_eff⁻¹(a3 M + a5 C): a small system steps with one
    /// product and no temporaries (n × 4n, column-major).
    map: DMatrix<f64>,
}

impl LinearNewmark {
    pub fn new(
        m: DMatrix<f64>,
        c: DMatrix<f64>,
        k: DMatrix<f64>,
        scheme: Newmark,
        dt: f64,
    ) -> Result<Self, DynamicsError> {
        let coeffs = scheme.coeffs(dt);
        let k_eff = &k + &m * coeffs.a0 + &c * coeffs.a1;
        let lu = k_eff.lu();
        if !lu.is_invertible() {
            return Err(DynamicsError::Singular);
        }
        let n = m.nrows();
        let c_ = &coeffs;
        let mut rhs = DMatrix::zeros(n, 4 * n);
        rhs.columns_mut(0, n).fill_with_identity();
        rhs.columns_mut(n, n).copy_from(&(&m * c_.a0 + &c * c_.a1));
        rhs.columns_mut(2 * n, n)
            .copy_from(&(&m * c_.a2 + &c * c_.a4));
        rhs.columns_mut(3 * n, n)
            .copy_from(&(&m * c_.a3 + &c * c_.a5));
        let map = lu.solve(&rhs).ok_or(DynamicsError::Singular)?;
        Ok(LinearNewmark {
            m,
            c,
            k,
            coeffs,
            k_eff: lu,
            map,
        })
    }

    /// Consistent initial acceleration: M a₀ = f₀ − C v₀ − K u₀.
    pub fn initial_acceleration(
        &self,
        u: &DVector<f64>,
        v: &DVector<f64>,
        f: &DVector<f64>,
    ) -> DVector<f64> {
        let rhs = f - &self.c * v - &self.k * u;
        self.m
            .clone()
            .lu()
            .solve(&rhs)
            .expect("mass matrix is invertible")
    }

    /// One step from `state` under the load `f_next` at t_{n+1}.
    pub fn step(&self, state: &Kinematics, f_next: &DVector<f64>) -> Kinematics {
        let mut out = Kinematics::zeros(self.m.nrows());
        self.step_into(state, f_next.as_slice(), &mut out);
        out
    }

    /// [`LinearNewmark::step`] into `out`'s storage (its vectors resized
    /// to the system's), with the load as a slice: the same arithmetic.
    pub fn step_into(&self, state: &Kinematics, f_next: &[f64], out: &mut Kinematics) {
        let n = self.m.nrows();
        let parts = [
            f_next,
            state.u.as_slice(),
            state.v.as_slice(),
            state.a.as_slice(),
        ];
        let s = self.map.as_slice();
        for x in [&mut out.u, &mut out.v, &mut out.a] {
            if x.len() != n {
                *x = DVector::zeros(n);
            }
        }
        match n {
            10 => out
                .u
                .copy_from_slice(&map_product_dispatch(s, parts, [0.0; 10])),
            2 => out
                .u
                .copy_from_slice(&map_product_dispatch(s, parts, [0.0; 2])),
            _ => {
                out.u.fill(0.0);
                map_product_dispatch(s, parts, out.u.as_mut_slice());
            }
        }
        for i in 0..n {
            (out.v[i], out.a[i]) = self
                .coeffs
                .update(state.u[i], state.v[i], state.a[i], out.u[i]);
        }
    }

    pub fn coeffs(&self) -> &NewmarkCoeffs {
        &self.coeffs
    }

    /// (K + a0·M + a1·C)⁻¹ diagonal entry i: how far DOF i moves over one step
    /// per unit of extra force on it (m/N).
    pub fn step_flexibility(&self, i: usize) -> f64 {
        let n = self.m.nrows();
        let mut e = DVector::zeros(n);
        e[i] = 1.0;
        self.k_eff.solve(&e).expect("factorised effective matrix")[i]
    }
}

/// `map_product` compiled with AVX where the CPU has it (its column sums
/// are elementwise: the same bits, fewer instructions; simd.rs).
fn map_product_dispatch<U: AsMut<[f64]>>(s: &[f64], parts: [&[f64]; 4], u: U) -> U {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has the feature `map_product_avx` is compiled for.
        return unsafe { map_product_avx(s, parts, u) };
    }
    map_product(s, parts, u)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn map_product_avx<U: AsMut<[f64]>>(s: &[f64], parts: [&[f64]; 4], u: U) -> U {
    map_product(s, parts, u)
}

/// u += [S_f S_u S_v S_a]·[f; u; v; a] for n = u's length unknowns (`s`
/// column-major, n × 4n); inlined where n is a constant, its loops unroll.
#[inline(always)]
fn map_product<U: AsMut<[f64]>>(s: &[f64], parts: [&[f64]; 4], mut u: U) -> U {
    let out = u.as_mut();
    let n = out.len();
    for (p, x) in parts.iter().enumerate() {
        for (j, &xj) in x[..n].iter().enumerate() {
            let col = &s[(p * n + j) * n..(p * n + j + 1) * n];
            for (ui, sij) in out.iter_mut().zip(col) {
                *ui += sij * xj;
            }
        }
    }
    u
}

/// Internal forces of a nonlinear system at a trial state, with their tangents.
pub struct Internal<Mem> {
    pub force: DVector<f64>,
    /// ∂force/∂u
    pub stiffness: DMatrix<f64>,
    /// ∂force/∂u̇
    pub damping: DMatrix<f64>,
    /// History variables at the trial state (committed only if the step is).
    pub memory: Mem,
}

/// A system M ü + g(u, u̇; history) = f(t).
pub trait NonlinearSystem {
    /// History variables (friction reversal points, Maxwell forces, …).
    type Memory: Clone;
    fn mass(&self) -> &DMatrix<f64>;
    /// Internal force at the trial (u, u̇) reached from `committed` over one step `dt`.
    fn internal(
        &self,
        u: &DVector<f64>,
        v: &DVector<f64>,
        committed: &Self::Memory,
        dt: f64,
    ) -> Internal<Self::Memory>;
}

/// Newton settings: converged when ‖Δu‖∞ ≤ tolerance · max(scale, ‖u‖∞).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonSettings {
    pub max_iterations: usize,
    pub tolerance: f64,
    /// Displacement scale (m) below which the tolerance is absolute.
    pub scale: f64,
}

impl Default for NewtonSettings {
    fn default() -> Self {
        NewtonSettings {
            max_iterations: 50,
            tolerance: 1e-10,
            scale: 1e-3,
        }
    }
}

/// One Newmark step of a nonlinear system with full Newton iterations.
/// Returns the new kinematics, the new history and the iteration count.
pub fn step_nonlinear<S: NonlinearSystem>(
    system: &S,
    scheme: Newmark,
    dt: f64,
    state: &Kinematics,
    memory: &S::Memory,
    f_next: &DVector<f64>,
    settings: NewtonSettings,
) -> Result<(Kinematics, S::Memory, usize), DynamicsError> {
    let c = scheme.coeffs(dt);
    let mut u = &state.u + &state.v * dt + &state.a * (0.5 * dt * dt);
    for it in 1..=settings.max_iterations {
        let trial = state.advanced_to(&c, u.clone());
        let int = system.internal(&trial.u, &trial.v, memory, dt);
        let residual = f_next - system.mass() * &trial.a - &int.force;
        let jac = system.mass() * c.a0 + &int.damping * c.a1 + &int.stiffness;
        let du = jac.lu().solve(&residual).ok_or(DynamicsError::Singular)?;
        u += &du;
        let inc = du.amax();
        if !inc.is_finite() {
            return Err(DynamicsError::NonFinite);
        }
        if inc <= settings.tolerance * settings.scale.max(u.amax()) {
            let done = state.advanced_to(&c, u);
            let int = system.internal(&done.u, &done.v, memory, dt);
            return Ok((done, int.memory, it));
        }
        if it == settings.max_iterations {
            return Err(DynamicsError::NotConverged {
                iterations: it,
                increment: inc,
            });
        }
    }
    unreachable!("max_iterations >= 1")
}

#[cfg(test)]
mod tests;
