//! The study's outputs: CSV, JSON, a Markdown table, and the
//! error-vs-time chart (PNG and SVG, plotters).

use crate::bench::{BenchReport, BenchRow};
use avis_pipeline::file_error::{FileError, write_file};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The chart's font (DejaVu Sans, `fixtures/fonts`), registered once.
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../fixtures/fonts/DejaVuSans.ttf");
        // A font plotters cannot parse would leave the chart without text, not fail it.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// A CSV field of five decimals, empty where the value was not measured.
fn csv_number(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.5}")).unwrap_or_default()
}

/// One line per run, stage times as columns.
pub fn csv(r: &BenchReport) -> String {
    let mut stages: Vec<&String> = r.rows.iter().flat_map(|row| row.stage_s.keys()).collect();
    stages.sort();
    stages.dedup();
    let mut s = String::from("sweep,value,total_s,warm_s,peak_rss_mib,rel_rmse_all,p50_all,p90_all,p99_all,");
    s +=
        "rel_rmse_geometry,p50_geometry,p90_geometry,p99_geometry,bias_all,bias_geometry,flip_all,flip_geometry,spread";
    for st in &stages {
        s += &format!(",{st}_s");
    }
    s.push('\n');
    for row in &r.rows {
        let (a, g) = (&row.all, &row.geometry);
        s += &format!(
            "{},{},{:.4},{:.4},{:.1},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{},{},{:.5},{:.5},{:.3}",
            row.sweep,
            row.value,
            row.total_s,
            row.warm_s,
            row.peak_rss_mib,
            a.rel_rmse,
            a.p50,
            a.p90,
            a.p99,
            g.rel_rmse,
            g.p50,
            g.p90,
            g.p99,
            csv_number(a.bias),
            csv_number(g.bias),
            row.flip,
            row.flip_geometry,
            row.spread
        );
        for st in &stages {
            s += &format!(",{:.4}", row.stage_s.get(*st).copied().unwrap_or(0.0));
        }
        s.push('\n');
    }
    s
}

/// The Markdown table of docs/accuracy.md: one row per run.
pub fn markdown(r: &BenchReport) -> String {
    let mut s = format!(
        "{} at {}×{}; reference {} spp (own noise {:.4}){}; {}.\n\n",
        r.scene,
        r.width,
        r.height,
        r.reference_spp,
        r.reference_noise,
        if r.repeat > 1 { format!("; times are each stage's fastest of {} runs", r.repeat) } else { String::new() },
        if r.metric == "rms" {
            "rel. RMSE divided by the reference's RMS (a report from before ARCHITECTURE §8's metric: it reads about 0.7 × §8's)"
        } else {
            "rel. RMSE as ARCHITECTURE §8 (divided by the reference's mean)"
        }
    );
    if !r.contributions.is_empty() {
        s += "| approximation alone (default preset) | rel. RMSE, geometry | bias, geometry | rel. RMSE, all |\n|---|---|---|---|\n";
        for c in &r.contributions {
            s += &format!(
                "| {} | {:.4} | {} | {:.4} |\n",
                c.stage,
                c.geometry.rel_rmse,
                c.geometry.bias_text(),
                c.all.rel_rmse
            );
        }
        s.push('\n');
    }
    s += "| run | total (s) | warm (s) | rel. RMSE, geometry | p50 / p90 / p99 | bias, geometry | ꟻLIP, geometry | rel. RMSE, all | peak MiB | slowest stages (s) |\n";
    s += "|---|---|---|---|---|---|---|---|---|---|\n";
    for row in &r.rows {
        let mut st: Vec<(&String, &f64)> = row.stage_s.iter().collect();
        st.sort_by(|a, b| b.1.total_cmp(a.1));
        let top: Vec<String> = st.iter().take(3).map(|(k, v)| format!("{k} {v:.2}")).collect();
        let g = &row.geometry;
        s += &format!(
            "| {} = {} | {:.2} | {:.2} | {:.4} | {:.3} / {:.3} / {:.3} | {} | {:.4} | {:.4} | {:.0} | {} |\n",
            row.sweep,
            row.value,
            row.total_s,
            row.warm_s,
            g.rel_rmse,
            g.p50,
            g.p90,
            g.p99,
            g.bias_text(),
            row.flip_geometry,
            row.all.rel_rmse,
            row.peak_rss_mib,
            top.join(", ")
        );
    }
    if let Some(v) = &r.mitsuba {
        s += "\nAgainst Mitsuba 3: ";
        s += &super::versus::markdown(v);
    }
    s
}

