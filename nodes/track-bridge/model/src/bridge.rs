//! The bridge as a Timoshenko beam in modal coordinates (seed eqs. 16-17,
//! 26 and its Appendix; docs/MODEL.md §4).
//!
//! Simply supported: sine modes with the exact Timoshenko frequencies.
//! Elastically supported: the two rigid-body modes and the exact flexural
//! modes of the free-free Timoshenko beam (frequency determinant), with the
//! support springs entering as point forces; the resulting modal stiffness
//! is diagonalised once, so that every mode of the supported bridge gets the
//! scenario's damping ratio.

use nalgebra::{DMatrix, Matrix4, Vector4};
use railcosim_scenario::{Beam, Bridge, BridgeSupport};
use std::f64::consts::PI;

/// Reference support stiffness of γ_sup = K_ref/K_E-S (seed eqs. 31-32), as
/// the seed prints it: 294.71 MN/m. (E·I·π³/L³ of its Table 1 gives 282.4
/// MN/m, 4.2% less; γ_sup is defined by the printed number, docs/model.md.)
pub const SEED_REFERENCE_SUPPORT_STIFFNESS_N_PER_M: f64 = 294.71e6;

/// E·I·π³/L³ of the scenario's bridge (N/m).
pub fn euler_reference_stiffness(b: &Bridge) -> f64 {
    b.section.youngs_modulus_pa * b.section.second_moment_m4 * PI.powi(3) / b.length_m.powi(3)
}

/// K_E-S of the scenario (N/m): K_ref / γ_sup.
pub fn support_stiffness(b: &Bridge) -> f64 {
    SEED_REFERENCE_SUPPORT_STIFFNESS_N_PER_M / b.support_ratio
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Section {
    ei: f64,
    kga: f64,
    rho_a: f64,
    rho_i: f64,
}

impl Section {
    fn of(b: &Beam) -> Self {
        Section {
            ei: b.youngs_modulus_pa * b.second_moment_m4,
            kga: b.shear_coefficient * b.shear_modulus_pa * b.area_m2,
            rho_a: b.density_kg_m3 * b.area_m2,
            rho_i: b.density_kg_m3 * b.second_moment_m4,
        }
    }
}

/// The lower (flexural) root ω of the simply supported Timoshenko beam for
/// wavenumber α = nπ/L:
/// (ρI·ρA/κGA) ω⁴ − (ρA + ρIα² + ρA·EIα²/κGA) ω² + EIα⁴ = 0.
pub fn timoshenko_ss_omega(beam: &Beam, length_m: f64, n: usize) -> f64 {
    let s = Section::of(beam);
    let al = n as f64 * PI / length_m;
    let a = s.rho_i * s.rho_a / s.kga;
    let b = s.rho_a + s.rho_i * al * al + s.rho_a * s.ei * al * al / s.kga;
    let c = s.ei * al.powi(4);
    // Smaller root of a·x² − b·x + c = 0, in the cancellation-free form.
    let x = 2.0 * c / (b + (b * b - 4.0 * a * c).sqrt());
    x.sqrt()
}

/// Euler-Bernoulli simply supported frequency (rad/s).
pub fn euler_ss_omega(beam: &Beam, length_m: f64, n: usize) -> f64 {
    let s = Section::of(beam);
    (n as f64 * PI / length_m).powi(2) * (s.ei / s.rho_a).sqrt()
}

/// One mode: shape functions of deflection W(x) and rotation Ψ(x), mass-normalised.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// W = w·sin(nπx/L), Ψ = p·cos(nπx/L)
    Sine { n: usize, w: f64, p: f64 },
    /// Free-free Timoshenko combination (see [`free_free_basis`]).
    FreeFree {
        omega: f64,
        coeffs: [f64; 4],
        scale: f64,
    },
    /// W = c, Ψ = 0
    Translation { c: f64 },
    /// W = c·(x − L/2), Ψ = c
    Rotation { c: f64 },
}

