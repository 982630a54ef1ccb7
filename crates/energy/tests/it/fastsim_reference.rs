//! The FASTSim backend against FASTSim itself on its standard cycles, the shipped-vehicle list,
//! user vehicle files and the trace miss; the road-load presets against FASTSim.
#![cfg(feature = "fastsim")]

use crate::common;

use common::{cycle, fixture_runs, urban_drive};
use energy::{
    EnergyError, EnergyModel, FastSim, Powertrain, RoadLoadModel, RoadLoadRaw, SpeedTrace, presets,
    shipped_vehicles,
};
use fastsim_core::prelude::*;
use fastsim_core::si;
use fastsim_core::traits::SerdeAPI;

const MI_M: f64 = 1609.344;
/// The four vehicles with a road-load preset: conventional, hybrid, two electric.
const VEHICLES: [&str; 4] = [
    "2012-ford-fusion",
    "2016-toyota-prius-two",
    "2020-chevrolet-bolt-ev-thrml",
    "2022-renault-zoe-ze50-r135",
];

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// FASTSim run the way its own tests do (`fastsim-core` 3.1.0, `src/simdrive/mod.rs`,
/// `test_sim_drive_conv`): shipped vehicle, shipped cycle, `SimDrive::run`, default
/// parameters. Returns (fuel J, battery J, distance m).
fn fastsim_direct(file: &str, cycle_file: &str) -> (f64, f64, f64) {
    let veh = Vehicle::from_resource(file, false).unwrap();
    let cyc = Cycle::from_resource(cycle_file, false).unwrap();
    let mut sd = SimDrive::new(veh, cyc, Default::default());
    sd.run().unwrap();
    let fuel = sd.veh.fc().map_or(0.0, |fc| {
        fc.state
            .energy_fuel
            .get_fresh(String::new)
            .unwrap()
            .get::<si::joule>()
    });
    let batt = sd.veh.res().map_or(0.0, |res| {
        res.state
            .energy_out_chemical
            .get_fresh(String::new)
            .unwrap()
            .get::<si::joule>()
    });
    let dist = sd
        .veh
        .state
        .dist
        .get_fresh(String::new)
        .unwrap()
        .get::<si::meter>();
    (fuel, batt, dist)
}

fn file_of(key: &str) -> String {
    shipped_vehicles()
        .into_iter()
        .find(|s| s.key == key)
        .unwrap()
        .file
}

#[test]
fn the_shipped_list_has_a_conventional_a_hybrid_and_an_electric_car() {
    let keys: Vec<String> = shipped_vehicles().into_iter().map(|s| s.key).collect();
    for k in VEHICLES.iter().chain(&[
        "2016-nissan-leaf-30-kwh-thrml",
        "2021-hyundai-sonata-hybrid-blue-thrml",
    ]) {
        assert!(keys.iter().any(|x| x == k), "{k} missing from {keys:?}");
    }
    let kinds: Vec<Powertrain> = VEHICLES
        .iter()
        .map(|k| FastSim::named(k).unwrap().powertrain())
        .collect();
    assert_eq!(
        kinds,
        [
            Powertrain::Conventional,
            Powertrain::Hybrid,
            Powertrain::Electric,
            Powertrain::Electric
        ]
    );
    // File names are accepted as well as keys.
    assert_eq!(
        FastSim::named("2012_Ford_Fusion.yaml").unwrap().name(),
        "2012-ford-fusion"
    );
}