/// Mitsuba's renders, one line each (`mitsuba.csv`).
fn mitsuba_csv(v: &super::versus::Versus) -> String {
    let mut s =
        String::from("frame,sampler,spp,seconds,rel_rmse_all,bias_all,outliers_all,rel_rmse_geometry,bias_geometry\n");
    for p in &v.points {
        s += &format!(
            "{},{},{},{:.4},{:.5},{},{},{:.5},{}\n",
            p.frame,
            p.sampler,
            p.spp,
            p.seconds,
            p.all.rel_rmse,
            csv_number(p.all.bias),
            p.all.outliers.map(|n| n.to_string()).unwrap_or_default(),
            p.geometry.rel_rmse,
            csv_number(p.geometry.bias)
        );
    }
    s
}

/// The chart of the presets against Mitsuba's curves: time (log) against
/// error over all pixels (log), both whole processes.
fn draw_mitsuba<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    r: &BenchReport,
    v: &super::versus::Versus,
) -> Result<(), ReportError>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| ReportError::Chart(x.to_string());
    root.fill(&WHITE).map_err(e)?;
    // An animation's chart shows the first compared frame's curves (the
    // table has every frame's figures).
    let first = v.frames.first().copied().unwrap_or(0);
    let points: Vec<&super::versus::MitsubaPoint> = v.points.iter().filter(|p| p.frame == first).collect();
    let ran: Vec<&super::versus::PresetVersus> = v.presets.iter().filter(|p| p.failed.is_none()).collect();
    let times = points.iter().map(|p| p.seconds).chain(ran.iter().map(|p| p.avis_s));
    let errors = points.iter().map(|p| p.all.rel_rmse).chain(ran.iter().map(|p| p.all.rel_rmse));
    let (tmin, tmax) = times.fold((f64::INFINITY, 0.0f64), |(a, b), t| (a.min(t), b.max(t)));
    let (emin, emax) = errors.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{}: avis against Mitsuba 3 ({})", r.scene.rsplit('/').next().unwrap_or(&r.scene), v.variant),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (tmin.max(1e-3) * 0.8..tmax * 1.25).log_scale(),
            (emin.max(1e-5) * 0.8..emax * 1.25).log_scale(),
        )
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("wall time per image, whole process (s)")
        .y_desc("relative RMSE, all pixels")
        .label_style(("sans-serif", 14))
        .x_labels(40)
        .y_labels(40)
        .x_max_light_lines(1)
        .y_max_light_lines(1)
        .x_label_formatter(&one_two_five)
        .y_label_formatter(&one_two_five)
        .draw()
        .map_err(e)?;
    let colours = [RGBColor(0, 140, 60), RGBColor(230, 120, 0), RGBColor(140, 0, 140)];
    let samplers: Vec<&String> = {
        let mut s: Vec<&String> = points.iter().map(|p| &p.sampler).collect();
        s.dedup();
        s
    };
    for (k, sampler) in samplers.iter().enumerate() {
        let colour = colours[k % colours.len()];
        let curve: Vec<(f64, f64)> =
            points.iter().filter(|p| &p.sampler == *sampler).map(|p| (p.seconds, p.all.rel_rmse)).collect();
        chart
            .draw_series(LineSeries::new(curve.clone(), colour.stroke_width(2)))
            .map_err(e)?
            .label(format!("Mitsuba, {sampler}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2)));
        chart.draw_series(curve.into_iter().map(|p| Circle::new(p, 3, colour.filled()))).map_err(e)?;
    }
    chart
        .draw_series(v.presets.iter().filter(|p| p.failed.is_none()).map(|p| {
            EmptyElement::at((p.avis_s, p.all.rel_rmse))
                + Circle::new((0, 0), 6, BLUE.filled())
                + Text::new(p.preset.clone(), (8, -14), ("sans-serif", 14))
        }))
        .map_err(e)?
        .label("avis presets")
        .legend(|(x, y)| Circle::new((x + 8, y), 5, BLUE.filled()));
    legend(&mut chart).map_err(e)?;
    root.present().map_err(e)
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, r: &BenchReport) -> Result<(), ReportError>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| ReportError::Chart(x.to_string());
    root.fill(&WHITE).map_err(e)?;
    let (tmin, tmax) =
        r.rows.iter().fold((f64::INFINITY, 0.0f64), |(a, b), row| (a.min(row.total_s), b.max(row.total_s)));
    let emax = r.rows.iter().map(|row| row.geometry.rel_rmse).fold(r.reference_noise, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{}: error vs time", r.scene.rsplit('/').next().unwrap_or(&r.scene)), ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((tmin.max(1e-3) * 0.8..tmax * 1.25).log_scale(), 0.0..emax * 1.15)
        .map_err(e)?;
    // A log axis gets a label and light lines at every 1–9 × 10ᵏ: past a
    // decade or two the labels ran into one another ("9.010.0"); only
    // 1, 2 and 5 × 10ᵏ are written.
    chart
        .configure_mesh()
        .x_desc("wall time per frame, cold (s)")
        .y_desc("relative RMSE, geometry pixels")
        .label_style(("sans-serif", 14))
        .x_labels(40)
        .x_max_light_lines(1)
        .y_max_light_lines(1)
        .x_label_formatter(&one_two_five)
        .draw()
        .map_err(e)?;
    let presets: Vec<(f64, f64)> =
        r.rows.iter().filter(|row| row.sweep == "preset").map(|row| (row.total_s, row.geometry.rel_rmse)).collect();
    chart
        .draw_series(LineSeries::new(presets.clone(), BLUE.stroke_width(2)))
        .map_err(e)?
        .label("presets")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE.stroke_width(2)));
    // Labels are placed presets first, then the knobs farthest from the
    // default preset first; a label that would overlap one already placed
    // is left off (its point stays; the CSV and the table name every run).
    let mut placed = Labels::default();
    let at: Vec<(i32, i32)> =
        r.rows.iter().map(|row| chart.backend_coord(&(row.total_s, row.geometry.rel_rmse))).collect();
    let mut label = vec![String::new(); r.rows.len()];
    let is_preset = |i: &usize| r.rows[*i].sweep == "preset";
    for i in (0..r.rows.len()).filter(is_preset) {
        if placed.try_place(at[i], (7, -14), r.rows[i].value.len(), 14) {
            label[i] = r.rows[i].value.clone();
        }
    }
    let default = (0..r.rows.len()).find(|i| is_preset(i) && r.rows[*i].value == "default").map(|i| at[i]);
    let far = |i: &usize| {
        let (p, d) = (at[*i], default.unwrap_or((0, 0)));
        (p.0 - d.0).pow(2) + (p.1 - d.1).pow(2)
    };
    let mut knobs: Vec<usize> = (0..r.rows.len()).filter(|i| !is_preset(i)).collect();
    knobs.sort_by_key(|i| std::cmp::Reverse(far(i)));
    for i in knobs {
        let text = format!("{}={}", r.rows[i].sweep, r.rows[i].value);
        if placed.try_place(at[i], (6, 4), text.len(), 11) {
            label[i] = text;
        }
    }
    chart
        .draw_series(r.rows.iter().zip(&label).filter(|(row, _)| row.sweep == "preset").map(|(row, text)| {
            EmptyElement::at((row.total_s, row.geometry.rel_rmse))
                + Circle::new((0, 0), 5, BLUE.filled())
                + Text::new(text.clone(), (7, -14), ("sans-serif", 14))
        }))
        .map_err(e)?;
    let knob_labels: Vec<(&BenchRow, &String)> =
        r.rows.iter().zip(&label).filter(|(row, _)| row.sweep != "preset").collect();
    let swept = !knob_labels.is_empty();
    let knob_series = chart
        .draw_series(knob_labels.into_iter().map(|(row, text)| {
            EmptyElement::at((row.total_s, row.geometry.rel_rmse))
                + Cross::new((0, 0), 4, RED.stroke_width(2))
                + Text::new(text.clone(), (6, 4), ("sans-serif", 11).into_font().color(&RGBColor(120, 0, 0)))
        }))
        .map_err(e)?;
    // A presets-only study has no knob to name in the legend.
    if swept {
        knob_series.label("knob swept from default").legend(|(x, y)| Cross::new((x + 8, y), 4, RED.stroke_width(2)));
    }
    let noise = r.reference_noise;
    chart
        .draw_series(LineSeries::new(vec![(tmin.max(1e-3) * 0.8, noise), (tmax * 1.25, noise)], BLACK.stroke_width(1)))
        .map_err(e)?
        .label("reference's own noise")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
    legend(&mut chart).map_err(e)?;
    root.present().map_err(e)
}

