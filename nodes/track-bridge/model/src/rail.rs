//! Two-node Timoshenko beam element (w, ψ per node) with interdependent
//! interpolation: exact static stiffness (Przemieniecki 1968), the
//! consistent mass of the same shape functions (Friedman & Kosmatka 1993),
//! and the shape functions used to place a wheel inside an element.

use railcosim_scenario::Beam;

/// Section properties of a (lumped) beam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamSection {
    pub ei: f64,
    pub kga: f64,
    pub rho_a: f64,
    pub rho_i: f64,
}

impl BeamSection {
    /// `count` identical beams side by side (the two rails lumped).
    pub fn of(b: &Beam, count: f64) -> Self {
        BeamSection {
            ei: count * b.youngs_modulus_pa * b.second_moment_m4,
            kga: count * b.shear_coefficient * b.shear_modulus_pa * b.area_m2,
            rho_a: count * b.density_kg_m3 * b.area_m2,
            rho_i: count * b.density_kg_m3 * b.second_moment_m4,
        }
    }
}

/// Element of length `l`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Element {
    pub l: f64,
    /// Φ = 12EI/(κGA·l²): the shear-flexibility ratio.
    pub phi: f64,
    pub sec: BeamSection,
}

impl Element {
    pub fn new(sec: BeamSection, l: f64) -> Self {
        Element {
            l,
            phi: 12.0 * sec.ei / (sec.kga * l * l),
            sec,
        }
    }

    /// Stiffness, DOF order (w₁, ψ₁, w₂, ψ₂).
    pub fn stiffness(&self) -> [[f64; 4]; 4] {
        let (l, p) = (self.l, self.phi);
        let c = self.sec.ei / ((1.0 + p) * l.powi(3));
        let l2 = l * l;
        [
            [12.0 * c, 6.0 * l * c, -12.0 * c, 6.0 * l * c],
            [
                6.0 * l * c,
                (4.0 + p) * l2 * c,
                -6.0 * l * c,
                (2.0 - p) * l2 * c,
            ],
            [-12.0 * c, -6.0 * l * c, 12.0 * c, -6.0 * l * c],
            [
                6.0 * l * c,
                (2.0 - p) * l2 * c,
                -6.0 * l * c,
                (4.0 + p) * l2 * c,
            ],
        ]
    }

    /// Consistent mass: translational plus rotary inertia.
    pub fn mass(&self) -> [[f64; 4]; 4] {
        let (l, p) = (self.l, self.phi);
        let p2 = p * p;
        let ct = self.sec.rho_a * l / (210.0 * (1.0 + p).powi(2));
        let m11 = 70.0 * p2 + 147.0 * p + 78.0;
        let m12 = (35.0 * p2 + 77.0 * p + 44.0) * l / 4.0;
        let m13 = 35.0 * p2 + 63.0 * p + 27.0;
        let m14 = -(35.0 * p2 + 63.0 * p + 26.0) * l / 4.0;
        let m22 = (7.0 * p2 + 14.0 * p + 8.0) * l * l / 4.0;
        let m24 = -(7.0 * p2 + 14.0 * p + 6.0) * l * l / 4.0;
        let t = [
            [m11, m12, m13, m14],
            [m12, m22, -m14, m24],
            [m13, -m14, m11, -m12],
            [m14, m24, -m12, m22],
        ];
        let cr = self.sec.rho_i / (30.0 * (1.0 + p).powi(2) * l);
        let r12 = (3.0 - 15.0 * p) * l;
        let r22 = (10.0 * p2 + 5.0 * p + 4.0) * l * l;
        let r24 = (5.0 * p2 - 5.0 * p - 1.0) * l * l;
        let r = [
            [36.0, r12, -36.0, r12],
            [r12, r22, -r12, r24],
            [-36.0, -r12, 36.0, -r12],
            [r12, r24, -r12, r22],
        ];
        let mut m = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                m[i][j] = ct * t[i][j] + cr * r[i][j];
            }
        }
        m
    }

    /// Deflection shape functions at ξ = x/l ∈ [0, 1].
    pub fn shape(&self, xi: f64) -> [f64; 4] {
        let (l, p) = (self.l, self.phi);
        let d = 1.0 / (1.0 + p);
        let (x2, x3) = (xi * xi, xi * xi * xi);
        [
            d * (2.0 * x3 - 3.0 * x2 - p * xi + 1.0 + p),
            d * l * (x3 - (2.0 + p / 2.0) * x2 + (1.0 + p / 2.0) * xi),
            -d * (2.0 * x3 - 3.0 * x2 - p * xi),
            d * l * (x3 - (1.0 - p / 2.0) * x2 - (p / 2.0) * xi),
        ]
    }
}
