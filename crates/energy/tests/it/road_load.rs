//! The closed-form road-load model: parameter checks, the trace type, and properties that hold
//! for any trace (proptest).

use crate::common;

use energy::{
    CoastDown, EnergyError, EnergyModel, EnergyStore, RoadLoadModel, RoadLoadRaw, SpeedTrace,
    presets,
};
use proptest::prelude::*;

fn zoe() -> RoadLoadModel {
    RoadLoadModel::preset("2022-renault-zoe-ze50-r135").unwrap()
}

#[test]
fn bad_parameters_name_the_field() {
    let (_, good) = presets::find("2022-renault-zoe-ze50-r135").unwrap();
    let cases: [(RoadLoadRaw, &str); 6] = [
        (
            RoadLoadRaw {
                mass_kg: 0.0,
                ..good
            },
            "mass_kg",
        ),
        (RoadLoadRaw { crr: -0.01, ..good }, "crr"),
        (
            RoadLoadRaw {
                drivetrain_eff: 1.2,
                ..good
            },
            "drivetrain_eff",
        ),
        (
            RoadLoadRaw {
                regen_eff: 0.9,
                ..good
            },
            "regen_eff",
        ),
        (
            RoadLoadRaw {
                standby_w: f64::NAN,
                ..good
            },
            "standby_w",
        ),
        (
            RoadLoadRaw {
                coastdown: Some(CoastDown::default()),
                ..good
            },
            "crr",
        ),
    ];
    for (raw, field) in cases {
        match raw.check() {
            Err(EnergyError::BadParam { name, .. }) => assert_eq!(name, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    assert!(good.check().is_ok());
}

#[test]
fn the_coastdown_form_gives_its_force() {
    let raw = RoadLoadRaw {
        mass_kg: CoastDown::EPA_BLAZER_2020_MASS_KG,
        rotating_mass_kg: 0.0,
        crr: 0.0,
        cd_a_m2: 0.0,
        air_density_kg_m3: 1.2,
        coastdown: Some(CoastDown::default()),
        drivetrain_eff: 0.25,
        regen_eff: 0.0,
        standby_w: 0.0,
        max_power_w: f64::INFINITY,
        store: EnergyStore::Fuel,
    };
    let p = raw.check().unwrap();
    // F(20 m/s) = 114.4 + 4.26·20 + 0.519·400 = 407.2 N.
    assert!((p.force_n(20.0) - 407.2).abs() < 1e-9);
    // 1 km at a constant 20 m/s: wheel energy F·d.
    let v = vec![20.0; 501];
    let r = RoadLoadModel::new("blazer", p)
        .trace_energy(&SpeedTrace::new(0.1, &v).unwrap())
        .unwrap();
    assert!((r.wheel_positive_kwh * 3.6e6 - 407.2 * 1000.0).abs() < 1e-6);
    assert!((r.fuel_kwh - r.wheel_positive_kwh / 0.25).abs() < 1e-12);
    assert_eq!(r.battery_kwh, 0.0);
}

#[test]
fn traces_are_checked_and_resampled_by_picking_samples() {
    assert!(SpeedTrace::new(0.1, &[1.0]).is_err());
    assert!(SpeedTrace::new(0.0, &[1.0, 2.0]).is_err());
    let err = SpeedTrace::new(0.1, &[1.0, -2.0]).unwrap_err();
    assert!(err.to_string().contains("sample 1"), "{err}");
    let v: Vec<f64> = (0..=25).map(f64::from).collect();
    let t = SpeedTrace::new(0.1, &v).unwrap();
    assert_eq!(t.resampled(1.0), vec![0.0, 10.0, 20.0]);
    assert_eq!(t.resampled(0.1), v);
    assert_eq!(t.resampled(0.05)[1], 0.5);
    assert!((t.distance_m() - 0.1 * (25.0 * 26.0 / 2.0 - 12.5)).abs() < 1e-12);
    // FASTSim's input keeps the tail (2.0 → 2.5 s) as a shorter last step.
    assert_eq!(
        t.resampled_to_end(1.0),
        (vec![0.0, 1.0, 2.0, 2.5], vec![0.0, 10.0, 20.0, 25.0])
    );
    let whole = SpeedTrace::new(0.5, &[1.0, 2.0, 3.0]).unwrap();
    assert_eq!(
        whole.resampled_to_end(1.0),
        (vec![0.0, 1.0], vec![1.0, 3.0])
    );
}

#[test]
fn cumulative_energy_ends_at_the_store_energy() {
    let v = common::urban_drive(2, 12.0, 1.2, 1.5);
    let p = *zoe().params();
    let mut out = vec![0.0; v.len()];
    p.cumulative_kwh(0.1, &v, &mut out);
    let total = p.store_energy_j(0.1, &v) / 3.6e6;
    assert!((out[v.len() - 1] - total).abs() < 1e-12);
    assert_eq!(out[0], 0.0);
}

fn speeds() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(0.0f64..30.0, 2..400)
}

proptest! {
    /// At rest the wheels take nothing; the store pays only the standby load.
    #[test]
    fn no_wheel_energy_at_rest(n in 2usize..2000, dt in 0.05f64..2.0) {
        let v = vec![0.0; n];
        let r = zoe().trace_energy(&SpeedTrace::new(dt, &v).unwrap()).unwrap();
        prop_assert_eq!(r.wheel_positive_kwh, 0.0);
        prop_assert_eq!(r.wheel_negative_kwh, 0.0);
        prop_assert_eq!(r.distance_m, 0.0);
        prop_assert!((r.battery_kwh - 250.0 * (n - 1) as f64 * dt / 3.6e6).abs() < 1e-12);
    }

    /// At a constant speed the wheel energy is the road-load force times the distance: twice
    /// the distance, twice the energy.
    #[test]
    fn constant_speed_energy_scales_with_distance(v in 0.5f64..40.0, n in 10usize..1000) {
        let m = zoe();
        let e = |len: usize| {
            let s = vec![v; len];
            m.trace_energy(&SpeedTrace::new(0.1, &s).unwrap()).unwrap()
        };
        let (one, two) = (e(n + 1), e(2 * n + 1));
        prop_assert!((two.wheel_positive_kwh - 2.0 * one.wheel_positive_kwh).abs() <= 1e-12 * two.wheel_positive_kwh.max(1e-9));
        let f = m.params().force_n(v);
        prop_assert!((one.wheel_positive_kwh * 3.6e6 - f * one.distance_m).abs() <= 1e-9 * f * one.distance_m);
        prop_assert_eq!(one.wheel_negative_kwh, 0.0);
    }

    /// From rest to rest on a flat road the battery pays at least the energy the road load
    /// dissipated, so it is never negative with regeneration below the drivetrain efficiency.
    #[test]
    fn ev_battery_is_not_negative_over_a_rest_to_rest_drive(mut v in speeds(), dt in 0.1f64..1.0) {
        v[0] = 0.0;
        let last = v.len() - 1;
        v[last] = 0.0;
        for (key, raw) in presets::all() {
            let raw = RoadLoadRaw { standby_w: 0.0, ..raw };
            let r = RoadLoadModel::new(key, raw.check().unwrap())
                .trace_energy(&SpeedTrace::new(dt, &v).unwrap())
                .unwrap();
            prop_assert!(r.total_kwh() >= 0.0, "{}: {}", key, r.total_kwh());
            prop_assert!(r.wheel_positive_kwh >= r.wheel_negative_kwh);
        }
    }
}
