//! Every figure renders to a PNG of the requested size that decodes and is not blank, with text
//! drawn in the title band, and to an SVG carrying the title in the vendored font family; bad
//! inputs are refused with typed errors; the same input gives the same bytes.

use metrics::figure::{
    Curve, FONT_FAMILY, Panel, Parameter, RunSeries, Sample, Trajectory, Xy, cohort_speed_figure,
    cohort_speed_figure_for, curves_figure, histogram_comparison, horizon_rmse_figure,
    panels_figure, parameter_distributions, prediction_figure, run_figure, scatter_figure,
    speed_limit_steps, strip_figure,
};
use metrics::{Bins, Figure, FigureSize, MetricsError};
use traces::{Channels, Phase, RouteSpec, Run, RunRules, ZoneSpec};

/// Width and height from the PNG's IHDR chunk, after checking the signature.
fn png_size(png: &[u8]) -> (u32, u32) {
    assert!(png.len() > 33, "PNG too short");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&png[12..16], b"IHDR", "first chunk is IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&png[16..20]), be(&png[20..24]))
}

/// The contents of every `<text>` element of an SVG, trimmed (plotters puts them on a line of
/// their own).
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim().to_owned())
        })
        .collect()
}

/// True when some `<text>` element of the SVG reads exactly `s`.
fn has_text(svg: &str, s: &str) -> bool {
    svg_texts(svg).iter().any(|t| t == s)
}

/// Checks a rendered figure: PNG size from the header and from decoding, enough ink, text in
/// the title band, and the SVG's title text and font.
fn assert_figure(fig: &Figure, title: &str, size: FigureSize) {
    assert_eq!(png_size(&fig.png), (size.width(), size.height()));
    let img = image::load_from_memory_with_format(&fig.png, image::ImageFormat::Png)
        .expect("PNG decodes")
        .to_rgb8();
    assert_eq!(img.dimensions(), (size.width(), size.height()));
    let ink = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    let share = ink as f64 / f64::from(size.width() * size.height());
    assert!(share > 0.02, "only {:.3} % of pixels drawn", 100.0 * share);
    // The title is centred in the top ~40 px: dark glyph pixels must be there.
    let dark_in_title = (0..40)
        .flat_map(|y| (size.width() / 4..3 * size.width() / 4).map(move |x| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 100))
        .count();
    assert!(
        dark_in_title > 50,
        "title text missing ({dark_in_title} dark px)"
    );
    assert!(fig.svg.starts_with("<svg"), "SVG document");
    assert!(has_text(&fig.svg, title), "SVG title text");
    assert!(fig.svg.contains(FONT_FAMILY), "SVG font family");
}

/// Channels of a synthetic drive.
struct Drive {
    t: Vec<f64>,
    v: Vec<f64>,
    v_ref: Vec<f64>,
    err: Vec<f64>,
    limit: Vec<f64>,
}

/// A 100 s drive at 10 Hz with an advisory and a limit.
fn drive() -> Drive {
    let t: Vec<f64> = (0..1000).map(|i| f64::from(i) * 0.1).collect();
    let v_ref: Vec<f64> = t.iter().map(|&t| (t * 0.5).min(12.0)).collect();
    let v: Vec<f64> = t
        .iter()
        .zip(&v_ref)
        .map(|(&t, &r)| (r + 0.8 * (0.2 * t).sin()).max(0.0))
        .collect();
    let err: Vec<f64> = v.iter().zip(&v_ref).map(|(v, r)| v - r).collect();
    let limit = vec![13.4; t.len()];
    Drive {
        t,
        v,
        v_ref,
        err,
        limit,
    }
}

#[test]
fn run_figure_renders() {
    let Drive {
        t,
        v,
        v_ref,
        err,
        limit,
    } = drive();
    let data = RunSeries {
        t_s: &t,
        v_mps: &v,
        v_ref_mps: &v_ref,
        err_mps: &err,
        v_limit_mps: Some(&limit),
    };
    let size = FigureSize::new(900, 520).unwrap();
    let fig = run_figure("Run r01", &data, size).unwrap();
    assert_figure(&fig, "Run r01", size);
    assert!(has_text(&fig.svg, "tracking error"));
    // Determinism: same data, same bytes.
    assert_eq!(run_figure("Run r01", &data, size).unwrap(), fig);

    let short = RunSeries {
        err_mps: &err[1..],
        ..data
    };
    assert!(matches!(
        run_figure("x", &short, size),
        Err(MetricsError::LengthMismatch {
            left: 1000,
            right: 999,
            ..
        })
    ));
    let mut bad = v.clone();
    bad[7] = f64::NAN;
    let nan = RunSeries {
        v_mps: &bad,
        ..data
    };
    assert!(matches!(
        run_figure("x", &nan, size),
        Err(MetricsError::NotFinite { index: 7, .. })
    ));
    let empty = RunSeries {
        t_s: &[],
        v_mps: &[],
        v_ref_mps: &[],
        err_mps: &[],
        v_limit_mps: None,
    };
    assert!(matches!(
        run_figure("x", &empty, size),
        Err(MetricsError::Empty { .. })
    ));
}

