//! Training map distributions: the old syntax keeps its specs, draws stay in their ranges
//! and are pure functions of (seed, episode), the printed form round-trips, bad input is
//! named, and validation maps span the distribution.

use super::*;
use crate::map::{GenSpec, MapSpec};

#[track_caller]
fn dist(text: &str) -> MapDistribution {
    MapDistribution::parse(text).unwrap_or_else(|e| panic!("{text}: {e}"))
}

#[track_caller]
fn gen_spec(spec: &str) -> GenSpec {
    match MapSpec::parse(spec) {
        Ok(MapSpec::Generated(g)) => g,
        other => panic!("{spec}: {other:?}"),
    }
}

/// The training spec formula before sizes, resolutions and realism could be drawn (the
/// reference the old syntax must keep matching).
fn original_spec_for(d: &MapDistribution, seed: u64, episode: u32) -> (String, u64) {
    let h = derive_seed(seed, Stream::TrainMaps, u64::from(episode));
    let family = &d.families[(h % d.families.len() as u64) as usize];
    let map_seed = d.seed_lo + splitmix64(h) % (d.seed_hi - d.seed_lo + 1);
    let mut spec = format!("gen:{family}:seed={map_seed}");
    if let Some((w, h)) = d.size {
        spec.push_str(&format!(":size={w}x{h}"));
    }
    (spec, map_seed)
}

