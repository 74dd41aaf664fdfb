use super::*;

fn base() -> toml::Table {
    toml::from_str(
        "[run]\nspeed_kmh = 300.0\n[track]\nirregularity = \"5\"\n[train.car]\nsecondary_damping_ns_per_m = 9.02e4\n[bridge]\nsupport = \"simply-supported\"\nsupport_ratio = 0.0\n",
    )
    .unwrap()
}

#[test]
fn ranges_lists_and_ratios() {
    let a = parse_axis("speed_kmh=10:400:10", &base()).unwrap();
    assert_eq!(a.values.len(), 40);
    assert_eq!(a.values[2].label, "30");
    assert_eq!(a.values[2].overrides, ["run.speed_kmh=30"]);
    let b = parse_axis("track.irregularity=smooth,4,5,6", &base()).unwrap();
    assert_eq!(b.values.len(), 4);
    let d = parse_axis("beta_d=0.5,2", &base()).unwrap();
    assert_eq!(
        d.values[1].overrides,
        ["train.car.secondary_damping_ns_per_m=1.804e5"]
    );
    let g = parse_axis("gamma_sup=0,1", &base()).unwrap();
    assert_eq!(
        g.values[0].overrides[0],
        "bridge.support=\"simply-supported\""
    );
    assert_eq!(g.values[1].overrides[0], "bridge.support=\"elastic\"");
    // 0.1 steps do not accumulate rounding into the labels.
    let r = parse_axis("speed_kmh=0.1:0.3:0.1", &base()).unwrap();
    let l: Vec<_> = r.values.iter().map(|v| v.label.as_str()).collect();
    assert_eq!(l, ["0.1", "0.2", "0.3"]);
}

#[test]
fn bad_specs_are_named() {
    for (spec, needle) in [
        ("speed_kmh", "expected NAME=LIST"),
        ("speed_kmh=400:10:10", "a <= b"),
        ("nosuch.field=1,2", "no scenario field `nosuch.field`"),
        ("track.irregularity*=1,2", "cannot be scaled"),
        ("speed_kmh=", "no values"),
    ] {
        let e = parse_axis(spec, &base()).unwrap_err().to_string();
        assert!(e.contains(needle), "{spec}: {e}");
    }
}

#[test]
fn the_grid_is_the_product_and_shards_partition_it() {
    let axes = vec![
        parse_axis("speed_kmh=100,200,300", &base()).unwrap(),
        parse_axis("track.irregularity=4,5", &base()).unwrap(),
    ];
    let g = grid(&axes);
    assert_eq!(g.len(), 6);
    assert_eq!(g[3].labels, ["200", "5"]);
    assert_eq!(g[3].index, 3);
    let mut seen: Vec<usize> = Vec::new();
    for i in 1..=4 {
        seen.extend(shard(g.clone(), i, 4).iter().map(|p| p.index));
    }
    seen.sort();
    assert_eq!(seen, (0..6).collect::<Vec<_>>());
    assert_eq!(parse_shard("2/3"), Ok((2, 3)));
    assert!(
        parse_shard("0/3").is_err() && parse_shard("4/3").is_err() && parse_shard("x").is_err()
    );
}

#[test]
fn tables_resume_and_merge() {
    let a = Table::parse("a", "index,v,wall_time_s\n0,1.5,3\n2,2.5,4\n3,9").unwrap();
    assert_eq!(a.rows.len(), 2, "a cut-off row is dropped");
    let b = Table::parse("b", "index,v,wall_time_s\n1,7,1\n2,2.5,9\n").unwrap();
    let mut m = a.clone();
    m.merge(b, "b").unwrap();
    assert_eq!(m.to_csv(), "index,v,wall_time_s\n0,1.5,3\n1,7,1\n2,2.5,4\n");
    let c = Table::parse("c", "index,v,wall_time_s\n2,2.6,9\n").unwrap();
    assert!(m
        .clone()
        .merge(c, "c")
        .unwrap_err()
        .to_string()
        .contains("run 2 differs"));
    let d = Table::parse("d", "index,w,wall_time_s\n").unwrap();
    assert!(m.merge(d, "d").is_err());
}
