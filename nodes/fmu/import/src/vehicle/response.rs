//! The affine response of an FMU, measured (docs/fmi.md "Coupling"): the
//! Markov parameters from impulses, the blocks of wheelsets that respond
//! to each other, and whether the FMU is linear.

use railcosim_coupling::{AffineResponse, ResponseBlock};

/// The force increment of the measured impulse responses (N), as our own
/// models measure theirs (railcosim-vehicle): far above rounding, small
/// against the loads.
pub(super) const IMPULSE_N: f64 = 1000.0;

/// A linear FMU's probes at two amplitudes agree to this (relative to the
/// largest displacement). Measured on our cars over the 200-step probe:
/// 1.6e-12 for the linear SKS300, 6e-13 for the sprung masses; 3.4e-4 for
/// the Berg rubber secondary and 7.7e-3 for the primary. 1e-9 sits 600×
/// above the one and 3e5× below the other.
pub(super) const LINEAR_TOLERANCE: f64 = 1e-9;

/// The parameter by which an FMU offers its equivalent linear model for
/// the response measurement (1: linear; docs/fmi.md).
pub const LINEAR_EQUIVALENT: &str = "railcosim.linear_equivalent";

/// The probe's second amplitude, in units of the first.
pub(super) const PROBE_RATIO: f64 = 20.0;

/// Steps of the linearity probe: 80 ms at dt = 0.4 ms, long enough for a
/// suspension's force to come back to the wheels it was kicked from.
pub(super) const PROBE_STEPS: u64 = 200;

/// Two probes at amplitudes a and 20 a are proportional to round-off: a
/// linear model ([`LINEAR_TOLERANCE`]).
pub(super) fn linear(small: &[f64], large: &[f64]) -> bool {
    let scale = large.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    small
        .iter()
        .zip(large)
        .all(|(a, b)| (PROBE_RATIO * a - b).abs() <= LINEAR_TOLERANCE * scale)
}

/// The affine response of full W × W Markov parameters `h`, in the blocks
/// of wheelsets that respond to each other.
pub(super) fn response_of(h: &[f64], n: usize, lags: usize, exact: bool) -> AffineResponse {
    AffineResponse {
        exact,
        lags,
        blocks: blocks_of(h, n, lags)
            .into_iter()
            .map(|(first, w)| ResponseBlock {
                first,
                wheels: w,
                compliance_m_per_n: (0..lags)
                    .flat_map(|l| {
                        (0..w).flat_map(move |r| {
                            (0..w).map(move |c| h[l * n * n + (first + r) * n + first + c])
                        })
                    })
                    .collect(),
            })
            .collect(),
    }
}

/// Contiguous groups of wheelsets that respond to each other (a boundary
/// between j − 1 and j is crossed by no non-zero entry), without the groups
/// that do not respond at all.
pub(crate) fn blocks_of(h: &[f64], n: usize, lags: usize) -> Vec<(usize, usize)> {
    let nonzero = |r: usize, c: usize| (0..lags).any(|l| h[l * n * n + r * n + c] != 0.0);
    let mut out = Vec::new();
    let mut first = 0;
    for j in 1..=n {
        let split = j == n || !(first..j).any(|a| (j..n).any(|b| nonzero(a, b) || nonzero(b, a)));
        if split {
            if (first..j).any(|a| (first..j).any(|b| nonzero(a, b))) {
                out.push((first, j - first));
            }
            first = j;
        }
    }
    out
}
