//! `avis bench`: the accuracy-vs-time study (the `avis-study` crate),
//! wired to the command line. Built with the default `bench` feature only,
//! so that a `--no-default-features` build renders without plotters or
//! the ꟻLIP metric's C++.

use crate::BenchArgs;
use crate::commands::{default_spp, load, open_cache, pair, resize, write_assets};
use anyhow::{Context, Result, bail};
use avis_pipeline::scene::{Scene, load_scene};
use avis_pipeline::{BackendChoice, Executor};
use std::path::Path;
use std::process::ExitCode;

/// `avis bench`: one scene, or with `--corpus N` the first N generated scenes.
pub fn bench(args: &BenchArgs, quiet: bool) -> Result<ExitCode> {
    use avis_study::report;
    if args.spp == 0 {
        bail!("--spp 0: use at least 1 path per pixel");
    }
    if !(1..=100).contains(&args.repeat) {
        bail!("--repeat {}: use 1 to 100 runs per configuration", args.repeat);
    }
    if let Some(bad) = args.presets.iter().find(|p| !avis_pipeline::scene::QUALITY_PRESETS.contains(&p.as_str())) {
        bail!("--presets {bad}: use some of {}", avis_pipeline::scene::QUALITY_PRESETS.join(", "));
    }
    let mut reference_exec = Executor::new(BackendChoice::Cpu);
    if let Some(dir) = args.cache.as_deref() {
        reference_exec = reference_exec.with_disk_cache(open_cache(dir)?);
    }
    if let Some(n) = args.corpus {
        return bench_corpus(args, n, &mut reference_exec, quiet);
    }
    let scene = resize(load(args.scene.as_deref())?, args.size.as_deref())?;
    let r = bench_scene(&scene, args.scene.as_deref(), args, args.presets_only, &mut reference_exec, quiet)?;
    report::write_all(&r, &args.output)?;
    if args.json {
        // The report bench.json holds, as one object on stdout.
        say!("{}", serde_json::to_string(&r).context("the bench report as JSON")?)?;
    } else if !quiet {
        say!("{}", report::markdown(&r))?;
        eprintln!("wrote bench.csv, bench.json, bench.md, bench.png, bench.svg to {}", args.output.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The bench of one loaded scene (`path`: its file, for `--against-mitsuba`'s
/// timed `avis render`; None: the built-in default scene).
fn bench_scene(
    scene: &Scene,
    path: Option<&Path>,
    args: &BenchArgs,
    presets_only: bool,
    reference_exec: &mut Executor,
    quiet: bool,
) -> Result<avis_study::bench::BenchReport> {
    use avis_study::bench;
    // Mitsuba is looked for before the long run, so that a missing one fails at once.
    let work = args
        .against_mitsuba
        .then(|| tempfile::Builder::new().prefix("avis-versus-").tempdir().context("creating a scratch directory"))
        .transpose()?;
    let against_mitsuba = match &work {
        None => None,
        Some(work) => {
            let max_spp = args.mitsuba_max_spp;
            if !(avis_study::versus::MIN_LAST_SPP..=1 << 24).contains(&max_spp) {
                bail!("--mitsuba-max-spp {}: use {} to {}", max_spp, avis_study::versus::MIN_LAST_SPP, 1 << 24);
            }
            let mitsuba = avis_pipeline::mitsuba::runner::Mitsuba::find(args.mitsuba_python.as_deref(), "llvm_ad_rgb")?;
            // Fail before the long run, not after it, on a scene Mitsuba cannot express.
            avis_pipeline::mitsuba::export(scene, 0, default_spp(scene), &work.path().join("check/scene.xml"))?;
            let backend = match args.backend {
                crate::BackendArg::Auto => "auto",
                crate::BackendArg::Cpu => "cpu",
                crate::BackendArg::Gpu => "gpu",
            };
            let opts = avis_study::versus::VersusOptions {
                avis: std::env::current_exe().context("locating the avis binary to time")?,
                scene_path: path.map(Path::to_path_buf),
                backend: backend.into(),
                repeat: args.repeat,
                presets: presets(args),
                samplers: vec!["independent".into(), "ldsampler".into()],
                max_spp,
                work: work.path().to_path_buf(),
            };
            Some((mitsuba, opts))
        }
    };
    let opts = bench::BenchOptions {
        spp: args.spp,
        presets_only,
        presets: presets(args),
        contributions: args.corpus.is_none(),
        backend: args.backend.into(),
        repeat: args.repeat,
        against_mitsuba,
    };
    Ok(bench::bench(scene, &opts, reference_exec, &mut |line| {
        if !quiet {
            eprintln!("{line}");
        }
    })?)
}

/// `--presets`, or all four.
fn presets(args: &BenchArgs) -> Vec<String> {
    if args.presets.is_empty() {
        avis_pipeline::scene::QUALITY_PRESETS.iter().map(|p| p.to_string()).collect()
    } else {
        args.presets.clone()
    }
}

/// `avis bench --corpus N`: seeds 0 to N − 1 written under the output
/// folder (`NN/scene.toml`, the assets once in `assets/`), each benched at
/// its presets into `NN/`, and after each scene `corpus.json` and
/// `corpus.md` (every preset's median and worst) rewritten, so that an
/// interrupted study keeps what it finished.
fn bench_corpus(args: &BenchArgs, n: u64, reference_exec: &mut Executor, quiet: bool) -> Result<ExitCode> {
    use avis_study::{corpus, report};
    if !(1..=1000).contains(&n) {
        bail!("--corpus {n}: use 1 to 1000 scenes");
    }
    let size = args.size.as_deref().unwrap_or(CORPUS_SIZE);
    let Some((w, h)) = pair(size, 1..=16384) else {
        bail!("--size {size}: use WIDTHxHEIGHT, each 1 to 16384 (e.g. 256x256)");
    };
    let aa = args.aa.unwrap_or(CORPUS_AA);
    if !(1..=16).contains(&aa) {
        bail!("--aa {aa}: use 1 to 16 (aa × aa rays per pixel)");
    }
    let out = args.output.as_path();
    write_assets(&out.join("assets"), &avis_pipeline::scene::generate::every_asset())?;
    let mut study = corpus::CorpusReport { scenes: Vec::new(), aa };
    for seed in 0..n {
        let dir = out.join(format!("{seed:02}"));
        let path = dir.join("scene.toml");
        let g = avis_pipeline::scene::generate::generate(seed, "../assets/", w, h, Some(aa));
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        avis_pipeline::fsutil::write_atomic(&path, g.toml.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
        if !quiet {
            eprintln!("scene {} of {n}: {}", seed + 1, path.display());
        }
        let scene = load_scene(&path)?;
        let r = bench_scene(&scene, Some(&path), args, true, reference_exec, quiet)
            .with_context(|| format!("corpus seed {seed} ({})", path.display()))?;
        report::write_all(&r, &dir)?;
        study.scenes.push(corpus::CorpusScene { seed, report: r });
        corpus::write_all(&study, out)?;
    }
    if args.json {
        say!("{}", serde_json::to_string(&study).context("the corpus study as JSON")?)?;
    } else if !quiet {
        say!("{}", corpus::markdown(&study))?;
        eprintln!("wrote corpus.json and corpus.md to {} (each scene's bench in its NN/)", out.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `bench --corpus`'s image size and aa unless given (issue 31's judging size).
const CORPUS_SIZE: &str = "256x256";
const CORPUS_AA: u32 = 4;

/// `avis bench --replot DIR`: the reports of DIR/bench.json written again
/// (after a change to the chart or the tables; nothing is run).
pub fn replot(dir: &Path, quiet: bool) -> Result<ExitCode> {
    use avis_study::{bench::BenchReport, report};
    let r: BenchReport = report::read(dir).map_err(|e| anyhow::anyhow!("--replot {}: {e}", dir.display()))?;
    report::write_all(&r, dir)?;
    if !quiet {
        eprintln!("rewrote bench.csv, bench.json, bench.md, bench.png, bench.svg in {}", dir.display());
    }
    Ok(ExitCode::SUCCESS)
}