/// Bridge modes in the coordinates the track-bridge system uses.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeModes {
    pub length_m: f64,
    /// Natural frequencies (rad/s) of the supported bridge, ascending.
    pub omega: Vec<f64>,
    /// Modal damping ratios.
    pub zeta: Vec<f64>,
    /// Supported-bridge mode j = Σ_i basis_to_mode[(i, j)] · basis_i.
    basis: Vec<Shape>,
    basis_to_mode: DMatrix<f64>,
    section: Beam,
    pub descriptions: Vec<String>,
}

impl BridgeModes {
    pub fn count(&self) -> usize {
        self.omega.len()
    }

    fn basis_deflection(&self, shape: &Shape, x: f64) -> f64 {
        let l = self.length_m;
        match *shape {
            Shape::Sine { n, w, .. } => w * (n as f64 * PI * x / l).sin(),
            Shape::FreeFree {
                omega,
                coeffs,
                scale,
            } => {
                let (wv, _) = free_free_basis(&Section::of(&self.section), omega, x);
                scale * (0..4).map(|i| coeffs[i] * wv[i]).sum::<f64>()
            }
            Shape::Translation { c } => c,
            Shape::Rotation { c } => c * (x - l / 2.0),
        }
    }

    /// Deflection of every mode at x (m per unit modal coordinate). Zero off the bridge.
    pub fn deflections(&self, x: f64) -> Vec<f64> {
        let m = self.count();
        if !(0.0..=self.length_m).contains(&x) {
            return vec![0.0; m];
        }
        let b: Vec<f64> = self
            .basis
            .iter()
            .map(|s| self.basis_deflection(s, x))
            .collect();
        (0..m)
            .map(|j| {
                (0..b.len())
                    .map(|i| self.basis_to_mode[(i, j)] * b[i])
                    .sum()
            })
            .collect()
    }

    /// The bridge of a scenario; None for a rigid bridge.
    pub fn new(b: &Bridge) -> Option<BridgeModes> {
        if b.rigid {
            return None;
        }
        let s = Section::of(&b.section);
        let l = b.length_m;
        match b.support {
            BridgeSupport::SimplySupported => {
                let mut basis = Vec::new();
                let mut omega = Vec::new();
                let mut descriptions = Vec::new();
                for n in 1..=b.modes {
                    let w = timoshenko_ss_omega(&b.section, l, n);
                    let al = n as f64 * PI / l;
                    // Ψ/W from the rotation equation: (−EIα² − κGA + ρIω²)Ψ + κGAαW = 0.
                    let ratio = s.kga * al / (s.ei * al * al + s.kga - s.rho_i * w * w);
                    let mass = 0.5 * l * (s.rho_a + s.rho_i * ratio * ratio);
                    let wn = 1.0 / mass.sqrt();
                    basis.push(Shape::Sine {
                        n,
                        w: wn,
                        p: wn * ratio,
                    });
                    omega.push(w);
                    descriptions.push(format!("bending mode {n} (simply supported, Timoshenko)"));
                }
                let m = omega.len();
                Some(BridgeModes {
                    length_m: l,
                    zeta: vec![b.damping_ratio; m],
                    omega,
                    basis,
                    basis_to_mode: DMatrix::identity(m, m),
                    section: b.section.clone(),
                    descriptions,
                })
            }
            BridgeSupport::Elastic => {
                let k_sup = support_stiffness(b);
                let mut basis = vec![
                    Shape::Translation {
                        c: 1.0 / (s.rho_a * l).sqrt(),
                    },
                    Shape::Rotation {
                        c: 1.0 / (s.rho_a * l.powi(3) / 12.0 + s.rho_i * l).sqrt(),
                    },
                ];
                let mut omega2 = vec![0.0, 0.0];
                for (w, coeffs) in free_free_modes(&b.section, l, b.modes) {
                    let scale = 1.0 / free_free_mass(&s, w, &coeffs, l).sqrt();
                    basis.push(Shape::FreeFree {
                        omega: w,
                        coeffs,
                        scale,
                    });
                    omega2.push(w * w);
                }
                let nb = basis.len();
                let mut tmp = BridgeModes {
                    length_m: l,
                    omega: vec![],
                    zeta: vec![],
                    basis: basis.clone(),
                    basis_to_mode: DMatrix::identity(nb, nb),
                    section: b.section.clone(),
                    descriptions: vec![],
                };
                // Modal stiffness of the free-free basis plus the two springs.
                let p0: Vec<f64> = basis
                    .iter()
                    .map(|sh| tmp.basis_deflection(sh, 0.0))
                    .collect();
                let pl: Vec<f64> = basis.iter().map(|sh| tmp.basis_deflection(sh, l)).collect();
                let kmat = DMatrix::from_fn(nb, nb, |i, j| {
                    (if i == j { omega2[i] } else { 0.0 }) + k_sup * (p0[i] * p0[j] + pl[i] * pl[j])
                });
                let eig = kmat.symmetric_eigen();
                let mut order: Vec<usize> = (0..nb).collect();
                order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
                let mut t = DMatrix::zeros(nb, nb);
                let mut omega = Vec::new();
                let mut descriptions = Vec::new();
                for (jj, &j) in order.iter().enumerate() {
                    let mut col = eig.eigenvectors.column(j).into_owned();
                    // Deterministic sign: largest component positive.
                    let imax = col.iamax();
                    if col[imax] < 0.0 {
                        col = -col;
                    }
                    t.set_column(jj, &col);
                    omega.push(eig.eigenvalues[j].max(0.0).sqrt());
                    let dominant = match imax {
                        0 => "mostly rigid translation on the supports".to_string(),
                        1 => "mostly rigid rotation on the supports".to_string(),
                        k => format!("mostly free-free bending mode {}", k - 1),
                    };
                    descriptions.push(format!(
                        "elastically supported mode {} ({dominant})",
                        jj + 1
                    ));
                }
                tmp.basis_to_mode = t;
                tmp.zeta = vec![b.damping_ratio; nb];
                tmp.omega = omega;
                tmp.descriptions = descriptions;
                Some(tmp)
            }
        }
    }
}