/// A valid 70 s run on a 2-zone route, built through `traces`.
fn run(id: &str, speed: f64) -> Run {
    let n = 71;
    let mut c = Channels::with_capacity(n);
    for i in 0..n {
        let t = i as f64;
        let v = speed + (0.3 * t).sin();
        c.t_s.push(t);
        c.x_m.push(speed * t);
        c.v_mps.push(v);
        c.a_mps2.push(0.3 * (0.3 * t).cos());
        c.v_ref_mps.push(speed);
        c.v_limit_mps.push(13.4);
        c.d_tl_m.push(None);
        c.tl_phase.push(Phase::None);
        c.err_mps.push(v - speed);
    }
    Run::new(id, "d1", c, &RunRules::default()).unwrap()
}

#[test]
fn cohort_figure_renders_from_runs_and_route() {
    let route = RouteSpec {
        name: "test".into(),
        length_m: 1000.0,
        zones: vec![
            ZoneSpec {
                start_m: 0.0,
                end_m: 400.0,
                limit_mps: Some(11.2),
                limit_mph: None,
            },
            ZoneSpec {
                start_m: 400.0,
                end_m: 1000.0,
                limit_mps: Some(15.6),
                limit_mph: None,
            },
        ],
        stop_signs: vec![],
        signals: vec![],
    }
    .check()
    .unwrap();
    let (x, v) = speed_limit_steps(&route);
    assert_eq!(x, vec![0.0, 400.0, 400.0, 1000.0]);
    assert_eq!(v, vec![11.2, 11.2, 15.6, 15.6]);

    let runs: Vec<Run> = (0..12)
        .map(|i| run(&format!("r{i}"), 9.0 + 0.4 * f64::from(i)))
        .collect();
    let size = FigureSize::DEFAULT;
    let fig = cohort_speed_figure_for("Cohort", &runs, &route, size).unwrap();
    assert_figure(&fig, "Cohort", size);
    assert!(fig.svg.contains("runs (n = 12)"));

    assert!(matches!(
        cohort_speed_figure("Cohort", &[], Xy::new(&x, &v), size),
        Err(MetricsError::Empty { .. })
    ));
    let curve = Xy::position_speed(&runs[0]);
    assert!(matches!(
        cohort_speed_figure("Cohort", &[curve], Xy::new(&x, &v[..3]), size),
        Err(MetricsError::LengthMismatch { .. })
    ));
}

#[test]
fn parameter_grid_renders() {
    let a: Vec<f64> = (0..40).map(|i| 1.0 + (f64::from(i) * 0.7).sin()).collect();
    let b: Vec<f64> = (0..40).map(|i| 0.2 * f64::from(i % 9)).collect();
    let c = vec![3.0; 40]; // constant: one filled bin, must still render
    let params = [
        Parameter {
            name: "a_max",
            unit: "m/s²",
            values: &a,
        },
        Parameter {
            name: "δ",
            unit: "-",
            values: &b,
        },
        Parameter {
            name: "offset",
            unit: "m/s",
            values: &c,
        },
    ];
    let size = FigureSize::DEFAULT;
    let fig = parameter_distributions("EDM parameters", &params, 10, size).unwrap();
    assert_figure(&fig, "EDM parameters", size);
    assert!(has_text(&fig.svg, "a_max (m/s²)") && has_text(&fig.svg, "δ"));
    assert!(fig.svg.contains("n = 40"));

    assert!(parameter_distributions("p", &[], 10, size).is_err());
    assert!(matches!(
        parameter_distributions("p", &params, 0, size),
        Err(MetricsError::Invalid { field: "bins", .. })
    ));
    let nan = [1.0, f64::NAN];
    let bad = [Parameter {
        name: "x",
        unit: "s",
        values: &nan,
    }];
    assert!(matches!(
        parameter_distributions("p", &bad, 5, size),
        Err(MetricsError::NotFinite { index: 1, .. })
    ));
}

