//! The subcommands: each loads what it needs, calls the library, prints a summary.

use crate::progress::NodeProgress;
use crate::{ExportArg, RenderArgs, default_scene};
use anyhow::{Context, Result, bail};
use avis_pipeline::cache::DiskCache;
use avis_pipeline::executor::CacheStatus;
use avis_pipeline::replay::{Tolerance, replay as replay_node};
use avis_pipeline::scene::Scene;
use avis_pipeline::{BackendChoice, Executor, codec, dump, export as exp};
use avis_stages::plan::{PlanOptions, plan as make_plan};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The cache `--cache DIR` names; `auto`: the per-user one
/// (`$XDG_CACHE_HOME/avis`, else `~/.cache/avis`).
pub fn open_cache(dir: &Path) -> Result<DiskCache> {
    let dir = if dir == Path::new("auto") { avis_pipeline::cache::auto_dir()? } else { dir.to_path_buf() };
    DiskCache::open(&dir).with_context(|| format!("--cache {}", dir.display()))
}

/// `avis cache info|clean`.
pub fn cache(action: crate::CacheAction, dir: &Path, max: Option<&str>) -> Result<ExitCode> {
    let cache = open_cache(dir)?;
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    match action {
        crate::CacheAction::Info => {
            let u = cache.usage().with_context(|| format!("reading {}", cache.dir().display()))?;
            say!("{}: {} entries, {:.3} GiB ({} bytes)", cache.dir().display(), u.entries, gib(u.bytes), u.bytes)?;
        }
        crate::CacheAction::Clean => {
            let max = max.map(avis_pipeline::cache::parse_size).transpose()?.unwrap_or(0);
            let r = cache.trim(max).with_context(|| format!("cleaning {}", cache.dir().display()))?;
            let u = cache.usage()?;
            say!(
                "{}: removed {} entries ({:.3} GiB), {} left ({:.3} GiB)",
                cache.dir().display(),
                r.entries,
                gib(r.bytes),
                u.entries,
                gib(u.bytes)
            )?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The `--set` overrides every loaded scene gets (set once, by `main`).
static OVERRIDES: std::sync::OnceLock<Vec<avis_pipeline::scene::Override>> = std::sync::OnceLock::new();

/// Parses and keeps the `--set KEY=VALUE` overrides.
pub fn set_overrides(sets: &[String]) -> Result<()> {
    let parsed =
        sets.iter().map(|s| avis_pipeline::scene::Override::parse(s)).collect::<std::result::Result<Vec<_>, _>>()?;
    let _ = OVERRIDES.set(parsed);
    Ok(())
}

/// A scene: a file, `-` (the scene's text on stdin, its paths relative to
/// the working directory) or the built-in one, with the `--set` overrides.
pub fn load(scene: Option<&Path>) -> Result<Scene> {
    let overrides = OVERRIDES.get().map(Vec::as_slice).unwrap_or(&[]);
    Ok(match scene {
        Some(p) if p == Path::new("-") => {
            let mut text = String::new();
            std::io::Read::read_to_string(&mut std::io::stdin(), &mut text).context("reading the scene from stdin")?;
            let base = std::env::current_dir().context("the working directory")?;
            avis_pipeline::scene::load_scene_text(
                &text,
                "<stdin>",
                &avis_pipeline::scene::FsResources { base },
                overrides,
            )?
        }
        Some(p) => avis_pipeline::scene::load_scene_with(p, overrides)?,
        None => default_scene::load(overrides)?,
    })
}

/// `scene` at `--size WxH` (each 1 to 16384), when given.
pub fn resize(mut scene: Scene, size: Option<&str>) -> Result<Scene> {
    if let Some(s) = size {
        let Some((w, h)) = pair(s, 1..=16384) else {
            bail!("--size {s}: use WIDTHxHEIGHT, each 1 to 16384 (e.g. 256x192)");
        };
        scene.render.width = w;
        scene.render.height = h;
    }
    Ok(scene)
}

/// Parses `A..B`, `A..=B` or `N` into a half-open range.
pub fn parse_frames(s: &str) -> Result<Range<u32>> {
    let num = |t: &str| t.trim().parse::<u32>().with_context(|| format!("--frames {s}: `{t}` is not a frame number"));
    if let Some((a, b)) = s.split_once("..=") {
        Ok(num(a)?..num(b)? + 1)
    } else if let Some((a, b)) = s.split_once("..") {
        Ok(num(a)?..num(b)?)
    } else {
        let n = num(s)?;
        Ok(n..n + 1)
    }
}

fn plan_options(frames: Option<&str>, quality: Option<String>, no_shortcuts: bool) -> Result<PlanOptions> {
    Ok(PlanOptions { frames: frames.map(parse_frames).transpose()?, quality, no_shortcuts })
}

fn print_reports(reports: &[avis_pipeline::executor::NodeReport]) {
    eprintln!("{:<24} {:<18} {:<7} {:<9} {:>10}  digest", "node", "stage", "backend", "cache", "ms");
    for r in reports {
        let cache = match r.cache {
            CacheStatus::Source => "source",
            CacheStatus::Computed => "computed",
            CacheStatus::Memory => "memory",
            CacheStatus::Disk => "disk",
        };
        let backend = r.backend.map(|b| b.as_str()).unwrap_or("-");
        eprintln!(
            "{:<24} {:<18} {:<7} {:<9} {:>10.2}  {}",
            r.name,
            r.stage,
            backend,
            cache,
            r.wall_s * 1e3,
            r.digest.short()
        );
    }
}

/// Checks an output path before anything runs: a known extension, and no
/// `--png` preview beside a PNG output.
fn check_output(output: &Path, png: bool) -> Result<()> {
    let format = avis_pipeline::image_out::Format::of(output)?;
    if png && format == avis_pipeline::image_out::Format::Png {
        bail!(
            "-o {} --png: the output is already an sRGB PNG; drop --png (it adds a preview beside an .exr or .hdr)",
            output.display()
        );
    }
    Ok(())
}

/// Writes `img` to `path` by its extension (and its PNG preview with `png`).
fn write_output(
    path: &Path,
    img: &avis_pipeline::artifact::Image,
    png: bool,
    out: &crate::OutputArgs,
    metadata: Vec<(String, String)>,
) -> std::result::Result<(), avis_pipeline::file_error::FileError> {
    let opts = avis_pipeline::image_out::WriteOptions {
        half: out.half,
        exposure_ev: out.exposure,
        tonemap: out.tonemap.into(),
        metadata,
    };
    avis_pipeline::image_out::write(path, img, &opts)?;
    if png {
        avis_pipeline::image_out::write(&path.with_extension("png"), img, &opts)?;
    }
    Ok(())
}

/// `avis render`: frames are written as each is done, and (without
/// `--dump` or `--inspect`) every artifact is dropped once nothing later
/// reads it.
pub fn render(args: &RenderArgs, quiet: bool) -> Result<ExitCode> {
    check_output(&args.output, args.png)?;
    let mut scene = resize(load(args.scene.as_deref())?, args.size.as_deref())?;
    if let Some(aa) = args.aa {
        if !(1..=16).contains(&aa) {
            bail!("--aa {aa} is out of range: use 1 to 16 (aa × aa rays per pixel)");
        }
        scene.render.aa = Some(aa);
    }
    if let Some(seed) = args.seed {
        scene.quality.seed = Some(seed);
    }
    let count = scene.render.frames;
    let selected = match args.frames.as_deref() {
        Some(f) => parse_frames(f)?,
        None => 0..count,
    };
    let shard = crate::shard::resolve(args.shard.as_deref(), args.shards, &|k| std::env::var(k).ok())?;
    let frames = match shard {
        Some((i, n)) if selected.start < selected.end && selected.end <= count => {
            let b = crate::shard::block(selected.clone(), i, n);
            if b.is_empty() {
                if !quiet {
                    eprintln!(
                        "shard {i}/{n}: no frames ({} frame(s) {}..{} in {n} blocks)",
                        selected.len(),
                        selected.start,
                        selected.end
                    );
                }
                return Ok(ExitCode::SUCCESS);
            }
            b
        }
        _ => selected.clone(),
    };
    let opts = PlanOptions { frames: Some(frames), quality: args.quality.clone(), no_shortcuts: args.no_shortcuts };
    let plan = make_plan(&scene, &opts)?;
    let mut exec = Executor::new(args.backend.into());
    let cache_max = args
        .cache_max
        .as_deref()
        .map(avis_pipeline::cache::parse_size)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--cache-max {e}"))?;
    if cache_max.is_some() && args.cache.is_none() {
        bail!("--cache-max caps a cache: give --cache DIR or --cache auto");
    }
    let trim = match &args.cache {
        Some(dir) => {
            exec = exec.with_disk_cache(open_cache(dir)?);
            cache_max.map(|m| (open_cache(dir), m))
        }
        None => None,
    };
    if let Some(dir) = args.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("-o {}: cannot create {}", args.output.display(), dir.display()))?;
    }
    let keep_all = args.dump.is_some() || args.inspect;
    let progress = NodeProgress::new(quiet);
    // Per frame: the wall time of its own nodes and its maps' rays, as they finish.
    let frame_of: Vec<Option<u32>> = plan.dag.nodes().iter().map(|n| n.frame).collect();
    let tally: std::cell::RefCell<std::collections::HashMap<u32, [f64; 3]>> = Default::default();
    let shared = std::cell::Cell::new(0.0f64);
    let targets: Vec<usize> = plan.frames.iter().map(|f| f.image).collect();
    let names = selected.len();
    let digest = scene.content_digest().hex();
    let preset = plan.quality.preset.clone();
    let seed = plan.quality.seed;
    let mut sink = |id: usize, a: &avis_pipeline::AnyArtifact| -> std::result::Result<(), avis_pipeline::SinkError> {
        let avis_pipeline::AnyArtifact::Image(img) = a else {
            return Err("the shading node produced no image".into());
        };
        for f in plan.frames.iter().filter(|f| f.image == id) {
            let path = frame_path(&args.output, f.frame, names);
            let metadata = vec![
                ("avis_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
                ("scene".to_string(), digest.clone()),
                ("preset".to_string(), preset.clone()),
                ("frame".to_string(), f.frame.to_string()),
                ("seed".to_string(), seed.to_string()),
            ];
            write_output(&path, img, args.png, &args.out, metadata)?;
            let non_finite = img.non_finite_count();
            if non_finite > 0 {
                tracing::warn!("frame {}: {non_finite} non-finite pixels", f.frame);
            }
            if !quiet {
                let [own, rays, texels] = tally.borrow().get(&f.frame).copied().unwrap_or_default();
                progress.println(&if plan.frames.len() > 1 {
                    let traced =
                        if texels > 0.0 { format!(", rays {rays:.0} of {texels:.0} texels") } else { String::new() };
                    format!("frame {:>4}: {:>8.3} s per-frame nodes{traced} → {}", f.frame, own, path.display())
                } else {
                    format!("{}×{} in {:.3} s → {}", img.width, img.height, own + shared.get(), path.display())
                });
            }
        }
        Ok(())
    };
    let mut observer = |e: avis_pipeline::executor::Event<'_>| {
        if let avis_pipeline::executor::Event::Finished(r) = &e {
            match frame_of[r.id] {
                Some(f) => {
                    let mut t = tally.borrow_mut();
                    let e = t.entry(f).or_default();
                    e[0] += r.wall_s;
                    if r.stage == "visibility_maps" {
                        let stat = |k: &str| r.stats.iter().filter(|(n, _)| n == k).map(|(_, v)| *v).sum::<f64>();
                        e[1] += stat("rays");
                        e[2] += stat("texels");
                    }
                }
                None => shared.set(shared.get() + r.wall_s),
            }
        }
        progress.on_event(e)
    };
    let streaming = avis_pipeline::Streaming { targets: &targets, keep_all, sink: &mut sink };
    let run = exec.run_streaming(&plan.dag, streaming, &mut observer);
    progress.finish();
    let run = run?;
    if args.json {
        let frames: Vec<serde_json::Value> = plan
            .frames
            .iter()
            .map(|f| {
                serde_json::json!({
                    "frame": f.frame,
                    "path": frame_path(&args.output, f.frame, names).display().to_string(),
                    "seconds": tally.borrow().get(&f.frame).map_or(0.0, |t| t[0]),
                })
            })
            .collect();
        let nodes: Vec<serde_json::Value> = run
            .reports
            .iter()
            .map(|r| {
                serde_json::json!({
                    "name": r.name,
                    "stage": r.stage,
                    "backend": r.backend.map(|b| b.as_str()),
                    "cache": r.cache,
                    "seconds": r.wall_s,
                    "digest": r.digest.hex(),
                    "stats": r.stats.iter().map(|(k, v)| (k.clone(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
                })
            })
            .collect();
        let v = serde_json::json!({
            "scene": scene.file,
            "preset": plan.quality.preset,
            "width": scene.render.width,
            "height": scene.render.height,
            "frames": frames,
            "shared_seconds": shared.get(),
            "seconds": run.reports.iter().map(|r| r.wall_s).sum::<f64>(),
            "nodes": nodes,
        });
        say_raw!("{}\n", v)?;
    }
    if !quiet {
        print_reports(&run.reports);
        if plan.frames.len() > 1 {
            let total: f64 = run.reports.iter().map(|r| r.wall_s).sum();
            eprintln!(
                "{} frames: {total:.3} s in all, {:.3} s of it in nodes shared by every frame",
                plan.frames.len(),
                shared.get()
            );
        }
    }
    if let Some((cache, max)) = trim {
        let cache = cache?;
        let r = cache.trim(max).with_context(|| format!("--cache-max: trimming {}", cache.dir().display()))?;
        if !quiet && r.entries > 0 {
            eprintln!("--cache-max: removed the {} least recently used entries ({} bytes)", r.entries, r.bytes);
        }
    }
    if !keep_all {
        return Ok(ExitCode::SUCCESS);
    }
    let run = run.into_run_output().context("a dump needs every output, and the run kept them")?;
    // --inspect without --dump dumps to a temporary directory that lives until the window closes.
    let temp = if args.inspect && args.dump.is_none() {
        Some(
            tempfile::Builder::new()
                .prefix("avis-inspect-")
                .tempdir()
                .context("creating a temporary dump directory")?,
        )
    } else {
        None
    };
    let dump_dir = args.dump.clone().or_else(|| temp.as_ref().map(|t| t.path().to_path_buf()));
    if let Some(dir) = &dump_dir {
        let m = dump::write_dump(dir, &plan.dag, &run, &scene.file)?;
        if !quiet {
            eprintln!("dumped {} artifacts and manifest.json to {}", m.nodes.len(), dir.display());
        }
    }
    if args.inspect
        && let Some(dir) = &dump_dir
    {
        return match inspect(dir, None) {
            Ok(code) => Ok(code),
            Err(e) => {
                // No window (over SSH, no display): keep the dump rather than lose the render.
                let kept = match temp {
                    Some(t) => t.keep(),
                    None => dir.clone(),
                };
                Err(e.context(format!(
                    "the inspector could not open a window; the dump is kept in {} (open it with `avis inspect {}` where a display is)",
                    kept.display(),
                    kept.display()
                )))
            }
        };
    }
    Ok(ExitCode::SUCCESS)
}

/// Where frame `f` of `count` goes: `out.exr` for one frame, `out.0007.exr` for several.
pub fn frame_path(output: &Path, frame: u32, count: usize) -> PathBuf {
    if count <= 1 {
        return output.to_path_buf();
    }
    let stem = output.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let ext = output.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_else(|| "exr".into());
    output.with_file_name(format!("{stem}.{frame:04}.{ext}"))
}

/// `avis plan`.
pub fn plan(
    scene: Option<&Path>,
    frames: Option<&str>,
    quality: Option<String>,
    no_shortcuts: bool,
) -> Result<ExitCode> {
    let scene = load(scene)?;
    let plan = make_plan(&scene, &plan_options(frames, quality, no_shortcuts)?)?;
    say!("scene: {}", scene.file)?;
    say_raw!("{}", plan.describe())?;
    Ok(ExitCode::SUCCESS)
}

/// `avis replay`.
pub fn replay(
    dir: &Path,
    node: &str,
    backend: BackendChoice,
    tol_abs: f64,
    tol_rel: f64,
    quiet: bool,
) -> Result<ExitCode> {
    let report = replay_node(dir, node, backend, &avis_stages::registry(), Tolerance { abs: tol_abs, rel: tol_rel })?;
    let d = &report.diff;
    if !quiet {
        say!("node {} replayed on {} in {:.2} ms", report.node, report.backend.as_str(), report.wall_s * 1e3)?;
        say!("dumped digest   {}", report.dumped_digest)?;
        say!("replayed digest {}", report.replayed_digest)?;
        say!(
            "values {}, differing {}, beyond tolerance {}, max abs {:.3e}, max rel {:.3e}",
            d.values,
            d.differing,
            d.beyond_tolerance,
            d.max_abs,
            d.max_rel
        )?;
        if let Some(s) = &d.structural {
            say!("structural difference: {s}")?;
        }
    }
    if report.passed() {
        if !quiet {
            say!("{}", if report.dumped_digest == report.replayed_digest { "identical" } else { "within tolerance" })?;
        }
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!("replay of {} differs from the dump beyond tolerance (abs {tol_abs}, rel {tol_rel})", report.node);
        Ok(ExitCode::from(1))
    }
}

/// `avis view`.
pub fn view(scene: Option<&Path>, quality: Option<String>, backend: BackendChoice) -> Result<ExitCode> {
    let scene = load(scene)?;
    let quality = quality.unwrap_or_else(|| scene.render.quality.clone());
    if !avis_pipeline::scene::QUALITY_PRESETS.contains(&quality.as_str()) {
        bail!("--quality {quality}: use one of {}", avis_pipeline::scene::QUALITY_PRESETS.join(", "));
    }
    if backend == BackendChoice::Gpu {
        avis_pipeline::gpu::GpuContext::set_quiet_probe(false);
        avis_pipeline::gpu::GpuContext::shared().context("--backend gpu")?;
    }
    // The orbit's camera, for a scene file or `--set camera.…` (stdout: what programs read).
    if let Some(camera) = avis_inspector::view::run(scene, &quality, backend)? {
        print!("{camera}");
    }
    Ok(ExitCode::SUCCESS)
}

/// `avis inspect`.
pub fn inspect(dir: &Path, node: Option<&str>) -> Result<ExitCode> {
    let graph =
        avis_inspector::graph::DumpGraph::open(dir).with_context(|| format!("opening dump {}", dir.display()))?;
    if let Some(n) = node
        && !graph.nodes.iter().any(|g| g.manifest.name == n)
    {
        bail!("--node {n}: {} has no such node (see its manifest.json)", dir.display());
    }
    avis_inspector::run(graph, node)?;
    Ok(ExitCode::SUCCESS)
}

/// `avis compare`'s options beside the two images.
pub struct CompareOptions<'a> {
    /// The scene both show (geometry pixels).
    pub scene: Option<&'a Path>,
    /// Where to write the error map.
    pub diff: Option<&'a Path>,
    /// The error the map shows as white.
    pub diff_max: f64,
    /// The frame of an animated scene.
    pub frame: u32,
    /// Exit 1 above this relative RMSE.
    pub fail_above: Option<f64>,
    /// One JSON object instead of the table.
    pub json: bool,
}

/// `avis compare`: exit 0, or 1 where `--fail-above` is exceeded (errors: 2).
pub fn compare(image: &Path, reference: &Path, o: &CompareOptions<'_>) -> Result<ExitCode> {
    use avis_pipeline::image_io::read_image_exr;
    use avis_pipeline::metrics;
    let (scene, diff, diff_max) = (o.scene, o.diff, o.diff_max);
    if let Some(x) = o.fail_above
        && !(x.is_finite() && x >= 0.0)
    {
        bail!("--fail-above {x}: use a relative RMSE ≥ 0 (0.05 for 5 %)");
    }
    let x = read_image_exr(image)?;
    let r = read_image_exr(reference)?;
    if (x.width, x.height) != (r.width, r.height) {
        bail!(
            "{} is {}×{} but {} is {}×{}: compare images of the same size",
            image.display(),
            x.width,
            x.height,
            reference.display(),
            r.width,
            r.height
        );
    }
    let print = |what: &str, m: &metrics::ErrorMetrics| {
        if o.json {
            return Ok(());
        }
        say!(
            "{what:<9} pixels {:>8}  rel. RMSE {:.4}  per-pixel rel. error p50 {:.4} p90 {:.4} p99 {:.4}  bias {}  outliers {}",
            m.pixels,
            m.rel_rmse,
            m.p50,
            m.p90,
            m.p99,
            m.bias_text(),
            m.outliers_text()
        )
    };
    let all = metrics::compare(&x, &r, None);
    print("all", &all)?;
    let mut geometry = None;
    if let Some(path) = scene {
        let scene = load(Some(path))?;
        if o.frame >= scene.render.frames {
            bail!("--frame {}: {} has frames 0..{}", o.frame, path.display(), scene.render.frames);
        }
        let cam = scene.camera_at(o.frame);
        if (cam.width, cam.height) != (x.width, x.height) {
            bail!(
                "--scene {}: its camera is {}×{}, the images {}×{}",
                path.display(),
                cam.width,
                cam.height,
                x.width,
                x.height
            );
        }
        let posed = scene.posed_at(o.frame);
        let mask = avis_stages::render::geometry_mask(&posed, &cam);
        let m = metrics::compare(&x, &r, Some(&mask));
        print("geometry", &m)?;
        geometry = Some(m);
    }
    let judged = geometry.as_ref().unwrap_or(&all).rel_rmse;
    // A NaN error (a NaN pixel) fails too.
    let failed = o.fail_above.is_some_and(|limit| judged > limit || judged.is_nan());
    if let Some(out) = diff {
        if diff_max.is_nan() || diff_max <= 0.0 {
            bail!("--diff-max {diff_max}: use a positive relative error");
        }
        let rgb: Vec<u8> =
            metrics::relative_error_map(&x, &r).iter().flat_map(|&e| metrics::false_colour(e, diff_max)).collect();
        avis_pipeline::image_io::write_png_rgb8(out, x.width, x.height, &rgb)?;
        if !o.json {
            say!("wrote {} (relative error, white ≥ {diff_max})", out.display())?;
        }
    }
    if o.json {
        let v = serde_json::json!({
            "image": image.display().to_string(),
            "reference": reference.display().to_string(),
            "all": all,
            "geometry": geometry,
            "fail_above": o.fail_above,
            "failed": failed,
        });
        say_raw!("{}\n", v)?;
    } else if let Some(limit) = o.fail_above
        && failed
    {
        say!("rel. RMSE {judged:.4} is above --fail-above {limit}")?;
    }
    Ok(if failed { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

/// `avis export`.
pub fn export(file: &Path, to: ExportArg, output: Option<&Path>, quiet: bool) -> Result<ExitCode> {
    let format = match to {
        ExportArg::Json => exp::Format::Json,
        ExportArg::Exr => exp::Format::Exr,
        ExportArg::Npy => exp::Format::Npy,
        ExportArg::Ply => exp::Format::Ply,
    };
    let out = output.map(Path::to_path_buf).unwrap_or_else(|| file.with_extension(format.extension()));
    if out == file {
        bail!("{}: the output would overwrite the input; pass -o", out.display());
    }
    let (artifact, _) = codec::read_file(file)?;
    exp::export(&artifact, format, &out).with_context(|| format!("exporting {}", file.display()))?;
    if !quiet {
        eprintln!("wrote {} ({} as {})", out.display(), artifact.kind().name(), format.extension());
    }
    Ok(ExitCode::SUCCESS)
}

/// `avis fit-env`.
pub fn fit_env(map: &Path, lobes: &[u32], output: Option<&Path>, table: bool, quiet: bool) -> Result<ExitCode> {
    use avis_pipeline::artifact::LightingSg;
    use avis_stages::sg_lighting_fit::{LightingFitParams, error::Probes, fit_lobes, with_errors};
    let bytes = std::fs::read(map).with_context(|| format!("{}", map.display()))?;
    let env = avis_pipeline::scene::load_environment(&bytes, &map.display().to_string())?;
    // The map's prefiltered probes, once for every L; every row's fit
    // time counts them, as a stage's run does.
    let start = std::time::Instant::now();
    let probes = Probes::of(&env);
    let probe_secs = start.elapsed().as_secs_f64();
    if table {
        say!(
            "| map | L | raw rel. L2 | cosine-prefiltered | gloss-prefiltered | cosine, with the residual | gloss, with the residual | λ min | λ max | fit (s) | errors and residual (s) |"
        )?;
        say!("|---|---|---|---|---|---|---|---|---|---|---|")?;
    }
    for &l in lobes {
        if !(1..=512).contains(&l) {
            bail!("--lobes {l}: use 1 to 512 lobes");
        }
        let start = std::time::Instant::now();
        let fitted = fit_lobes(&env, &LightingFitParams::with_lobes(l));
        let fit_secs = start.elapsed().as_secs_f64();
        let (fit, corrected) = with_errors(&env, &probes, fitted, true);
        let corrected = corrected.expect("the residual was asked for");
        let err_secs = start.elapsed().as_secs_f64() - fit_secs;
        let secs = fit_secs + probe_secs;
        let (lmin, lmax) =
            fit.lobes.iter().fold((f32::INFINITY, 0.0f32), |(a, b), l| (a.min(l.sharpness), b.max(l.sharpness)));
        let name = map.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if table {
            say!(
                "| {name} | {l} | {:.3} | {:.4} | {:.4} | {:.4} | {:.4} | {lmin:.3} | {lmax:.3e} | {secs:.2} | {err_secs:.2} |",
                fit.rel_l2_error,
                fit.rel_l2_error_cosine,
                fit.rel_l2_error_gloss,
                corrected.cosine,
                corrected.gloss
            )?;
            continue;
        }
        let stem = match output {
            Some(p) if lobes.len() == 1 => p.to_path_buf(),
            Some(p) => PathBuf::from(format!("{}{l}", p.display())),
            None => PathBuf::from(format!("{}_{l}", map.file_stem().map(|s| s.to_string_lossy()).unwrap_or_default())),
        };
        // The lobes and their errors (the residual's tables are the stage's, for the shading).
        let any = avis_pipeline::AnyArtifact::LightingSg(LightingSg { residual: None, ..fit.clone() });
        exp::export(&any, exp::Format::Json, &stem.with_extension("json"))?;
        exp::export(&any, exp::Format::Exr, &stem.with_extension("exr"))?;
        if !quiet {
            say!("{name}: L = {l}, fitted in {secs:.2} s (errors and residual in {err_secs:.2} s)")?;
            say!(
                "  relative L2 error: raw {:.4}, cosine-prefiltered {:.4}, gloss-prefiltered {:.4}",
                fit.rel_l2_error,
                fit.rel_l2_error_cosine,
                fit.rel_l2_error_gloss
            )?;
            say!(
                "  with the prefiltered residual (what the shading's unshadowed terms see): cosine {:.4}, gloss {:.4}",
                corrected.cosine,
                corrected.gloss
            )?;
            say!("  λ from {lmin:.3} to {lmax:.4e}")?;
            say!("  wrote {} and {}", stem.with_extension("json").display(), stem.with_extension("exr").display())?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `AxB` (or `AXB`) as two numbers, each within `range`.
pub fn pair(s: &str, range: std::ops::RangeInclusive<u32>) -> Option<(u32, u32)> {
    let (a, b) = s.split_once(['x', 'X'])?;
    let (a, b) = (a.parse::<u32>().ok()?, b.parse::<u32>().ok()?);
    (range.contains(&a) && range.contains(&b)).then_some((a, b))
}

/// `avis fit-brdf`: the tables for `lobes` on a grid of `grid` = `N_ALPHAxN_THETA` entries (the presets' when None).
pub fn fit_brdf(lobes: &[u32], grid: Option<&str>, entries: bool) -> Result<ExitCode> {
    use avis_stages::svbrdf_sg_fit::{BrdfFitParams, fit::fit_table, fit::midway_errors};
    say!(
        "| M | fit time (s) | max rel. L2, α ≥ 0.05, θo ≤ 60° | same, midway between entries | max rel. L2, α ≥ 0.05, all θo | max rel. L2, α < 0.05 | max \\|energy error\\| |"
    )?;
    say!("|---|---|---|---|---|---|---|")?;
    let defaults = BrdfFitParams::default();
    let (n_alpha, n_theta) = match grid {
        None => (defaults.n_alpha, defaults.n_theta),
        // The same range as `[quality] brdf_alpha_entries` and `brdf_theta_entries`.
        Some(g) => pair(g, 2..=128).with_context(|| {
            format!("--grid {g}: use N_ALPHAxN_THETA, each 2 to 128 (e.g. 16x12, `default`'s grid)")
        })?,
    };
    let mut tables = Vec::new();
    for &m in lobes {
        if !(1..=4).contains(&m) {
            bail!("--lobes {m}: use 1 to 4");
        }
        let start = std::time::Instant::now();
        let params = BrdfFitParams { lobes: m, n_alpha, n_theta, ..defaults.clone() };
        let t = fit_table(&params);
        let secs = start.elapsed().as_secs_f64();
        // What a lookup between entries gives (the blend of four entries' lobes).
        let midway = midway_errors(&t, &params);
        let midway_worst = midway
            .iter()
            .filter(|(a, th, _)| *a >= 0.0499 && th.to_degrees() <= 60.01)
            .map(|e| e.2)
            .fold(0.0f64, f64::max);
        let max_where = |f: &dyn Fn(f32, f32) -> bool| {
            let mut worst = 0.0f32;
            for (a, &alpha) in t.alphas.iter().enumerate() {
                for (k, &theta) in t.theta_o.iter().enumerate() {
                    if f(alpha, theta.to_degrees()) {
                        worst = worst.max(t.entry(a, k).rel_l2_error);
                    }
                }
            }
            worst
        };
        let energy = t.entries.iter().map(|e| e.energy_error.abs()).fold(0.0f32, f32::max);
        say!(
            "| {m} | {secs:.2} | {:.3} | {midway_worst:.3} | {:.3} | {:.3} | {energy:.1e} |",
            max_where(&|a, th| a >= 0.0499 && th <= 60.01),
            max_where(&|a, _| a >= 0.0499),
            max_where(&|a, _| a < 0.0499)
        )?;
        tables.push((t, midway));
    }
    if entries {
        for (t, midway) in &tables {
            say!("\nM = {} and the horizon lobe: relative L2 error of f·cos per (α, θo)\n", t.lobes_per_entry - 1)?;
            let head: Vec<String> = t.theta_o.iter().map(|th| format!("{:.0}°", th.to_degrees())).collect();
            say!("| α \\ θo | {} |", head.join(" | "))?;
            say!("|---|{}", "---|".repeat(head.len()))?;
            for (a, alpha) in t.alphas.iter().enumerate() {
                let row: Vec<String> =
                    (0..t.theta_o.len()).map(|k| format!("{:.3}", t.entry(a, k).rel_l2_error)).collect();
                say!("| {alpha:.4} | {} |", row.join(" | "))?;
            }
            say!("\nThe lookup midway between entries (ln α and θo halfway): relative L2 error of f·cos\n")?;
            let n_mid = t.theta_o.len() - 1;
            let head: Vec<String> = midway[..n_mid].iter().map(|e| format!("{:.0}°", e.1.to_degrees())).collect();
            say!("| α \\ θo | {} |", head.join(" | "))?;
            say!("|---|{}", "---|".repeat(head.len()))?;
            for row in midway.chunks(n_mid) {
                let cells: Vec<String> = row.iter().map(|e| format!("{:.3}", e.2)).collect();
                say!("| {:.4} | {} |", row[0].0, cells.join(" | "))?;
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The switches of `avis reference`.
pub struct Switches {
    /// Lighting.
    pub lighting: crate::SwitchArg,
    /// BRDF.
    pub brdf: crate::SwitchArg,
    /// Visibility.
    pub visibility: crate::VisibilityArg,
    /// Primary rays.
    pub primary: crate::PrimaryArg,
    /// Preset of the approximations.
    pub quality: Option<String>,
}

/// `avis reference`: the planner's DAG for the frame, cut down to what the
/// switched approximations need, plus the reference node.
#[allow(clippy::too_many_arguments)]
pub fn reference(
    scene: Option<&Path>,
    spp: u32,
    seed: u64,
    frame: u32,
    size: Option<&str>,
    output: &Path,
    png: bool,
    out: &crate::OutputArgs,
    cache: Option<&Path>,
    sw: &Switches,
    quiet: bool,
) -> Result<ExitCode> {
    use crate::SwitchArg::Sg;
    if spp == 0 {
        bail!("--spp 0: use at least 1 path per pixel");
    }
    check_output(output, png)?;
    let scene = resize(load(scene)?, size)?;
    if frame >= scene.render.frames {
        bail!("--frame {frame}: the scene has frames 0..{}", scene.render.frames);
    }
    let switches = avis_stages::render::Switches {
        lighting: sw.lighting == Sg,
        brdf: sw.brdf == Sg,
        visibility: sw.visibility.into(),
        pipeline_primary: sw.primary == crate::PrimaryArg::Pipeline,
    };
    let req = avis_stages::render::ReferenceRequest { frame, quality: sw.quality.as_deref(), spp, seed, switches };
    let (dag, id) = avis_stages::render::reference_dag(&scene, &req)?;
    let mut exec = Executor::new(BackendChoice::Cpu);
    if let Some(dir) = cache {
        exec = exec.with_disk_cache(open_cache(dir)?);
    }
    let progress = NodeProgress::new(quiet);
    let run = exec.run(&dag, &mut |e| progress.on_event(e));
    progress.finish();
    let run = run?;
    let report = run.reports.iter().find(|r| r.id == id).expect("reference node");
    let avis_pipeline::AnyArtifact::Image(img) = run.outputs[id].as_ref() else {
        bail!("the reference produced no image")
    };
    let metadata = vec![
        ("avis_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("scene".to_string(), scene.content_digest().hex()),
        ("preset".to_string(), "reference".to_string()),
        ("frame".to_string(), frame.to_string()),
        ("seed".to_string(), seed.to_string()),
        ("spp".to_string(), spp.to_string()),
    ];
    write_output(output, img, png, out, metadata)?;
    if !quiet {
        let cached = if report.cache == CacheStatus::Computed { "rendered" } else { "from cache" };
        eprintln!(
            "{} {}×{} at {spp} spp {cached} in {:.2} s → {}",
            scene.file,
            img.width,
            img.height,
            report.wall_s,
            output.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The spp an export defaults to: the scene's aa² (its preset's aa unless
/// `[render] aa` overrides it).
pub fn default_spp(scene: &Scene) -> u32 {
    // The preset was checked when the scene loaded; 2 × 2 is the default scene's aa.
    avis_stages::quality::resolve(scene, None).map_or(4, |q| q.aa * q.aa)
}

/// `avis gen-scene`: the scene of `seed` at `size` (with `aa` where
/// given), its assets beside it (or named in `assets`, where each must
/// already be).
pub fn gen_scene(
    seed: u64,
    size: &str,
    aa: Option<u32>,
    output: &Path,
    assets: Option<&str>,
    quiet: bool,
) -> Result<ExitCode> {
    let Some((w, h)) = pair(size, 1..=16384) else {
        bail!("--size {size}: use WIDTHxHEIGHT, each 1 to 16384 (e.g. 256x256)");
    };
    if let Some(aa) = aa.filter(|aa| !(1..=16).contains(aa)) {
        bail!("--aa {aa}: use 1 to 16 (aa × aa rays per pixel)");
    }
    if output.extension().and_then(|e| e.to_str()) != Some("toml") {
        bail!("-o {}: the scene file must end in .toml", output.display());
    }
    let dir = output.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let prefix = match assets {
        None => "assets/".to_string(),
        Some("") => bail!("--assets \"\": name a folder (\".\" for the scene's own)"),
        Some(a) => format!("{}/", a.trim_end_matches('/')),
    };
    let scene = avis_pipeline::scene::generate::generate(seed, &prefix, w, h, aa);
    // `..` in an --assets prefix needs the scene's folder to exist; one made
    // here for nothing is removed again.
    let made = !dir.exists();
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    if assets.is_some() {
        if let Some(a) = scene.assets.iter().find(|a| !dir.join(&prefix).join(a).is_file()) {
            if made {
                let _ = std::fs::remove_dir(dir);
            }
            bail!(
                "--assets {prefix}: {} is not there (the folder, relative to the scene file, must hold avis's fixtures: env/, meshes/, textures/, conventions/meshes/)",
                dir.join(&prefix).join(a).display()
            );
        }
    } else {
        write_assets(&dir.join("assets"), &scene.assets)?;
    }
    avis_pipeline::fsutil::write_atomic(output, scene.toml.as_bytes())
        .with_context(|| format!("cannot write {}", output.display()))?;
    if !quiet {
        eprintln!("wrote {} ({} assets under {})", output.display(), scene.assets.len(), dir.join(&prefix).display());
    }
    Ok(ExitCode::SUCCESS)
}

/// Writes each of `assets` (compiled into this avis) under `root`. One
/// already there with the same bytes is left as it is; each file is
/// written whole or not at all (`fsutil::write_atomic`).
pub fn write_assets(root: &Path, assets: &[&str]) -> Result<()> {
    for a in assets {
        let bytes = crate::corpus_assets::bytes(a)
            .with_context(|| format!("asset {a} is not compiled into this avis (a build from another checkout?)"))?;
        let path = root.join(a);
        if std::fs::read(&path).is_ok_and(|b| b == bytes) {
            continue;
        }
        let parent = path.parent().expect("an asset path has a folder");
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
        avis_pipeline::fsutil::write_atomic(&path, bytes)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// `avis export-mitsuba`.
pub fn export_mitsuba(
    scene: Option<&Path>,
    frame: u32,
    size: Option<&str>,
    output: &Path,
    quiet: bool,
) -> Result<ExitCode> {
    let scene = resize(load(scene)?, size)?;
    let ex = avis_pipeline::mitsuba::export(&scene, frame, default_spp(&scene), output)?;
    if !quiet {
        eprintln!(
            "wrote {} ({} shapes, {} textures, the map; assets in {}); scene digest {}",
            ex.xml.display(),
            ex.shapes,
            ex.textures,
            ex.assets.display(),
            ex.digest.short()
        );
        if ex.alpha_error > 0.0 {
            eprintln!(
                "α textures: avis filters α in log α, Mitsuba linearly; sampled at {}× they agree within {:.2e} (relative)",
                avis_pipeline::mitsuba::ALPHA_UPSAMPLE,
                ex.alpha_error
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