/// The charts' legend: upper right, on a light box.
fn legend<'a, DB: DrawingBackend + 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
}

/// An axis value's label if it is 1, 2 or 5 × 10ᵏ, else none.
fn one_two_five(x: &f64) -> String {
    if *x <= 0.0 || !x.is_finite() {
        return String::new();
    }
    let decade = 10f64.powf(x.log10().floor());
    let m = x / decade;
    if [1.0, 2.0, 5.0, 10.0].iter().any(|k| (m - k).abs() < 1e-6 * k) {
        let v = (x * 1e6).round() / 1e6;
        format!("{v}")
    } else {
        String::new()
    }
}

/// The chart's label boxes placed so far (pixels), so that a label is
/// drawn only where it overlaps none of them.
#[derive(Default)]
struct Labels {
    boxes: Vec<(i32, i32, i32, i32)>,
}

impl Labels {
    /// Places a label of `chars` characters at `size` px, offset by
    /// `offset` from the point at `at`, unless it would overlap a placed
    /// one; says whether it was placed. The width is estimated at 0.6 em a
    /// character (the sans-serif face's digits and lower case).
    fn try_place(&mut self, at: (i32, i32), offset: (i32, i32), chars: usize, size: i32) -> bool {
        let (x0, y0) = (at.0 + offset.0, at.1 + offset.1);
        let b = (x0, y0, x0 + (chars as i32 * size * 3) / 5, y0 + size);
        if self.boxes.iter().any(|o| b.0 < o.2 && o.0 < b.2 && b.1 < o.3 && o.1 < b.3) {
            return false;
        }
        self.boxes.push(b);
        true
    }
}

