//! Parameters: validation against the table, the file format, the genome, and the named
//! calibrations.

use edm::{
    EdmError, EdmParams, EdmParamsRaw, GENES, PARAM_TABLE, calibration, calibrations, gene_bounds,
};

#[test]
fn typical_values_are_valid_and_defaults() {
    let p = EdmParamsRaw::default().check().unwrap();
    assert_eq!(p, EdmParams::default());
    for (info, v) in PARAM_TABLE.iter().zip([
        p.a(),
        p.b(),
        p.delta(),
        p.theta0(),
        p.c1(),
        p.dwell_s(),
        p.time_gap_s(),
        p.min_gap_m(),
        p.stop_margin_m(),
        p.launch_mps(),
    ]) {
        assert_eq!(info.typical, v, "{}", info.name);
        assert!(info.min <= info.typical && info.typical <= info.max);
    }
}

#[test]
fn each_field_is_range_checked_by_name() {
    for (i, info) in PARAM_TABLE.iter().enumerate() {
        for bad in [info.min - 1e-9, info.max + 1e-9, f64::NAN, f64::INFINITY] {
            let mut raw = EdmParamsRaw::default();
            let field = match i {
                0 => &mut raw.a,
                1 => &mut raw.b,
                2 => &mut raw.delta,
                3 => &mut raw.theta0,
                4 => &mut raw.c1,
                5 => &mut raw.dwell_s,
                6 => &mut raw.time_gap_s,
                7 => &mut raw.min_gap_m,
                8 => &mut raw.stop_margin_m,
                _ => &mut raw.launch_mps,
            };
            *field = bad;
            match raw.check() {
                Err(EdmError::Param { name, min, max, .. }) => {
                    assert_eq!((name, min, max), (info.name, info.min, info.max));
                }
                other => panic!("{} = {bad}: {other:?}", info.name),
            }
        }
    }
}

#[test]
fn parameter_file_round_trip_and_defaults() {
    let text = "a = 1.2\nb = 2.5\ndelta = 4.0\ntheta0 = -0.5\nc1 = 0.9\n";
    let raw: EdmParamsRaw = toml::from_str(text).unwrap();
    let p = raw.check().unwrap();
    assert_eq!(
        (p.a(), p.b(), p.delta(), p.theta0(), p.c1()),
        (1.2, 2.5, 4.0, -0.5, 0.9)
    );
    // Omitted optional fields take their typical value.
    assert_eq!(p.dwell_s(), PARAM_TABLE[5].typical);
    assert_eq!(p.launch_mps(), PARAM_TABLE[9].typical);
    let back: EdmParamsRaw = toml::from_str(&toml::to_string(&p.to_raw()).unwrap()).unwrap();
    assert_eq!(back, p.to_raw());
    // The calibrated fields are required and unknown fields refused.
    assert!(
        toml::from_str::<EdmParamsRaw>("a = 1.0\nb = 2.0\ndelta = 4.0\ntheta0 = 0.0\n").is_err()
    );
    assert!(toml::from_str::<EdmParamsRaw>(&format!("{text}bogus = 1.0\n")).is_err());
}

#[test]
fn genome_round_trip_keeps_the_base() {
    let base = calibration("gentle").unwrap().params;
    let g = [2.0, 3.0, 5.5, -1.0, 0.7];
    let p = EdmParams::from_genome(&g, &base).unwrap();
    assert_eq!(p.to_genome(), g);
    assert_eq!(p.dwell_s(), base.dwell_s());
    assert_eq!(p.stop_margin_m(), base.stop_margin_m());
    assert!(matches!(
        EdmParams::from_genome(&g[..4], &base),
        Err(EdmError::Genome {
            expected: 5,
            got: 4,
            ..
        })
    ));
    assert!(EdmParams::from_genome(&[9.0, 3.0, 5.5, -1.0, 0.7], &base).is_err());
    // Gene bounds are the table's rows for the gene names.
    for (name, (lo, hi)) in GENES.iter().zip(gene_bounds()) {
        let info = PARAM_TABLE.iter().find(|i| i.name == *name).unwrap();
        assert_eq!((lo, hi), (info.min, info.max));
    }
}

#[test]
fn s_brake_is_c1_v2_over_2b() {
    let p = EdmParamsRaw {
        b: 2.0,
        c1: 1.5,
        ..EdmParamsRaw::default()
    }
    .check()
    .unwrap();
    assert!((p.s_brake(10.0) - 1.5 * 100.0 / 4.0).abs() < 1e-12);
    assert_eq!(p.s_brake(0.0), 0.0);
}

#[test]
fn ten_valid_calibrations_from_mild_to_aggressive() {
    let cals = calibrations();
    assert_eq!(cals.len(), 10);
    assert_eq!(cals[0].name, "gentle");
    assert_eq!(cals[9].name, "aggressive");
    for c in cals {
        // Every table value passes the same validation as a parameter file.
        assert_eq!(c.params.to_raw().check().unwrap(), c.params, "{}", c.name);
        assert!(!c.description.is_empty());
        assert_eq!(calibration(c.name).unwrap().name, c.name);
        // Integer δ (the cheap exact power).
        assert_eq!(c.params.delta().fract(), 0.0);
    }
    for w in cals.windows(2) {
        let (m, g) = (&w[0].params, &w[1].params);
        assert!(
            g.a() > m.a() && g.b() > m.b(),
            "{} → {}",
            w[0].name,
            w[1].name
        );
        assert!(g.delta() >= m.delta() && g.theta0() < m.theta0() && g.c1() < m.c1());
        assert!(g.dwell_s() < m.dwell_s());
    }
    match calibration("nope") {
        Err(EdmError::UnknownCalibration { name, known }) => {
            assert_eq!(name, "nope");
            assert!(known.starts_with("gentle, relaxed"));
        }
        other => panic!("{other:?}"),
    }
}