#[test]
fn prediction_figure_renders() {
    let Drive {
        t, v, v_ref, err, ..
    } = drive();
    let v_l: Vec<f64> = v.iter().map(|x| x + 0.3).collect();
    let e_l: Vec<f64> = err.iter().map(|x| x + 0.3).collect();
    let v_e: Vec<f64> = v_ref.clone();
    let e_e = vec![0.0; t.len()];
    let data = Trajectory {
        name: "data",
        t_s: &t,
        v_mps: &v,
        err_mps: &err,
    };
    let preds = [
        // The LSTM starts after its 30 s history: its own, shorter time axis.
        Trajectory {
            name: "LSTM",
            t_s: &t[300..],
            v_mps: &v_l[300..],
            err_mps: &e_l[300..],
        },
        Trajectory {
            name: "EDM",
            t_s: &t,
            v_mps: &v_e,
            err_mps: &e_e,
        },
    ];
    let size = FigureSize::DEFAULT;
    let fig = prediction_figure(
        "Predictions",
        &data,
        Some(Xy::new(&t, &v_ref)),
        &preds,
        size,
    )
    .unwrap();
    assert_figure(&fig, "Predictions", size);
    for name in ["data", "LSTM", "EDM", "advisory"] {
        assert!(has_text(&fig.svg, name), "legend entry {name}");
    }
    // Data alone is a valid figure too.
    assert_figure(
        &prediction_figure("Data only", &data, None, &[], size).unwrap(),
        "Data only",
        size,
    );
    let broken = [Trajectory {
        name: "EDM",
        t_s: &t,
        v_mps: &v_e[1..],
        err_mps: &e_e,
    }];
    assert!(matches!(
        prediction_figure("p", &data, None, &broken, size),
        Err(MetricsError::LengthMismatch { ref what, .. }) if what.contains("EDM")
    ));
}

#[test]
fn histogram_comparison_renders() {
    let data: Vec<f64> = (0..500)
        .map(|i| (f64::from(i) * 0.37).sin() * 3.0)
        .collect();
    let lstm: Vec<f64> = data.iter().map(|x| x * 0.9 + 0.1).collect();
    let edm: Vec<f64> = data.iter().map(|x| x * 1.3 - 0.5).collect();
    let bins = Bins::uniform(-4.0, 4.0, 32).unwrap();
    let samples = [
        Sample::new("data", &data),
        Sample::new("LSTM", &lstm),
        Sample::new("EDM", &edm),
    ];
    let size = FigureSize::DEFAULT;
    let fig =
        histogram_comparison("Tracking error", "v − v_ref (m/s)", &samples, &bins, size).unwrap();
    assert_figure(&fig, "Tracking error", size);
    // EDM spans ±3.9 − 0.5: some of it falls below −4 and the legend says so.
    assert!(fig.svg.contains("EDM: mean") && fig.svg.contains("outside)"));

    assert!(histogram_comparison("h", "x", &[], &bins, size).is_err());
    let bad = [Sample::new("data", &[])];
    assert!(matches!(
        histogram_comparison("h", "x", &bad, &bins, size),
        Err(MetricsError::Empty { .. })
    ));
}

#[test]
fn horizon_bars_render() {
    let lstm = [0.5, 0.8, 1.1, 1.3, 1.6];
    let edm = [2.0, 2.1, 2.2, 2.4, 2.5];
    let models = [Sample::new("LSTM", &lstm), Sample::new("EDM", &edm)];
    let size = FigureSize::DEFAULT;
    let fig =
        horizon_rmse_figure("RMSE per lead time", "speed RMSE (m/s)", 1.0, &models, size).unwrap();
    assert_figure(&fig, "RMSE per lead time", size);
    assert!(has_text(&fig.svg, "2.50"), "bar value label");

    let short = [Sample::new("LSTM", &lstm), Sample::new("EDM", &edm[..4])];
    assert!(matches!(
        horizon_rmse_figure("h", "y", 1.0, &short, size),
        Err(MetricsError::LengthMismatch {
            left: 4,
            right: 5,
            ..
        })
    ));
    assert!(horizon_rmse_figure("h", "y", 0.0, &models, size).is_err());
    let negative = [Sample::new("LSTM", &[-1.0])];
    assert!(horizon_rmse_figure("h", "y", 1.0, &negative, size).is_err());
    assert!(horizon_rmse_figure("h", "y", 1.0, &[], size).is_err());
}