/// Deflection and rotation of the four basis functions of the free Timoshenko
/// beam at ω (see the module notes): returns ([W_i(x)], [Ψ_i(x)]) for
/// cosh/sinh (or cos/sin) of root 1 and cos/sin of root 2, and in
/// [`free_free_matrix`] their shear and moment.
fn roots(s: &Section, omega: f64) -> [(f64, bool, f64); 2] {
    // κGA·EI μ² + ω²(κGA·ρI + ρA·EI) μ + ρAω²(ρIω² − κGA) = 0,  μ = λ².
    let a = s.kga * s.ei;
    let b = omega * omega * (s.kga * s.rho_i + s.rho_a * s.ei);
    let c = s.rho_a * omega * omega * (s.rho_i * omega * omega - s.kga);
    let disc = (b * b - 4.0 * a * c).sqrt();
    let mu1 = (-b + disc) / (2.0 * a);
    let mu2 = (-b - disc) / (2.0 * a);
    [mu1, mu2].map(|mu| {
        let hyperbolic = mu > 0.0;
        let sq = mu.abs().sqrt();
        let r = (s.kga * mu + s.rho_a * omega * omega) / (s.kga * sq);
        (sq, hyperbolic, r)
    })
}

/// (W, Ψ) of the four basis functions at x.
fn free_free_basis(s: &Section, omega: f64, x: f64) -> ([f64; 4], [f64; 4]) {
    let mut w = [0.0; 4];
    let mut p = [0.0; 4];
    for (k, (sq, hyp, r)) in roots(s, omega).into_iter().enumerate() {
        let z = sq * x;
        if hyp {
            w[2 * k] = z.cosh();
            p[2 * k] = r * z.sinh();
            w[2 * k + 1] = z.sinh();
            p[2 * k + 1] = r * z.cosh();
        } else {
            w[2 * k] = z.cos();
            p[2 * k] = r * z.sin();
            w[2 * k + 1] = z.sin();
            p[2 * k + 1] = -r * z.cos();
        }
    }
    (w, p)
}