/// What reading or writing a bench report can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// No `bench.json` in the directory.
    #[error("{}: {source} (write one with `avis bench -o {}`)", path.display(), dir.display())]
    Missing {
        /// The file looked for.
        path: PathBuf,
        /// Its directory.
        dir: PathBuf,
        /// Why it could not be read.
        source: std::io::Error,
    },
    /// A file that is not a report of this avis.
    #[error("{}: not a bench report of this avis ({source}); re-run `avis bench`", path.display())]
    NotAReport {
        /// The file.
        path: PathBuf,
        /// The parser's reason.
        source: serde_json::Error,
    },
    /// A chart could not be drawn.
    #[error("cannot draw the chart: {0}")]
    Chart(String),
    /// A file could not be written.
    #[error(transparent)]
    File(#[from] FileError),
}

/// The report in `dir/bench.json` (as [`write_all`] wrote it), so that
/// the tables and the chart can be drawn again without re-running.
pub fn read(dir: &Path) -> Result<BenchReport, ReportError> {
    let path = dir.join("bench.json");
    let text = std::fs::read_to_string(&path).map_err(|source| ReportError::Missing {
        path: path.clone(),
        dir: dir.into(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ReportError::NotAReport { path, source })
}

/// Writes `bench.csv`, `bench.json`, `bench.md`, `bench.png` and `bench.svg`
/// into `dir`, and with a Mitsuba comparison `mitsuba.csv`, `mitsuba.png`
/// and `mitsuba.svg`.
pub fn write_all(r: &BenchReport, dir: &Path) -> Result<(), ReportError> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| FileError::io(dir, e))?;
    let put = |name: &str, bytes: &[u8]| write_file(&dir.join(name), bytes);
    put("bench.csv", csv(r).as_bytes())?;
    put("bench.json", to_json(r)?.as_bytes())?;
    put("bench.md", markdown(r).as_bytes())?;
    if !r.rows.is_empty() {
        let png = dir.join("bench.png");
        draw(BitMapBackend::new(&png, (960, 600)).into_drawing_area(), r).map_err(|e| in_file(e, &png))?;
        let svg = dir.join("bench.svg");
        draw(SVGBackend::new(&svg, (960, 600)).into_drawing_area(), r).map_err(|e| in_file(e, &svg))?;
    }
    if let Some(v) = r.mitsuba.as_ref().filter(|v| !v.points.is_empty()) {
        put("mitsuba.csv", mitsuba_csv(v).as_bytes())?;
        let png = dir.join("mitsuba.png");
        draw_mitsuba(BitMapBackend::new(&png, (960, 600)).into_drawing_area(), r, v).map_err(|e| in_file(e, &png))?;
        let svg = dir.join("mitsuba.svg");
        draw_mitsuba(SVGBackend::new(&svg, (960, 600)).into_drawing_area(), r, v).map_err(|e| in_file(e, &svg))?;
    }
    Ok(())
}