#[test]
fn curves_render_with_a_legend_and_refuse_bad_input() {
    let x: Vec<f64> = (0..200).map(|i| i as f64 * 10.0).collect();
    let rec: Vec<f64> = x.iter().map(|x| 1e-4 * x).collect();
    let adv: Vec<f64> = x.iter().map(|x| 0.8e-4 * x).collect();
    let curves = [
        Curve::new("recorded", Xy::new(&x, &rec)),
        Curve::new("advisory driven exactly", Xy::new(&x, &adv)),
    ];
    let size = FigureSize::DEFAULT;
    let title = "Cumulative energy over position";
    let fig = curves_figure(title, "position (m)", "energy (kWh)", &curves, size).unwrap();
    assert_figure(&fig, title, size);
    assert!(
        has_text(&fig.svg, "advisory driven exactly"),
        "legend entry"
    );
    assert!(has_text(&fig.svg, "energy (kWh)"), "axis description");
    let again = curves_figure(title, "position (m)", "energy (kWh)", &curves, size).unwrap();
    assert_eq!(fig, again, "same input, same bytes");

    assert!(matches!(
        curves_figure("c", "x", "y", &[], size),
        Err(MetricsError::Empty { .. })
    ));
    let short = [Curve::new("r", Xy::new(&x, &rec[..10]))];
    assert!(matches!(
        curves_figure("c", "x", "y", &short, size),
        Err(MetricsError::LengthMismatch {
            left: 200,
            right: 10,
            ..
        })
    ));
    let nan = [f64::NAN; 200];
    assert!(curves_figure("c", "x", "y", &[Curve::new("r", Xy::new(&x, &nan))], size).is_err());
}

#[test]
fn panels_render_in_a_grid_with_one_legend_and_refuse_bad_input() {
    let t: Vec<f64> = (0..300).map(f64::from).collect();
    let x: Vec<f64> = t.iter().map(|t| 12.0 * t).collect();
    let rec: Vec<f64> = t.iter().map(|t| 12.0 + (t / 20.0).sin()).collect();
    let model: Vec<f64> = t.iter().map(|t| 12.0 + 0.8 * (t / 20.0).sin()).collect();
    let by_t = [
        Curve::new("data", Xy::new(&t, &rec)),
        Curve::new("EDM", Xy::new(&t, &model)),
    ];
    let by_x = [
        Curve::new("data", Xy::new(&x, &rec)),
        Curve::new("EDM", Xy::new(&x, &model)),
    ];
    let panel = |caption, x_desc, curves| Panel {
        caption,
        x_desc,
        y_desc: "speed (m/s)",
        curves,
    };
    let panels = [
        panel("r1: over time", "time (s)", &by_t[..]),
        panel("r1: over position", "position (m)", &by_x[..]),
        panel("r2: over time", "time (s)", &by_t[..]),
        panel("r2: over position", "position (m)", &by_x[..]),
    ];
    let size = FigureSize::new(1600, 900).unwrap();
    let title = "Closed loop: every run";
    let fig = panels_figure(title, 2, &panels, size).unwrap();
    assert_figure(&fig, title, size);
    for caption in ["r1: over time", "r2: over position"] {
        assert!(has_text(&fig.svg, caption), "{caption}");
    }
    // One legend for all panels: each name once.
    let edm = svg_texts(&fig.svg).iter().filter(|t| *t == "EDM").count();
    assert_eq!(edm, 1, "legend entries");
    assert_eq!(
        fig,
        panels_figure(title, 2, &panels, size).unwrap(),
        "same bytes"
    );

    assert!(matches!(
        panels_figure("p", 2, &[], size),
        Err(MetricsError::Empty { .. })
    ));
    assert!(matches!(
        panels_figure("p", 0, &panels, size),
        Err(MetricsError::Invalid {
            field: "columns",
            ..
        })
    ));
    let other = [
        Curve::new("data", Xy::new(&t, &rec)),
        Curve::new("IDM", Xy::new(&t, &model)),
    ];
    let mixed = [panels[0], panel("r2", "time (s)", &other[..])];
    assert!(matches!(
        panels_figure("p", 2, &mixed, size),
        Err(MetricsError::Invalid {
            field: "panels",
            ..
        })
    ));
    let short = [Curve::new("data", Xy::new(&t, &rec[..10]))];
    assert!(matches!(
        panels_figure("p", 1, &[panel("r", "t", &short[..])], size),
        Err(MetricsError::LengthMismatch { .. })
    ));
}

