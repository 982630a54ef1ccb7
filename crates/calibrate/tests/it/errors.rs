//! Invalid configurations, bounds and initial genomes give the right error variant, naming the
//! field or gene at fault; valid ones (and the default) pass, also when read from TOML.

use calibrate::{BoundRepair, CalibrateError, FnProblem, GaConfig, GaConfigRaw, Silent, minimize};

fn field_of(raw: GaConfigRaw) -> &'static str {
    match raw.check() {
        Err(CalibrateError::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn default_config_is_valid_and_round_trips() {
    let c = GaConfigRaw::default().check().unwrap();
    assert_eq!(c, GaConfig::default());
    assert_eq!(c.to_raw(), GaConfigRaw::default());
    assert_eq!(c.mutation_prob_for(4), 0.25);
    assert_eq!(c.population(), 60);
    assert_eq!(c.bound_repair(), BoundRepair::Clamp);
}

#[test]
fn each_out_of_range_field_is_named() {
    let d = GaConfigRaw::default;
    let cases: Vec<(GaConfigRaw, &str)> = vec![
        (
            GaConfigRaw {
                population: 1,
                ..d()
            },
            "population",
        ),
        (GaConfigRaw { elitism: 60, ..d() }, "elitism"),
        (
            GaConfigRaw {
                tournament: 0,
                ..d()
            },
            "tournament",
        ),
        (
            GaConfigRaw {
                tournament: 61,
                ..d()
            },
            "tournament",
        ),
        (
            GaConfigRaw {
                crossover_prob: 1.5,
                ..d()
            },
            "crossover_prob",
        ),
        (
            GaConfigRaw {
                crossover_prob: f64::NAN,
                ..d()
            },
            "crossover_prob",
        ),
        (
            GaConfigRaw {
                sbx_eta: -1.0,
                ..d()
            },
            "sbx_eta",
        ),
        (
            GaConfigRaw {
                sbx_eta: f64::INFINITY,
                ..d()
            },
            "sbx_eta",
        ),
        (
            GaConfigRaw {
                mutation_prob: -0.1,
                ..d()
            },
            "mutation_prob",
        ),
        (
            GaConfigRaw {
                mutation_scale: 0.0,
                ..d()
            },
            "mutation_scale",
        ),
        (
            GaConfigRaw {
                mutation_scale: 1.1,
                ..d()
            },
            "mutation_scale",
        ),
        (
            GaConfigRaw {
                mutation_scale: f64::NAN,
                ..d()
            },
            "mutation_scale",
        ),
        (
            GaConfigRaw {
                stall_generations: Some(0),
                ..d()
            },
            "stall_generations",
        ),
        (
            GaConfigRaw {
                stall_tolerance: -1e-9,
                ..d()
            },
            "stall_tolerance",
        ),
        (
            GaConfigRaw {
                target_cost: Some(f64::NAN),
                ..d()
            },
            "target_cost",
        ),
        (
            GaConfigRaw {
                max_evaluations: Some(59),
                ..d()
            },
            "max_evaluations",
        ),
        (
            GaConfigRaw {
                initial: vec![vec![0.0]; 61],
                ..d()
            },
            "initial",
        ),
    ];
    for (raw, field) in cases {
        assert_eq!(field_of(raw), field);
    }
}

#[test]
fn range_edges_are_accepted() {
    let d = GaConfigRaw::default;
    for raw in [
        GaConfigRaw {
            population: 2,
            elitism: 1,
            tournament: 2,
            ..d()
        },
        GaConfigRaw {
            elitism: 0,
            tournament: 1,
            ..d()
        },
        GaConfigRaw {
            crossover_prob: 0.0,
            mutation_prob: 1.0,
            mutation_scale: 1.0,
            ..d()
        },
        GaConfigRaw {
            sbx_eta: 0.0,
            stall_generations: Some(1),
            stall_tolerance: 0.0,
            ..d()
        },
        GaConfigRaw {
            max_evaluations: Some(60),
            generations: 0,
            ..d()
        },
        GaConfigRaw {
            target_cost: Some(-1e300),
            ..d()
        },
    ] {
        raw.check().unwrap();
    }
}

#[test]
fn non_finite_initial_gene_is_located() {
    let raw = GaConfigRaw {
        initial: vec![vec![0.0, 1.0], vec![2.0, f64::INFINITY]],
        ..GaConfigRaw::default()
    };
    assert_eq!(
        raw.check(),
        Err(CalibrateError::InitialNotFinite {
            index: 1,
            gene: 1,
            value: f64::INFINITY
        })
    );
}

fn run(bounds: Vec<(f64, f64)>, config: &GaConfig) -> Result<calibrate::Solution, CalibrateError> {
    let p = FnProblem::new(bounds, |x: &[f64]| x.iter().sum());
    minimize(&p, config, 0, &mut Silent)
}

#[test]
fn bad_bounds_are_refused_with_the_gene_named() {
    let c = GaConfig::default();
    assert_eq!(run(vec![], &c).unwrap_err(), CalibrateError::NoGenes);
    let cases = [
        ((1.0, 1.0), "lo must be < hi"),
        ((2.0, 1.0), "lo must be < hi"),
        ((f64::NAN, 1.0), "both bounds must be finite"),
        ((0.0, f64::INFINITY), "both bounds must be finite"),
        ((-1e308, 1e308), "the width hi − lo overflows"),
    ];
    for (bad, why) in cases {
        match run(vec![(0.0, 1.0), bad], &c) {
            Err(CalibrateError::Bound {
                gene: 1, reason, ..
            }) => assert_eq!(reason, why),
            other => panic!("{bad:?}: {other:?}"),
        }
    }
}

#[test]
fn initial_genomes_must_fit_the_problem() {
    let c = GaConfigRaw {
        initial: vec![vec![0.5, 0.5], vec![0.5]],
        ..GaConfigRaw::default()
    }
    .check()
    .unwrap();
    assert_eq!(
        run(vec![(0.0, 1.0); 2], &c).unwrap_err(),
        CalibrateError::InitialLength {
            index: 1,
            len: 1,
            dim: 2
        }
    );
    let c = GaConfigRaw {
        initial: vec![vec![0.5, 1.5]],
        ..GaConfigRaw::default()
    }
    .check()
    .unwrap();
    assert_eq!(
        run(vec![(0.0, 1.0); 2], &c).unwrap_err(),
        CalibrateError::InitialOutOfBounds {
            index: 0,
            gene: 1,
            value: 1.5,
            lo: 0.0,
            hi: 1.0
        }
    );
}

#[test]
fn config_reads_from_toml_with_defaults_and_refuses_unknown_keys() {
    let raw: GaConfigRaw = toml::from_str(
        "population = 30\nstall_generations = 10\nbound_repair = \"reflect\"\ntarget_cost = 0.01\n",
    )
    .unwrap();
    assert_eq!(
        raw,
        GaConfigRaw {
            population: 30,
            stall_generations: Some(10),
            bound_repair: BoundRepair::Reflect,
            target_cost: Some(0.01),
            ..GaConfigRaw::default()
        }
    );
    assert!(toml::from_str::<GaConfigRaw>("populaton = 30\n").is_err());
}

#[test]
fn errors_print_the_offending_value() {
    let e = GaConfigRaw {
        mutation_scale: 2.0,
        ..GaConfigRaw::default()
    }
    .check()
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "GA config: mutation_scale = 2 is invalid: must lie in (0, 1]"
    );
}