#[test]
fn an_unknown_vehicle_lists_the_available_ones() {
    let err = FastSim::named("1908 Ford Model T").unwrap_err();
    match &err {
        EnergyError::UnknownVehicle {
            available, backend, ..
        } => {
            assert_eq!(*backend, "fastsim");
            assert!(available.len() >= 9, "{available:?}");
        }
        other => panic!("{other:?}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("1908 Ford Model T") && text.contains("2022-renault-zoe-ze50-r135"),
        "{text}"
    );
}

/// Our backend, fed UDDS and HWFET as plain speed slices, gives exactly what FASTSim gives on
/// its own cycle files.
#[test]
fn udds_and_hwfet_match_fastsim_run_directly() {
    for key in VEHICLES {
        let model = FastSim::named(key).unwrap();
        for name in ["udds", "hwfet"] {
            let v = cycle(name);
            let ours = model
                .trace_energy(&SpeedTrace::new(1.0, &v).unwrap())
                .unwrap();
            let (fuel_j, batt_j, dist) = fastsim_direct(&file_of(key), &format!("{name}.csv"));
            assert!(ours.followed(), "{key} {name}: {:?}", ours.trace_miss);
            assert!(rel(ours.distance_m, dist) < 1e-12, "{key} {name}");
            assert!(
                (ours.fuel_kwh * 3.6e6 - fuel_j).abs() <= 1e-9 * fuel_j.abs().max(1.0),
                "{key} {name}"
            );
            assert!(
                (ours.battery_kwh * 3.6e6 - batt_j).abs() <= 1e-9 * batt_j.abs().max(1.0),
                "{key} {name}"
            );
        }
    }
}

/// The values FASTSim 3.1.0 gives (measured with `fastsim_direct` above, i.e. FASTSim's own
/// `SimDrive::run` on its shipped cycles; unadjusted, as its label code's `lab_*` figures):
/// frozen, so that a change of the pinned version or of our wrapping shows.
#[test]
fn udds_and_hwfet_give_fastsims_figures() {
    // (key, cycle, mpg of gasoline (33.7 kWh/gal), battery kWh/mi)
    let expected = [
        ("2012-ford-fusion", "udds", 34.38, 0.0),
        ("2012-ford-fusion", "hwfet", 46.98, 0.0),
        ("2016-toyota-prius-two", "udds", 63.40, 0.0),
        ("2016-toyota-prius-two", "hwfet", 70.21, 0.0),
        (
            "2020-chevrolet-bolt-ev-thrml",
            "udds",
            f64::INFINITY,
            0.1433,
        ),
        (
            "2020-chevrolet-bolt-ev-thrml",
            "hwfet",
            f64::INFINITY,
            0.1796,
        ),
        ("2022-renault-zoe-ze50-r135", "udds", f64::INFINITY, 0.1870),
        ("2022-renault-zoe-ze50-r135", "hwfet", f64::INFINITY, 0.2231),
    ];
    for (key, name, mpg, kwh_mi) in expected {
        let v = cycle(name);
        let r = FastSim::named(key)
            .unwrap()
            .trace_energy(&SpeedTrace::new(1.0, &v).unwrap())
            .unwrap();
        let miles = r.distance_m / MI_M;
        let got_mpg = miles / (r.fuel_l / 3.785);
        let got_kwh_mi = r.battery_kwh / miles;
        if mpg.is_finite() {
            assert!(
                rel(got_mpg, mpg) < 5e-4,
                "{key} {name}: {got_mpg} mpg, expected {mpg}"
            );
            // A hybrid balances its battery over the cycle.
            assert!(
                got_kwh_mi.abs() < 0.005,
                "{key} {name}: {got_kwh_mi} kWh/mi"
            );
        } else {
            assert_eq!(r.fuel_l, 0.0);
            assert!(
                rel(got_kwh_mi, kwh_mi) < 5e-4,
                "{key} {name}: {got_kwh_mi} kWh/mi, expected {kwh_mi}"
            );
        }
        // UDDS is 7.45 mi, HWFET 10.26 mi (FASTSim's distance, right-hand rule).
        let expect_mi = if name == "udds" { 7.450 } else { 10.257 };
        assert!((miles - expect_mi).abs() < 0.01, "{key} {name}: {miles} mi");
    }
}

#[test]
fn a_user_vehicle_file_gives_the_same_as_the_shipped_one() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fusion.yaml");
    Vehicle::from_resource("2012_Ford_Fusion.yaml", false)
        .unwrap()
        .to_file(&path)
        .unwrap();
    let v = cycle("udds");
    let trace = SpeedTrace::new(1.0, &v).unwrap();
    let mine = FastSim::from_file(&path)
        .unwrap()
        .trace_energy(&trace)
        .unwrap();
    let shipped = FastSim::named("2012-ford-fusion")
        .unwrap()
        .trace_energy(&trace)
        .unwrap();
    assert_eq!(mine.fuel_kwh, shipped.fuel_kwh);
    let missing = FastSim::from_file(&dir.path().join("nope.yaml")).unwrap_err();
    assert!(
        matches!(missing, EnergyError::VehicleFile { .. }),
        "{missing:?}"
    );
}

