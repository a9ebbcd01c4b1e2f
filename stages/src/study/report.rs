//! The study's outputs: CSV, JSON, a Markdown table, and the
//! error-vs-time chart (PNG and SVG, plotters).

use super::bench::BenchReport;
use plotters::prelude::*;
use std::path::Path;

/// The chart's font (DejaVu Sans, `fixtures/fonts`), registered once.
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../../fixtures/fonts/DejaVuSans.ttf");
        // A font plotters cannot parse would leave the chart without text, not fail it.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// One line per run, stage times as columns.
pub fn csv(r: &BenchReport) -> String {
    let mut stages: Vec<&String> = r.rows.iter().flat_map(|row| row.stage_s.keys()).collect();
    stages.sort();
    stages.dedup();
    let mut s = String::from("sweep,value,total_s,warm_s,peak_rss_mib,rel_rmse_all,p50_all,p90_all,p99_all,");
    s += "rel_rmse_geometry,p50_geometry,p90_geometry,p99_geometry,flip_all,flip_geometry,spread";
    for st in &stages {
        s += &format!(",{st}_s");
    }
    s.push('\n');
    for row in &r.rows {
        let (a, g) = (&row.all, &row.geometry);
        s += &format!(
            "{},{},{:.4},{:.4},{:.1},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.3}",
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

/// The README's table: one row per run.
pub fn markdown(r: &BenchReport) -> String {
    let mut s = format!(
        "{} at {}×{}; reference {} spp (own noise {:.4}){}.\n\n",
        r.scene,
        r.width,
        r.height,
        r.reference_spp,
        r.reference_noise,
        if r.repeat > 1 { format!("; times are each stage's fastest of {} runs", r.repeat) } else { String::new() }
    );
    if !r.contributions.is_empty() {
        s += "| approximation alone (default preset) | rel. RMSE, geometry | rel. RMSE, all |\n|---|---|---|\n";
        for c in &r.contributions {
            s += &format!("| {} | {:.4} | {:.4} |\n", c.stage, c.geometry.rel_rmse, c.all.rel_rmse);
        }
        s.push('\n');
    }
    s += "| run | total (s) | warm (s) | rel. RMSE, geometry | p50 / p90 / p99 | ꟻLIP, geometry | rel. RMSE, all | peak MiB | slowest stages (s) |\n";
    s += "|---|---|---|---|---|---|---|---|---|\n";
    for row in &r.rows {
        let mut st: Vec<(&String, &f64)> = row.stage_s.iter().collect();
        st.sort_by(|a, b| b.1.total_cmp(a.1));
        let top: Vec<String> = st.iter().take(3).map(|(k, v)| format!("{k} {v:.2}")).collect();
        let g = &row.geometry;
        s += &format!(
            "| {} = {} | {:.2} | {:.2} | {:.4} | {:.3} / {:.3} / {:.3} | {:.4} | {:.4} | {:.0} | {} |\n",
            row.sweep,
            row.value,
            row.total_s,
            row.warm_s,
            g.rel_rmse,
            g.p50,
            g.p90,
            g.p99,
            row.flip_geometry,
            row.all.rel_rmse,
            row.peak_rss_mib,
            top.join(", ")
        );
    }
    s
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, r: &BenchReport) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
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
    chart
        .configure_mesh()
        .x_desc("wall time per frame, cold (s)")
        .y_desc("relative RMSE, geometry pixels")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    let presets: Vec<(f64, f64)> =
        r.rows.iter().filter(|row| row.sweep == "preset").map(|row| (row.total_s, row.geometry.rel_rmse)).collect();
    chart
        .draw_series(LineSeries::new(presets.clone(), BLUE.stroke_width(2)))
        .map_err(e)?
        .label("presets")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE.stroke_width(2)));
    chart
        .draw_series(r.rows.iter().filter(|row| row.sweep == "preset").map(|row| {
            EmptyElement::at((row.total_s, row.geometry.rel_rmse))
                + Circle::new((0, 0), 5, BLUE.filled())
                + Text::new(row.value.clone(), (7, -14), ("sans-serif", 14))
        }))
        .map_err(e)?;
    chart
        .draw_series(r.rows.iter().filter(|row| row.sweep != "preset").map(|row| {
            EmptyElement::at((row.total_s, row.geometry.rel_rmse))
                + Cross::new((0, 0), 4, RED.stroke_width(2))
                + Text::new(
                    format!("{}={}", row.sweep, row.value),
                    (6, 4),
                    ("sans-serif", 11).into_font().color(&RGBColor(120, 0, 0)),
                )
        }))
        .map_err(e)?
        .label("knob swept from default")
        .legend(|(x, y)| Cross::new((x + 8, y), 4, RED.stroke_width(2)));
    let noise = r.reference_noise;
    chart
        .draw_series(LineSeries::new(vec![(tmin.max(1e-3) * 0.8, noise), (tmax * 1.25, noise)], BLACK.stroke_width(1)))
        .map_err(e)?
        .label("reference's own noise")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

/// Writes `bench.csv`, `bench.json`, `bench.md`, `bench.png` and `bench.svg` into `dir`.
pub fn write_all(r: &BenchReport, dir: &Path) -> Result<(), String> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let put = |name: &str, bytes: &[u8]| {
        avis_pipeline::fsutil::write_atomic(&dir.join(name), bytes)
            .map_err(|e| format!("{}: {e}", dir.join(name).display()))
    };
    put("bench.csv", csv(r).as_bytes())?;
    put("bench.json", serde_json::to_string_pretty(r).map_err(|e| e.to_string())?.as_bytes())?;
    put("bench.md", markdown(r).as_bytes())?;
    if !r.rows.is_empty() {
        let png = dir.join("bench.png");
        draw(BitMapBackend::new(&png, (960, 600)).into_drawing_area(), r)?;
        let svg = dir.join("bench.svg");
        draw(SVGBackend::new(&svg, (960, 600)).into_drawing_area(), r)?;
    }
    Ok(())
}