#[test]
fn scatter_renders_each_group_in_the_legend_and_refuses_bad_input() {
    let (t1, e1) = ([571.6, 580.2, 566.0], [9.32, 9.40, 9.25]);
    let (t2, e2) = ([583.8, 590.1, 579.4], [8.95, 9.01, 8.90]);
    let groups = [
        Curve::new("edm:moderate", Xy::new(&t1, &e1)),
        Curve::new("eco", Xy::new(&t2, &e2)),
    ];
    let size = FigureSize::DEFAULT;
    let title = "Energy against travel time, held-out drivers";
    let fig = scatter_figure(
        title,
        "travel time (s)",
        "energy (kWh/100 km)",
        &groups,
        size,
    )
    .unwrap();
    assert_figure(&fig, title, size);
    assert!(has_text(&fig.svg, "edm:moderate"), "legend entry");
    assert!(has_text(&fig.svg, "eco"), "legend entry");
    assert!(has_text(&fig.svg, "travel time (s)"), "axis description");
    let again = scatter_figure(
        title,
        "travel time (s)",
        "energy (kWh/100 km)",
        &groups,
        size,
    )
    .unwrap();
    assert_eq!(fig, again, "same input, same bytes");

    assert!(matches!(
        scatter_figure("s", "x", "y", &[], size),
        Err(MetricsError::Empty { .. })
    ));
    let short = [Curve::new("r", Xy::new(&t1, &e1[..2]))];
    assert!(matches!(
        scatter_figure("s", "x", "y", &short, size),
        Err(MetricsError::LengthMismatch {
            left: 3,
            right: 2,
            ..
        })
    ));
    let nan = [f64::NAN; 3];
    assert!(scatter_figure("s", "x", "y", &[Curve::new("r", Xy::new(&t1, &nan))], size).is_err());
}

#[test]
fn strip_chart_names_its_groups_and_refuses_empty_ones() {
    let (a, b) = ([4.0, 6.5, -1.0], [12.0]);
    let groups = [Sample::new("p01", &a), Sample::new("p02", &b)];
    let size = FigureSize::DEFAULT;
    let title = "Energy lost to imperfect following";
    let fig = strip_figure(title, "energy lost (%)", &groups, size).unwrap();
    assert_figure(&fig, title, size);
    for s in ["p01", "p02", "one run", "mean"] {
        assert!(has_text(&fig.svg, s), "{s}");
    }
    assert!(matches!(
        strip_figure("s", "y", &[], size),
        Err(MetricsError::Empty { .. })
    ));
    let empty = [Sample::new("p01", &a), Sample::new("p03", &[])];
    assert!(matches!(
        strip_figure("s", "y", &empty, size),
        Err(MetricsError::Empty { .. })
    ));
}

#[test]
fn sizes_are_validated() {
    assert_eq!(FigureSize::default(), FigureSize::new(1200, 700).unwrap());
    assert!(matches!(
        FigureSize::new(100, 700),
        Err(MetricsError::Invalid { field: "width", .. })
    ));
    assert!(FigureSize::new(1200, 5000).is_err());
}

#[test]
fn band_figure_renders_and_refuses_crossed_bands() {
    use metrics::figure::{Band, band_figure};
    let t: Vec<f64> = (0..60).map(f64::from).collect();
    let actual: Vec<f64> = t.iter().map(|x| 10.0 + (x / 8.0).sin()).collect();
    let center: Vec<f64> = t.iter().map(|x| 10.0 + (x / 9.0).sin()).collect();
    let lo90: Vec<f64> = center.iter().map(|c| c - 1.5).collect();
    let hi90: Vec<f64> = center.iter().map(|c| c + 1.5).collect();
    let lo50: Vec<f64> = center.iter().map(|c| c - 0.5).collect();
    let hi50: Vec<f64> = center.iter().map(|c| c + 0.5).collect();
    let bands = [
        Band {
            name: "90 %",
            lo: &lo90,
            hi: &hi90,
        },
        Band {
            name: "50 %",
            lo: &lo50,
            hi: &hi50,
        },
    ];
    let size = FigureSize::DEFAULT;
    let title = "Bands";
    let f = band_figure(title, ["t", "v"], &t, &actual, &center, &bands, size).unwrap();
    assert_figure(&f, title, size);
    let again = band_figure(title, ["t", "v"], &t, &actual, &center, &bands, size).unwrap();
    assert_eq!(f.png, again.png);
    // Crossed ends, and a band shorter than the times.
    let crossed = [Band {
        name: "bad",
        lo: &hi50,
        hi: &lo50,
    }];
    assert!(matches!(
        band_figure(title, ["t", "v"], &t, &actual, &center, &crossed, size),
        Err(MetricsError::Invalid { field: "band", .. })
    ));
    let short = [Band {
        name: "short",
        lo: &lo50[..10],
        hi: &hi50[..10],
    }];
    assert!(band_figure(title, ["t", "v"], &t, &actual, &center, &short, size).is_err());
}