/// 0 → 45 m/s in 4 s is beyond every car: the miss is reported, and is an error on request.
#[test]
fn a_trace_the_vehicle_cannot_follow_is_reported() {
    // The gentle stop (0.75 m/s² over 60 s) keeps the braking within the motors' regeneration.
    let mut v: Vec<f64> = (0..=40).map(|i| 45.0 * f64::from(i) / 40.0).collect();
    v.extend(std::iter::repeat_n(45.0, 100));
    v.extend((0..=600).rev().map(|i| 45.0 * f64::from(i) / 600.0));
    let trace = SpeedTrace::new(0.1, &v).unwrap();
    for key in ["2012-ford-fusion", "2022-renault-zoe-ze50-r135"] {
        let r = FastSim::named(key).unwrap().trace_energy(&trace).unwrap();
        let miss = r
            .trace_miss
            .unwrap_or_else(|| panic!("{key}: no miss reported"));
        assert!(
            miss.steps >= 2 && miss.max_speed_deficit_mps > 5.0,
            "{key}: {miss:?}"
        );
        assert!(
            miss.distance_shortfall_m > 10.0 && miss.first_t_s <= 2.0,
            "{key}: {miss:?}"
        );
        let err = r.require_followed(Some("r1")).unwrap_err();
        assert!(
            err.to_string()
                .contains("cannot follow the trace of run r1"),
            "{err}"
        );
        // The road-load model flags the same trace from its power limit.
        let rl = RoadLoadModel::preset(key)
            .unwrap()
            .trace_energy(&trace)
            .unwrap();
        assert!(
            rl.trace_miss.is_some_and(|m| m.max_power_deficit_kw > 50.0),
            "{key}: {rl:?}"
        );
    }
}

/// The presets' road-load terms are the vehicle files' (and FASTSim's standard air density).
#[test]
fn presets_carry_the_vehicle_files_terms() {
    for (key, raw) in presets::all() {
        let from_file = FastSim::named(key).unwrap().road_load_terms(raw).unwrap();
        let close = |a: f64, b: f64| rel(a, b) < 1e-12;
        assert!(close(raw.mass_kg, from_file.mass_kg), "{key} mass");
        assert!(
            close(raw.rotating_mass_kg, from_file.rotating_mass_kg),
            "{key} rotating"
        );
        assert!(close(raw.crr, from_file.crr), "{key} crr");
        assert!(close(raw.cd_a_m2, from_file.cd_a_m2), "{key} CdA");
        assert!(
            close(raw.air_density_kg_m3, from_file.air_density_kg_m3),
            "{key} rho"
        );
        assert!(close(raw.max_power_w, from_file.max_power_w), "{key} power");
    }
}

/// The closed form uses FASTSim's discretisation: wheel energy agrees to 0.05 % on both
/// cycles; the store energy to 0.1 % (the presets' efficiencies are solved from these cycles).
#[test]
fn road_load_presets_reproduce_fastsim_on_udds_and_hwfet() {
    for key in VEHICLES {
        let fs = FastSim::named(key).unwrap();
        let rl = RoadLoadModel::preset(key).unwrap();
        for name in ["udds", "hwfet"] {
            let v = cycle(name);
            let t = SpeedTrace::new(1.0, &v).unwrap();
            let (a, b) = (fs.trace_energy(&t).unwrap(), rl.trace_energy(&t).unwrap());
            assert!(
                rel(b.wheel_positive_kwh, a.wheel_positive_kwh) < 5e-4,
                "{key} {name} wheel+"
            );
            assert!(
                rel(b.wheel_negative_kwh, a.wheel_negative_kwh) < 5e-4,
                "{key} {name} wheel-"
            );
            assert!(
                rel(b.total_kwh(), a.total_kwh()) < 1e-3,
                "{key} {name}: {} vs {}",
                b.total_kwh(),
                a.total_kwh()
            );
            assert!(b.followed());
        }
    }
}

