//! Golden fingerprints of generated studies: every bit of every channel, the removal log and
//! the drawn traits, hashed. Pinned from the driver as it was before it was split into parts,
//! so any change to the random draws or to the order of floating-point operations shows here.
//! A deliberate change to the model updates the pinned values (and says why in the commit).

use dataset::study::{self, Study, StudyConfig, StudyConfigRaw};
use traces::{Advisory, Route, RouteSpec};

fn route() -> Route {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).unwrap();
    toml::from_str::<RouteSpec>(&text).unwrap().check().unwrap()
}

fn edm_advisories(route: &Route) -> Vec<Advisory> {
    edm::calibrations()
        .iter()
        .map(|c| edm::advisory_for_route(route, &c.params, 0.1).unwrap())
        .collect()
}

/// FNV-1a, 64 bit: small, stable across platforms and Rust versions (unlike `DefaultHasher`).
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

fn fingerprint(s: &Study) -> u64 {
    let mut h = Fnv::new();
    for run in &s.runs {
        let c = run.channels();
        h.bytes(run.run_id().as_bytes());
        h.bytes(run.driver_id().as_bytes());
        for ch in [
            &c.t_s,
            &c.x_m,
            &c.v_mps,
            &c.a_mps2,
            &c.v_ref_mps,
            &c.v_limit_mps,
            &c.err_mps,
        ] {
            h.f64s(ch);
        }
        let d: Vec<f64> = c.d_tl_m.iter().map(|d| d.unwrap_or(-1.0)).collect();
        h.f64s(&d);
        let phases: Vec<u8> = c.tl_phase.iter().map(|p| p.code()).collect();
        h.bytes(&phases);
    }
    for r in &s.removed {
        h.bytes(r.to_string().as_bytes());
    }
    for a in &s.assignments {
        h.bytes(a.run_id.as_bytes());
        h.bytes(&a.advisory.to_le_bytes());
        let t = &a.traits;
        h.f64s(&[
            t.reaction_s,
            t.preview_s,
            t.pedal_lag_s,
            t.offset_mps,
            t.attention_sd_mps,
            t.stop_gap_m,
            t.dwell_s,
        ]);
        h.bytes(&[u8::from(t.full_stop)]);
    }
    h.0
}

/// The default study (36 × 2 runs, seed 7) with the toolkit's EDM advisories.
#[test]
fn default_study_with_edm_advisories_is_unchanged() {
    let route = route();
    let s = study::generate(&route, &edm_advisories(&route), &StudyConfig::default(), 7).unwrap();
    assert_eq!(s.runs.len(), 71);
    assert_eq!(
        fingerprint(&s),
        0xce55_92c1_cc98_3a34,
        "{:#018x}",
        fingerprint(&s)
    );
}

/// A small study with the reference advisories and two planted faults, another seed.
#[test]
fn small_reference_study_is_unchanged() {
    let route = route();
    let adv = study::reference_advisories(&route, 10).unwrap();
    let cfg = StudyConfigRaw {
        participants: 6,
        bad_runs: 2,
        ..StudyConfigRaw::default()
    }
    .check()
    .unwrap();
    let s = study::generate(&route, &adv, &cfg, 1).unwrap();
    assert_eq!(s.runs.len(), 10);
    assert_eq!(
        fingerprint(&s),
        0xff9b_6dba_1dcd_5ce3,
        "{:#018x}",
        fingerprint(&s)
    );
}