/// A chart's error, said to be about its file.
fn in_file(e: ReportError, path: &Path) -> ReportError {
    match e {
        ReportError::Chart(message) => ReportError::File(FileError::Encode { format: "chart", message }.at(path)),
        other => other,
    }
}

/// `value` as pretty JSON, an error as an encoding one.
pub(crate) fn to_json(value: &impl serde::Serialize) -> Result<String, FileError> {
    serde_json::to_string_pretty(value).map_err(|e| FileError::Encode { format: "JSON", message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_log_axis_writes_one_two_and_five_only() {
        let label = |x: f64| one_two_five(&x);
        for (x, want) in [(0.5, "0.5"), (1.0, "1"), (2.0, "2"), (5.0, "5"), (10.0, "10"), (20.0, "20"), (0.02, "0.02")]
        {
            assert_eq!(label(x), want, "{x}");
        }
        for x in [0.3, 3.0, 4.0, 7.0, 9.0, 30.0, 0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(label(x), "", "{x}");
        }
    }

    #[test]
    fn a_label_that_would_overlap_a_placed_one_is_left_off() {
        let mut l = Labels::default();
        // 10 characters at 10 px: a box 60 × 10 px from the offset point.
        assert!(l.try_place((100, 100), (0, 0), 10, 10));
        assert!(!l.try_place((150, 105), (0, 0), 10, 10), "overlaps the first box's right end");
        assert!(l.try_place((160, 100), (0, 0), 10, 10), "starts where the first ends");
        assert!(l.try_place((100, 110), (0, 0), 10, 10), "just below the first");
        assert!(!l.try_place((90, 95), (20, 10), 3, 10), "offset into the box below");
    }
}
