use crate::vehicle::blocks_of;

/// h[l][r][c] of `n` wheelsets over `lags` lags with the given non-zero
/// couplings (r, c) at lag 1.
fn h_with(n: usize, lags: usize, nonzero: &[(usize, usize)]) -> Vec<f64> {
    let mut h = vec![0.0; lags * n * n];
    for &(r, c) in nonzero {
        h[n * n + r * n + c] = -1e-9;
    }
    h
}

#[test]
fn blocks_are_the_wheelsets_that_respond_to_each_other() {
    // Two cars of four wheelsets, each coupled through its bogies and body.
    let mut pairs = Vec::new();
    for car in 0..2 {
        for r in 0..4 {
            for c in 0..4 {
                pairs.push((4 * car + r, 4 * car + c));
            }
        }
    }
    assert_eq!(blocks_of(&h_with(8, 2, &pairs), 8, 2), vec![(0, 4), (4, 4)]);
    // One sprung mass per axle: blocks of one.
    let diag: Vec<_> = (0..3).map(|j| (j, j)).collect();
    assert_eq!(
        blocks_of(&h_with(3, 2, &diag), 3, 2),
        vec![(0, 1), (1, 1), (2, 1)]
    );
    // A wheelset that responds to nothing is in no block; a coupling
    // across a gap joins everything between.
    assert_eq!(blocks_of(&h_with(4, 1, &[]), 4, 1), vec![]);
    let mut h = vec![0.0; 16];
    h[3] = 1e-9; // w[0] responds to F[3]
    assert_eq!(blocks_of(&h, 4, 1), vec![(0, 4)]);
}