/// Free-end conditions at x = 0 and L: shear W' − Ψ = 0 and moment Ψ' = 0.
fn free_free_matrix(s: &Section, omega: f64, l: f64) -> Matrix4<f64> {
    let rt = roots(s, omega);
    let mut m = Matrix4::zeros();
    for (row0, x) in [(0usize, 0.0), (2usize, l)] {
        for (k, &(sq, hyp, r)) in rt.iter().enumerate() {
            let z = sq * x;
            // (W' − Ψ, Ψ') of the two functions of this root.
            let (a, b) = if hyp {
                (
                    ((sq - r) * z.sinh(), r * sq * z.cosh()),
                    ((sq - r) * z.cosh(), r * sq * z.sinh()),
                )
            } else {
                (
                    (-(sq + r) * z.sin(), r * sq * z.cos()),
                    ((sq + r) * z.cos(), r * sq * z.sin()),
                )
            };
            m[(row0, 2 * k)] = a.0;
            m[(row0 + 1, 2 * k)] = a.1;
            m[(row0, 2 * k + 1)] = b.0;
            m[(row0 + 1, 2 * k + 1)] = b.1;
        }
    }
    m
}

/// Normalised determinant: each column scaled to unit length, so that the
/// cosh growth does not swamp the sign changes.
fn free_free_det(s: &Section, omega: f64, l: f64) -> f64 {
    let mut m = free_free_matrix(s, omega, l);
    for j in 0..4 {
        let n = m.column(j).norm();
        if n > 0.0 {
            m.column_mut(j).scale_mut(1.0 / n);
        }
    }
    m.determinant()
}

/// The first `count` flexural free-free modes below the shear cut-off
/// frequency sqrt(κGA/ρI): (ω, null-vector coefficients).
pub fn free_free_modes(beam: &Beam, l: f64, count: usize) -> Vec<(f64, [f64; 4])> {
    let s = Section::of(beam);
    let cutoff = (s.kga / s.rho_i).sqrt();
    let w_euler1 = euler_ss_omega(beam, l, 1);
    let step = 0.01 * w_euler1;
    let mut out = Vec::new();
    let mut w0 = 0.05 * w_euler1;
    let mut d0 = free_free_det(&s, w0, l);
    while out.len() < count && w0 + step < 0.999 * cutoff {
        let w1 = w0 + step;
        let d1 = free_free_det(&s, w1, l);
        if d0 == 0.0 || d0.signum() != d1.signum() {
            let (mut a, mut b, mut da) = (w0, w1, d0);
            for _ in 0..200 {
                let mid = 0.5 * (a + b);
                let dm = free_free_det(&s, mid, l);
                if dm.signum() == da.signum() {
                    a = mid;
                    da = dm;
                } else {
                    b = mid;
                }
                if b - a < 1e-13 * b {
                    break;
                }
            }
            let w = 0.5 * (a + b);
            let svd = free_free_matrix(&s, w, l).svd(true, true);
            let v_t = svd.v_t.expect("requested");
            let imin = svd.singular_values.imin();
            let v: Vector4<f64> = v_t.row(imin).transpose();
            out.push((w, [v[0], v[1], v[2], v[3]]));
        }
        w0 = w1;
        d0 = d1;
    }
    out
}

/// ∫(ρA W² + ρI Ψ²) dx of a free-free mode (Simpson, 2000 intervals).
fn free_free_mass(s: &Section, omega: f64, c: &[f64; 4], l: f64) -> f64 {
    let n = 2000;
    let h = l / n as f64;
    let mut sum = 0.0;
    for i in 0..=n {
        let x = i as f64 * h;
        let (w, p) = free_free_basis(s, omega, x);
        let wv: f64 = (0..4).map(|k| c[k] * w[k]).sum();
        let pv: f64 = (0..4).map(|k| c[k] * p[k]).sum();
        let wt = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        sum += wt * (s.rho_a * wv * wv + s.rho_i * pv * pv);
    }
    sum * h / 3.0
}