#[test]
fn the_default_distribution_gives_the_specs_it_always_gave() {
    let d = dist("office,house:1-100000");
    let first: Vec<String> = (0..6).map(|e| d.spec_for(1, e).0).collect();
    // Computed independently (a Python SplitMix64) from the formula of the recorded runs.
    expect_test::expect![[r#"
        gen:house:seed=71453
        gen:house:seed=93648
        gen:house:seed=84704
        gen:office:seed=25300
        gen:office:seed=61567
        gen:office:seed=67313"#]]
    .assert_eq(&first.join("\n"));
    for text in [
        "office,house:1-100000",
        "office:1-50:size=100x100",
        "house,hospital:7-7",
    ] {
        let d = dist(text);
        for seed in [1, 2, 99] {
            for episode in (0..2000).step_by(7) {
                assert_eq!(
                    d.spec_for(seed, episode),
                    original_spec_for(&d, seed, episode),
                    "{text}"
                );
            }
        }
    }
}

#[test]
fn drawn_specs_are_pure_and_stay_in_their_ranges() {
    let d = dist("office,house,hospital:1-100000:size=100-500:resolution=0.05-0.1:realism=1");
    let (mut min_side, mut max_side) = (u32::MAX, 0);
    let (mut min_res, mut max_res) = (f64::MAX, 0.0f64);
    let mut families = std::collections::BTreeSet::new();
    let mut knob_max = 0.0f64;
    for episode in 0..400 {
        let (spec, map_seed) = d.spec_for(5, episode);
        assert_eq!(d.spec_for(5, episode), (spec.clone(), map_seed), "pure");
        let g = gen_spec(&spec);
        assert_eq!(g.seed, map_seed);
        assert!(d.contains_seed(map_seed), "{spec}");
        families.insert(g.family.name());
        for side in [g.width, g.height] {
            assert!((100..=500).contains(&side), "{spec}");
            min_side = min_side.min(side);
            max_side = max_side.max(side);
        }
        assert!((0.05..=0.1).contains(&g.resolution), "{spec}");
        assert_eq!(
            g.resolution,
            (g.resolution * 1000.0).round() / 1000.0,
            "{spec}"
        );
        min_res = min_res.min(g.resolution);
        max_res = max_res.max(g.resolution);
        for knob in Knob::ALL {
            let level = g.realism.knob(knob);
            assert!((0.0..=1.0).contains(&level), "{spec}");
            knob_max = knob_max.max(level);
        }
    }
    assert_eq!(families.len(), 3);
    assert!(min_side < 120 && max_side > 480, "{min_side}..{max_side}");
    assert!(min_res < 0.055 && max_res > 0.095, "{min_res}..{max_res}");
    assert!(knob_max > 0.9, "{knob_max}");
    // Another run seed draws other maps.
    assert_ne!(d.spec_for(5, 0), d.spec_for(6, 0));
}

#[test]
fn each_quantity_draws_from_its_own_stream() {
    // Adding realism or a resolution range leaves the drawn seeds and sizes as they were.
    let sized = dist("office,house:1-1000:size=100-400");
    let richer = dist("office,house:1-1000:size=100-400:resolution=0.04-0.08:realism=0.5");
    for episode in 0..50 {
        let (a, seed_a) = sized.spec_for(3, episode);
        let (b, seed_b) = richer.spec_for(3, episode);
        assert_eq!(seed_a, seed_b);
        assert!(b.starts_with(&a), "{a} vs {b}");
        let g = gen_spec(&b);
        assert!(Knob::ALL.iter().all(|&k| g.realism.knob(k) <= 0.5), "{b}");
    }
}

#[test]
fn fixed_resolutions_and_no_realism_print_as_given() {
    let d = dist("hospital:10-20:resolution=0.07:realism=0");
    let (spec, _) = d.spec_for(1, 3);
    assert!(spec.ends_with(":resolution=0.07"), "{spec}");
    assert!(!spec.contains("clutter"), "{spec}");
}

#[track_caller]
fn check_display(input: &str, expect: &str) {
    let d = dist(input);
    assert_eq!(d.to_string(), expect);
    assert_eq!(dist(expect), d, "canonical form parses back");
    assert_eq!(dist(&d.to_string()).to_string(), expect);
}

#[test]
fn display_is_canonical_and_round_trips() {
    check_display("office,house:1-100000", "office,house:1-100000");
    check_display(
        " office , house : 1 - 50 :size=100x120",
        "office,house:1-50:size=100x120",
    );
    check_display(
        "office,house,hospital:1-100000:realism=1:resolution=0.05-0.1:size=100-500",
        "office,house,hospital:1-100000:size=100-500:resolution=0.05-0.1:realism=1",
    );
    check_display(
        "house:3-9:resolution=0.08:realism=0.25",
        "house:3-9:resolution=0.08:realism=0.25",
    );
    check_display(
        "house:3-9:resolution=0.05-0.05",
        "house:3-9:resolution=0.05",
    );
    check_display("house:3-9:realism=0", "house:3-9");
    check_display("house:3-9:realism=-0", "house:3-9");
}

#[test]
fn bad_distributions_are_rejected_with_the_reason() {
    use MapDistributionParseError as E;
    let err = |text: &str| MapDistribution::parse(text).expect_err(text);
    assert_eq!(err(""), E::NoFamily);
    assert_eq!(err(":1-5"), E::NoFamily);
    assert!(
        matches!(err("office,castle:1-5"), E::UnknownFamily { family, .. } if family == "castle")
    );
    assert_eq!(err("office"), E::MissingSeedRange);
    assert_eq!(err("office:15"), E::MissingSeedRange);
    assert!(matches!(err("office:a-5"), E::BadValue { what: "LO", .. }));
    assert!(matches!(err("office:1-x"), E::BadValue { what: "HI", .. }));
    assert_eq!(err("office:9-3"), E::EmptySeedRange { lo: 9, hi: 3 });
    assert_eq!(err("office:1-1000000"), E::SeedTooLarge { hi: 1_000_000 });
    assert!(
        err("office:1-1000000")
            .to_string()
            .contains("evaluation seeds")
    );
    assert!(matches!(
        err("office:1-5:size=50x100"),
        E::BadValue { what: "size", .. }
    ));
    assert!(matches!(
        err("office:1-5:size=100x1001"),
        E::BadValue { what: "size", .. }
    ));
    assert!(matches!(
        err("office:1-5:size=500-100"),
        E::BadValue { what: "size", .. }
    ));
    assert!(matches!(
        err("office:1-5:size=300"),
        E::BadValue { what: "size", .. }
    ));
    assert!(matches!(
        err("office:1-5:resolution=0.01"),
        E::BadValue {
            what: "resolution",
            ..
        }
    ));
    assert!(matches!(
        err("office:1-5:resolution=0.05-0.3"),
        E::BadValue {
            what: "resolution",
            ..
        }
    ));
    assert!(matches!(
        err("office:1-5:resolution=0.1-0.05"),
        E::BadValue {
            what: "resolution",
            ..
        }
    ));
    assert!(matches!(
        err("office:1-5:resolution=abc"),
        E::BadValue {
            what: "resolution",
            ..
        }
    ));
    assert!(matches!(
        err("office:1-5:realism=1.5"),
        E::BadValue {
            what: "realism",
            ..
        }
    ));
    assert!(matches!(
        err("office:1-5:realism=nan"),
        E::BadValue {
            what: "realism",
            ..
        }
    ));
    assert!(matches!(
        err("office:1-5:colour=red"),
        E::UnknownOption { .. }
    ));
    assert!(matches!(err("office:1-5:size"), E::NotKeyValue { .. }));
    assert!(matches!(
        err("office:1-5:size=100x100:size=200x200"),
        E::RepeatedOption { .. }
    ));
    assert!(matches!(
        err("office:1-5:size=100x100:size=100-200"),
        E::RepeatedOption { .. }
    ));
    let msg = err("office:1-5:resolution=0.5").to_string();
    assert!(msg.contains("0.02") && msg.contains("0.2"), "{msg}");
}

#[test]
fn validation_specs_of_the_old_syntax_are_unchanged() {
    let plain = dist("office,house:1-100000").validation_specs(1_900_000, 3);
    assert_eq!(
        plain,
        [
            "gen:office:seed=1900000",
            "gen:house:seed=1900001",
            "gen:office:seed=1900002"
        ]
    );
    let sized = dist("office:1-50:size=100x100").validation_specs(1_900_000, 2);
    assert_eq!(
        sized,
        [
            "gen:office:seed=1900000:size=100x100",
            "gen:office:seed=1900001:size=100x100"
        ]
    );
}

#[test]
fn validation_specs_span_the_distribution() {
    let d = dist("office,house,hospital:1-100000:size=100-500:resolution=0.05-0.1:realism=1");
    for n in [1, 3, 5, 10] {
        let specs = d.validation_specs(1_900_000, n);
        assert_eq!(specs.len(), n as usize);
        assert_eq!(specs, d.validation_specs(1_900_000, n), "deterministic");
        let mut distinct = specs.clone();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), specs.len(), "{specs:?}");
        let maps: Vec<GenSpec> = specs.iter().map(|s| gen_spec(s)).collect();
        for (k, g) in maps.iter().enumerate() {
            assert_eq!(g.seed, 1_900_000 + k as u64);
            assert!((100..=500).contains(&g.width) && (100..=500).contains(&g.height));
            assert!((0.05..=0.1).contains(&g.resolution), "{}", specs[k]);
        }
        if n >= 3 {
            let families: std::collections::BTreeSet<_> =
                maps.iter().map(|g| g.family.name()).collect();
            assert_eq!(families.len(), 3, "{specs:?}");
            let widths: Vec<u32> = maps.iter().map(|g| g.width).collect();
            let heights: Vec<u32> = maps.iter().map(|g| g.height).collect();
            for sides in [&widths, &heights] {
                assert_eq!(sides.iter().min(), Some(&100), "{specs:?}");
                assert_eq!(sides.iter().max(), Some(&500), "{specs:?}");
            }
            let res: Vec<f64> = maps.iter().map(|g| g.resolution).collect();
            assert!(res.contains(&0.05) && res.contains(&0.1), "{specs:?}");
            let levels: Vec<f64> = maps.iter().map(|g| g.realism.clutter).collect();
            assert!(levels.contains(&0.0) && levels.contains(&1.0), "{specs:?}");
            assert!(
                maps.iter()
                    .all(|g| g.realism == Realism::uniform(g.realism.clutter))
            );
        }
    }
}

#[test]
fn older_files_without_the_new_fields_still_deserialize() {
    let old = r#"{"families":["office","house"],"seed_lo":1,"seed_hi":100000,"size":null}"#;
    let d: MapDistribution = serde_json::from_str(old).expect("old json parses");
    assert_eq!(d, dist("office,house:1-100000"));
    let sized = r#"{"families":["office"],"seed_lo":1,"seed_hi":50,"size":[100,100]}"#;
    let d: MapDistribution = serde_json::from_str(sized).expect("old json parses");
    assert_eq!(d, dist("office:1-50:size=100x100"));
    let new = dist("house:1-9:size=100-300:resolution=0.04-0.06:realism=0.5");
    let json = serde_json::to_string(&new).expect("serialises");
    assert_eq!(
        serde_json::from_str::<MapDistribution>(&json).expect("parses"),
        new
    );
}