/// Off the fitting cycles: the two 1-minute fixture drives and three synthetic urban drives of
/// 2–2.7 km at 10 Hz. FASTSim sees them at 1 Hz; the road-load model the same 1 Hz samples, so
/// that the models, not the sampling, are compared. Wheel energy within 1 % for every car;
/// store energy: electric within 5 % on the urban drives and 10 % on the 1-minute pieces (a
/// small net of large regeneration), conventional within 5 %; the hybrid is not a road-load
/// car (its energy management decides) and is only held to its wheel energy. The figures are
/// printed (`--nocapture`) and quoted in `docs/energy.md`.
#[test]
fn road_load_against_fastsim_off_the_fitting_cycles() {
    let mut drives: Vec<(String, f64, Vec<f64>)> = fixture_runs();
    drives.push(("urban-gentle".into(), 0.1, urban_drive(4, 11.0, 1.0, 1.2)));
    drives.push(("urban-brisk".into(), 0.1, urban_drive(4, 15.6, 2.0, 2.5)));
    drives.push(("arterial".into(), 0.1, urban_drive(2, 22.0, 1.5, 1.5)));
    for key in VEHICLES {
        let fs = FastSim::named(key).unwrap();
        let rl = RoadLoadModel::preset(key).unwrap();
        for (id, dt, v) in &drives {
            let v1 = SpeedTrace::new(*dt, v).unwrap().resampled(1.0);
            let t1 = SpeedTrace::new(1.0, &v1).unwrap();
            let a = fs.trace_energy(&t1).unwrap();
            let b = rl.trace_energy(&t1).unwrap();
            let e = b.total_kwh() / a.total_kwh() - 1.0;
            println!(
                "{key:30} {id:13} {:6.0} m  FASTSim {:.4} kWh (wheel {:.4})  road load {:.4} kWh (wheel {:.4})  {:+.1} %",
                a.distance_m,
                a.total_kwh(),
                a.wheel_positive_kwh,
                b.total_kwh(),
                b.wheel_positive_kwh,
                100.0 * e
            );
            assert!(a.followed(), "{key} {id}: {:?}", a.trace_miss);
            assert!(
                rel(b.wheel_positive_kwh, a.wheel_positive_kwh) < 0.01,
                "{key} {id} wheel+ {} vs {}",
                b.wheel_positive_kwh,
                a.wheel_positive_kwh
            );
            let short = id.starts_with("demo");
            let tol = match fs.powertrain() {
                Powertrain::Electric if short => 0.10,
                Powertrain::Electric | Powertrain::Conventional => 0.05,
                _ => f64::INFINITY,
            };
            assert!(e.abs() < tol, "{key} {id}: {:+.1} %", 100.0 * e);
        }
    }
}

/// fastsim-core 3.1's electric powertrain fails rather than blend friction brakes when braking
/// exceeds the motor's regeneration: a structured error that says so, not a number.
#[test]
fn braking_beyond_regeneration_is_an_error_that_says_so() {
    let mut v: Vec<f64> = (0..=300).map(|i| 25.0 * f64::from(i) / 300.0).collect();
    v.extend((0..=50).rev().map(|i| 25.0 * f64::from(i) / 50.0)); // 5 m/s² from 25 m/s
    let trace = SpeedTrace::new(0.1, &v).unwrap();
    let err = FastSim::named("2022-renault-zoe-ze50-r135")
        .unwrap()
        .trace_energy(&trace)
        .unwrap_err();
    assert!(matches!(err, EnergyError::Simulation { .. }), "{err:?}");
    assert!(
        err.to_string()
            .contains("brakes harder than the electric machine"),
        "{err}"
    );
    // The conventional car brakes with its friction brakes.
    assert!(
        FastSim::named("2012-ford-fusion")
            .unwrap()
            .trace_energy(&trace)
            .is_ok()
    );
}

#[test]
fn backends_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<FastSim>();
    check::<RoadLoadModel>();
    let _ = RoadLoadRaw::check;
}
