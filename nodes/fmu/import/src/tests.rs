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

#[test]
fn a_mapping_file_is_read_strictly() {
    use crate::mapping::Mapping;
    let m = Mapping::parse(
        "[roles]\nwheel_w = \"z[{i}]\"\n[scale]\nwheel_w = -1.0\n[set]\n\"a.b\" = 2.5\n",
        "m.toml",
    )
    .unwrap();
    assert_eq!(m.name(2, 3), "z[3]");
    assert_eq!(m.name(0, 1), "contact_force_n[1]");
    assert_eq!(m.scales[2], -1.0);
    assert_eq!(m.set.get("a.b"), Some(&2.5));
    for (text, want) in [
        ("[roles]\nwheel_w = \"z\"\n", "has no {i}"),
        ("[roles]\nwheels = \"z[{i}]\"\n", "wheels is not a role"),
        ("[scale]\nwheel_v = inf\n", "must be finite"),
        ("[other]\n", "unknown field"),
        ("[set]\n\"x\" = nan\n", "not a finite number"),
    ] {
        let e = Mapping::parse(text, "m.toml").unwrap_err();
        assert!(e.starts_with("m.toml") && e.contains(want), "{text}: {e}");
    }
    let big = "#".repeat(crate::mapping::MAX_MAPPING_BYTES + 1);
    assert!(Mapping::parse(&big, "big.toml")
        .unwrap_err()
        .contains("more than"));
}

#[test]
fn a_setting_is_a_name_and_a_finite_number() {
    assert_eq!(crate::parse_setting("a.b=1e-3"), Ok(("a.b".into(), 1e-3)));
    assert!(crate::parse_setting("a.b").is_err());
    assert!(crate::parse_setting("a.b=x").is_err());
    assert!(crate::parse_setting("a.b=inf").is_err());
}
