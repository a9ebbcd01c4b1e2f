//! `avis`: the command line. It only wires: load, plan, execute, write.

/// `println!` that returns the write's error instead of panicking on it:
/// a reader that closes the pipe early (`avis plan | head -3`) ends the
/// command quietly (see [`closed_pipe`]) rather than with a panic.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*)
    }};
}

/// [`say!`] without the newline (`print!`).
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($t)*)
    }};
}

#[cfg(feature = "bench")]
mod bench;
mod commands;
mod corpus_assets;
mod default_scene;
mod progress;
mod shard;

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

const EXAMPLES: &str = "\
Examples:
  avis render                                  render the built-in default scene
  avis render fixtures/scenes/default.toml -o out.exr --png
  avis render scene.toml --frames 0..24 --dump dump/ --cache ~/.cache/avis
  avis plan scene.toml                         show the DAG and why each stage runs
  avis replay dump/ --node pose_scene          rerun one node from its dumped inputs
  avis export dump/environment.avis --to exr   convert an artifact for other tools
  avis fit-env fixtures/env/park.hdr --lobes 64   fit a map with SGs and look before rendering
  avis reference scene.toml --spp 1024 -o ref.exr  Monte Carlo ground truth
  avis export-mitsuba scene.toml -o mitsuba/scene.xml   the same scene for Mitsuba 3";

/// avis: all-frequency shadows under environment lighting with spherical
/// signed distance fields, as a DAG of inspectable stages.
#[derive(Parser)]
#[command(name = "avis", version, after_help = EXAMPLES)]
struct Cli {
    /// More log output (-v info, -vv debug, -vvv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Only errors: no progress bars, no summaries.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Change a scene key for this run, e.g. `--set quality.sg_lobes=64`,
    /// `--set objects[1].translate=[0,1,0]` (repeatable; values are TOML;
    /// checked as the file is).
    #[arg(long = "set", value_name = "KEY=VALUE", global = true, action = clap::ArgAction::Append)]
    set: Vec<String>,
    #[command(subcommand)]
    command: Command,
}

/// `--backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    /// GPU where a stage has a GPU twin and a hardware adapter exists, else
    /// CPU (a software adapter such as lavapipe is slower than the CPU twins).
    Auto,
    /// CPU (rayon) everywhere.
    Cpu,
    /// GPU for every stage with a twin; an error without an adapter.
    Gpu,
}

impl From<BackendArg> for avis_pipeline::BackendChoice {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Auto => Self::Auto,
            BackendArg::Cpu => Self::Cpu,
            BackendArg::Gpu => Self::Gpu,
        }
    }
}

/// A reference switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SwitchArg {
    /// The exact term.
    Exact,
    /// The pipeline's approximation (SG lighting, SG BRDF).
    Sg,
}

/// The reference's primary rays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PrimaryArg {
    /// Jittered over the whole pixel (the pixel's integral).
    Exact,
    /// The preset's aa × aa stratum centres: the floor of shading at aa × aa without the pipeline's refinement (a sub-pixel glint sets it).
    Pipeline,
}

/// The reference's visibility switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum VisibilityArg {
    /// Shadow rays.
    Exact,
    /// The sign of the pipeline's interpolated SSDF.
    #[value(alias = "sg")]
    Ssdf,
    /// No shadows (V = 1): against `[render] shadows = false`, the shading's own error.
    None,
}

impl From<VisibilityArg> for avis_stages::reference::VisibilityMode {
    fn from(v: VisibilityArg) -> Self {
        match v {
            VisibilityArg::Exact => Self::Exact,
            VisibilityArg::Ssdf => Self::Ssdf,
            VisibilityArg::None => Self::None,
        }
    }
}

/// `avis export --to`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ExportArg {
    /// JSON (any artifact).
    Json,
    /// OpenEXR (images, maps).
    Exr,
    /// numpy .npy (arrays).
    Npy,
    /// PLY (samples, meshes).
    Ply,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene (no SCENE: the built-in default scene).
    #[command(after_help = "Example:\n  avis render fixtures/scenes/default.toml -o out.exr --png --dump dump/")]
    Render(RenderArgs),
    /// Print the DAG a scene needs and the reason for every stage.
    #[command(after_help = "Example:\n  avis plan fixtures/scenes/default.toml --frames 0..24")]
    Plan {
        /// Scene file (TOML); none: the built-in default scene.
        scene: Option<PathBuf>,
        /// Frames to plan, `A..B` (half-open), `A..=B` or `N`.
        #[arg(long)]
        frames: Option<String>,
        /// Quality preset override.
        #[arg(long)]
        quality: Option<String>,
        /// Plan every stage even where a rule would skip it.
        #[arg(long)]
        no_shortcuts: bool,
    },
    /// Rerun one dumped node from its dumped inputs and compare.
    #[command(
        after_help = "Example:\n  avis replay dump/ --node pose_scene --backend cpu\nExit status: 0 when the output matches (same digest or within tolerance), 1 when it does not, 2 on error."
    )]
    Replay {
        /// A directory written by `avis render --dump`.
        dir: PathBuf,
        /// Node name (as in manifest.json).
        #[arg(long)]
        node: String,
        /// Backend to rerun on.
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendArg,
        /// Absolute tolerance.
        #[arg(long, default_value_t = 0.0)]
        tol_abs: f64,
        /// Relative tolerance.
        #[arg(long, default_value_t = 1e-5)]
        tol_rel: f64,
    },
    /// The accuracy-vs-time study: reference once, then every preset and each knob swept; CSV, JSON, Markdown and a chart.
    #[command(
        after_help = "Examples:\n  avis bench fixtures/scenes/default.toml --spp 1024 -o bench/ --cache ~/.cache/avis\n  avis bench --replot bench/                  redraw the chart and tables from bench/bench.json\n  avis bench --corpus 24 --spp 4096 -o corpus/ --cache ~/.cache/avis   every preset's median and worst over 24 generated scenes\nWrites bench.csv, bench.json, bench.md, bench.png and bench.svg into the output directory."
    )]
    Bench(BenchArgs),
    /// Look around a scene: an interactive window (orbit, pan, dolly, play / scrub time) that renders
    /// quick frames while the camera or time moves and refines to the preset at rest.
    #[command(
        after_help = "Example:\n  avis view fixtures/scenes/default.toml --quality default\nLeft drag orbits, right or middle drag pans, the wheel dollies; the panel exports the camera as the scene file's [camera]."
    )]
    View {
        /// Scene file (TOML); none: the built-in default scene.
        scene: Option<PathBuf>,
        /// The preset to refine to (default: the scene's).
        #[arg(long)]
        quality: Option<String>,
        /// Where stages with a GPU twin run.
        #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
        backend: BackendArg,
    },
    /// Open the inspector on a dump directory (written by `avis render --dump DIR`).
    #[command(after_help = "Example:\n  avis render --dump dump/ && avis inspect dump/")]
    Inspect {
        /// The dump directory.
        dir: PathBuf,
        /// Node selected at start (default: the final image).
        #[arg(long)]
        node: Option<String>,
    },
    /// Compare an image with a reference: relative RMSE (over the reference's mean), per-pixel error percentiles, bias, outliers.
    #[command(
        after_help = "Example:\n  avis compare out.exr ref.exr --scene fixtures/scenes/default.toml\nWith --scene, the errors over the geometry pixels (centre ray hits an object) are printed too."
    )]
    Compare {
        /// The image (OpenEXR).
        image: PathBuf,
        /// The reference (OpenEXR).
        reference: PathBuf,
        /// The scene both show: adds the errors over the geometry pixels.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Write the per-pixel relative error as a false-colour PNG (black 0, white ≥ --diff-max).
        #[arg(long)]
        diff: Option<PathBuf>,
        /// The relative error that maps to white in --diff.
        #[arg(long, default_value_t = 0.5)]
        diff_max: f64,
        /// The frame of an animated --scene the images show.
        #[arg(long, default_value_t = 0)]
        frame: u32,
        /// Exit 1 when §8's relative RMSE (over geometry pixels with --scene) exceeds X.
        #[arg(long, value_name = "X")]
        fail_above: Option<f64>,
        /// Print one JSON object on stdout instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Show or trim the node cache (`--cache auto` by default).
    #[command(after_help = "Examples:\n  avis cache info\n  avis cache clean --max 10G --cache /shared/avis-cache")]
    Cache {
        /// info: entries and size; clean: remove entries (all, or down to --max).
        #[arg(value_enum)]
        action: CacheAction,
        /// The cache directory, or `auto`.
        #[arg(long, default_value = "auto", value_name = "DIR|auto")]
        cache: PathBuf,
        /// clean: keep up to SIZE (e.g. 10G), removing the least recently used first.
        #[arg(long, value_name = "SIZE")]
        max: Option<String>,
    },
    /// Print a shell completion script (bash, zsh or fish) on stdout.
    #[command(after_help = "Example:\n  avis completions bash > ~/.local/share/bash-completion/completions/avis")]
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Render the Monte Carlo reference (exact BRDF, map and visibility; env and GGX sampling with MIS).
    #[command(
        after_help = "Example:\n  avis reference fixtures/conventions/ggx_spheres/scene.toml --spp 1024 -o ref.exr --png --cache ~/.cache/avis"
    )]
    Reference {
        /// Scene file (TOML); none: the built-in default scene.
        scene: Option<PathBuf>,
        /// Paths per pixel.
        #[arg(long, default_value_t = 256)]
        spp: u32,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Frame to render.
        #[arg(long, default_value_t = 0)]
        frame: u32,
        /// Image size WxH instead of the scene's render.width and render.height.
        #[arg(long)]
        size: Option<String>,
        /// Output image: .exr, .png or .hdr.
        #[arg(short, long, default_value = "ref.exr")]
        output: PathBuf,
        /// Also write an sRGB PNG preview.
        #[arg(long)]
        png: bool,
        /// How the image is written.
        #[command(flatten)]
        out: OutputArgs,
        /// Reuse references across runs (keyed by content digest).
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Lighting: the map itself, or its SG fit (measures the lighting fit's error alone).
        #[arg(long, value_enum, default_value = "exact")]
        lighting: SwitchArg,
        /// BRDF: exact, or the SVBRDF SG table (measures the BRDF fit's error alone).
        #[arg(long, value_enum, default_value = "exact")]
        brdf: SwitchArg,
        /// Visibility: shadow rays, the interpolated SSDF's sign (measures the SSDF's error alone), or none.
        #[arg(long, value_enum, default_value = "exact")]
        visibility: VisibilityArg,
        /// Primary rays: jittered over the pixel, or the pipeline's aa × aa (measures what aa alone costs).
        #[arg(long, value_enum, default_value = "exact")]
        primary: PrimaryArg,
        /// Quality preset for the approximations the switches use.
        #[arg(long)]
        quality: Option<String>,
    },
    /// Fit an environment map with SG lobes: print the errors, λ range and time; write the lobes (JSON) and the reconstruction (EXR).
    #[command(
        after_help = "Examples:\n  avis fit-env fixtures/env/park.hdr --lobes 64 -o park64\n  avis fit-env fixtures/env/city.hdr --lobes 8,16,32,64,128 --table   (docs/fits.md's table)"
    )]
    FitEnv {
        /// The map (.hdr or .exr, 2:1).
        map: PathBuf,
        /// Lobe counts, comma-separated.
        #[arg(long, default_value = "64", value_delimiter = ',')]
        lobes: Vec<u32>,
        /// Output prefix: PREFIX.json (lobes) and PREFIX.exr (reconstruction); default: the map's stem and L.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Print a Markdown table row per L (error, time) and write no files.
        #[arg(long)]
        table: bool,
    },
    /// Fit the GGX lobe with M SGs over (α, θo) and print the fit errors (docs/fits.md's BRDF table).
    #[command(after_help = "Example:\n  avis fit-brdf --lobes 1,2,3,4")]
    FitBrdf {
        /// Lobe counts M, comma-separated.
        #[arg(long, default_value = "2", value_delimiter = ',')]
        lobes: Vec<u32>,
        /// The table's grid, N_ALPHAxN_THETA entries (default: the presets' 16x12).
        #[arg(long, value_name = "N_ALPHAxN_THETA")]
        grid: Option<String>,
        /// Also print every entry of the table for each M.
        #[arg(long)]
        entries: bool,
    },
    /// Write a scene as a Mitsuba 3 scene (XML, PLY meshes, EXR map and textures) that renders what `avis reference` renders.
    #[command(
        name = "export-mitsuba",
        after_help = "Example:\n  avis export-mitsuba fixtures/scenes/glossy_city.toml -o mitsuba/glossy_city.xml\n  mitsuba -m llvm_ad_rgb -D spp=4096 -o city.exr mitsuba/glossy_city.xml\nThe assets go into a folder beside the XML named after its stem (mitsuba/glossy_city/).\nspp (default aa²), resx, resy, sampler and seed are <default> parameters: override them with -D."
    )]
    ExportMitsuba {
        /// Scene file (TOML); none: the built-in default scene.
        scene: Option<PathBuf>,
        /// Frame to export (its posed geometry and map rotation).
        #[arg(long, default_value_t = 0)]
        frame: u32,
        /// Image size WxH instead of the scene's render.width and render.height.
        #[arg(long)]
        size: Option<String>,
        /// The Mitsuba scene file to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Write a seeded corpus scene (a floor, one to three objects, one of twelve maps, a camera from grazing to high) and the assets it reads.
    #[command(
        after_help = "Example:\n  avis gen-scene --seed 7 -o corpus/7/scene.toml\n  avis gen-scene --seed 7 --size 96x72 --assets ../.. -o fixtures/corpus/07/scene.toml\nThe maps, meshes and textures it names are written under corpus/7/assets/, or read from --assets (each seed is the same scene on every machine)."
    )]
    GenScene {
        /// The scene's seed.
        #[arg(long)]
        seed: u64,
        /// Image size WxH.
        #[arg(long, default_value = "256x256")]
        size: String,
        /// `[render] aa` of the scene (1 to 16; none: each preset's own).
        #[arg(long)]
        aa: Option<u32>,
        /// The scene file to write; its assets go to `assets/` beside it.
        #[arg(short, long)]
        output: PathBuf,
        /// Name the assets in this folder (relative to the scene file, or absolute) instead of writing them: many scenes share one copy (`fixtures/` holds every asset).
        #[arg(long)]
        assets: Option<String>,
    },
    /// Convert an artifact file for Python (json, npy), an image viewer (exr) or a point-cloud viewer (ply).
    #[command(after_help = "Example:\n  avis export dump/camera.avis --to json -o camera.json")]
    Export {
        /// An artifact file (`.avis`).
        file: PathBuf,
        /// Target format.
        #[arg(long, value_enum)]
        to: ExportArg,
        /// Output file (default: FILE with the format's extension).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}

/// `avis bench` arguments.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Scene file (TOML); none: the built-in default scene.
    #[arg(conflicts_with = "corpus")]
    pub scene: Option<PathBuf>,
    /// Print the report (bench.json's, or corpus.json's) as one JSON object on stdout instead of Markdown.
    #[arg(long)]
    pub json: bool,
    /// Bench the presets on the first N generated scenes (`avis gen-scene` seeds 0 to N − 1, at 256x256 and
    /// aa 4 unless --size and --aa say otherwise): each scene's bench in OUTPUT/NN/, every preset's median
    /// and worst in OUTPUT/corpus.md and corpus.json.
    #[arg(long, value_name = "N")]
    pub corpus: Option<u64>,
    /// With --corpus: `[render] aa` of every scene (1 to 16).
    #[arg(long, requires = "corpus")]
    pub aa: Option<u32>,
    /// Reference paths per pixel.
    #[arg(long, default_value_t = 1024)]
    pub spp: u32,
    /// Only the presets, no knob sweeps.
    #[arg(long)]
    pub presets_only: bool,
    /// The presets run, comma-separated (default: all four).
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub presets: Vec<String>,
    /// Image size WxH instead of the scene's render.width and render.height (e.g. 256x192).
    #[arg(long)]
    pub size: Option<String>,
    /// Output directory.
    #[arg(short, long, default_value = "bench")]
    pub output: PathBuf,
    /// Keep the references across runs (keyed by content digest).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Backend of the pipeline runs.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendArg,
    /// Runs per configuration; the tables keep each stage's fastest (for a noisy machine).
    #[arg(long, default_value_t = 1)]
    pub repeat: u32,
    /// Also render the exported scene with Mitsuba 3 at increasing spp and report, per preset, the time
    /// Mitsuba needs for the same error (tools/install-mitsuba.sh installs it).
    #[arg(long)]
    pub against_mitsuba: bool,
    /// The Python that runs Mitsuba 3 (default: AVIS_MITSUBA_PYTHON, then the install script's venv, then python3).
    #[arg(long, value_name = "PATH", requires = "against_mitsuba")]
    pub mitsuba_python: Option<PathBuf>,
    /// The most paths per pixel Mitsuba is run at.
    #[arg(long, default_value_t = 65536, requires = "against_mitsuba")]
    pub mitsuba_max_spp: u32,
    /// Run nothing: rewrite DIR's CSV, Markdown and chart from its bench.json.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["scene", "corpus", "spp", "presets_only", "presets", "size", "output", "cache", "repeat", "against_mitsuba"])]
    pub replot: Option<PathBuf>,
}

/// `avis render` arguments.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// Scene file (TOML); none: the built-in default scene.
    pub scene: Option<PathBuf>,
    /// Output image: .exr, .png or .hdr; frames get a number before the extension.
    #[arg(short, long, default_value = "out.exr")]
    pub output: PathBuf,
    /// Also write an sRGB PNG preview beside the output.
    #[arg(long)]
    pub png: bool,
    /// How the image is written.
    #[command(flatten)]
    pub out: OutputArgs,
    /// aa × aa primary rays per pixel instead of the scene's (`[render] aa`).
    #[arg(long)]
    pub aa: Option<u32>,
    /// Seed of every random choice instead of the scene's (`[quality] seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print one JSON object on stdout: the frames written and every node's report.
    #[arg(long)]
    pub json: bool,
    /// Frames to render, `A..B` (half-open), `A..=B` or `N`.
    #[arg(long)]
    pub frames: Option<String>,
    /// Image size WxH instead of the scene's render.width and render.height (e.g. 256x192).
    #[arg(long)]
    pub size: Option<String>,
    /// Quality preset override (draft, default, high, ultra).
    #[arg(long)]
    pub quality: Option<String>,
    /// Backend.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendArg,
    /// Write every artifact and manifest.json into DIR.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    /// Reuse and store node outputs in DIR across runs (`auto`: $XDG_CACHE_HOME/avis).
    #[arg(long, value_name = "DIR|auto")]
    pub cache: Option<PathBuf>,
    /// After the run, trim the cache to SIZE (e.g. 10G), least recently used entries first.
    #[arg(long, value_name = "SIZE")]
    pub cache_max: Option<String>,
    /// Run every stage even where a planner rule would skip it (to measure what the rule costs in accuracy).
    #[arg(long)]
    pub no_shortcuts: bool,
    /// Dump to a temporary directory (or --dump DIR) and open the inspector on it.
    #[arg(long)]
    pub inspect: bool,
    /// Render only block I (from 0) of N contiguous blocks of the selected
    /// frames, named as in the whole run; `auto`: I and N from a Slurm job
    /// array (SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN, SLURM_ARRAY_TASK_COUNT)
    /// or a Kubernetes indexed Job (JOB_COMPLETION_INDEX, with --shards N).
    #[arg(long, value_name = "I/N|auto")]
    pub shard: Option<String>,
    /// N for `--shard auto` under a Kubernetes indexed Job (its completions).
    #[arg(long, value_name = "N")]
    pub shards: Option<u32>,
}

/// How an output image is written (its format is its extension's).
#[derive(Args, Debug, Clone)]
pub struct OutputArgs {
    /// EXR outputs: f16 channels instead of f32.
    #[arg(long)]
    pub half: bool,
    /// PNG outputs and previews: exposure in stops (a factor 2^EV).
    #[arg(long, default_value_t = 0.0, value_name = "EV", allow_hyphen_values = true)]
    pub exposure: f32,
    /// PNG outputs and previews: the tone map.
    #[arg(long, value_enum, default_value = "clamp")]
    pub tonemap: TonemapArg,
}

/// `avis cache` actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CacheAction {
    /// Entries and bytes.
    Info,
    /// Remove entries.
    Clean,
}

/// `--tonemap`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TonemapArg {
    /// Clamp to [0, 1].
    Clamp,
    /// x / (1 + x).
    Reinhard,
    /// The ACES filmic fit (Narkowicz 2015).
    Aces,
}

impl From<TonemapArg> for avis_pipeline::image_out::Tonemap {
    fn from(t: TonemapArg) -> Self {
        match t {
            TonemapArg::Clamp => Self::Clamp,
            TonemapArg::Reinhard => Self::Reinhard,
            TonemapArg::Aces => Self::Aces,
        }
    }
}

fn init_logging(verbose: u8, quiet: bool) {
    let level = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        (false, 2) => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    // Log lines go above the progress bar, not through it.
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(progress::LogWriter::default)
        .with_target(false)
        .init();
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose, cli.quiet);
    // The adapter probe of `--backend auto` keeps the drivers' stderr chatter to itself unless -v.
    avis_pipeline::gpu::GpuContext::set_quiet_probe(cli.verbose == 0);
    if let Err(e) = commands::set_overrides(&cli.set) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Render(args) => commands::render(&args, cli.quiet),
        Command::Plan { scene, frames, quality, no_shortcuts } => {
            commands::plan(scene.as_deref(), frames.as_deref(), quality, no_shortcuts)
        }
        Command::Replay { dir, node, backend, tol_abs, tol_rel } => {
            commands::replay(&dir, &node, backend.into(), tol_abs, tol_rel, cli.quiet)
        }
        Command::Reference {
            scene,
            spp,
            seed,
            frame,
            size,
            output,
            png,
            out,
            cache,
            lighting,
            brdf,
            visibility,
            primary,
            quality,
        } => {
            let switches = commands::Switches { lighting, brdf, visibility, primary, quality };
            commands::reference(
                scene.as_deref(),
                spp,
                seed,
                frame,
                size.as_deref(),
                &output,
                png,
                &out,
                cache.as_deref(),
                &switches,
                cli.quiet,
            )
        }
        Command::FitEnv { map, lobes, output, table } => {
            commands::fit_env(&map, &lobes, output.as_deref(), table, cli.quiet)
        }
        Command::FitBrdf { lobes, grid, entries } => commands::fit_brdf(&lobes, grid.as_deref(), entries),
        #[cfg(feature = "bench")]
        Command::Bench(args) => match &args.replot {
            Some(dir) => bench::replot(dir, cli.quiet),
            None => bench::bench(&args, cli.quiet),
        },
        #[cfg(not(feature = "bench"))]
        Command::Bench(_) => Err(anyhow::anyhow!(
            "this avis was built without the `bench` feature (the accuracy-vs-time study): rebuild with default features, e.g. `cargo install --path cli --locked`"
        )),
        Command::Inspect { dir, node } => commands::inspect(&dir, node.as_deref()),
        Command::View { scene, quality, backend } => commands::view(scene.as_deref(), quality, backend.into()),
        Command::Compare { image, reference, scene, diff, diff_max, frame, fail_above, json } => {
            let opts = commands::CompareOptions {
                scene: scene.as_deref(),
                diff: diff.as_deref(),
                diff_max,
                frame,
                fail_above,
                json,
            };
            commands::compare(&image, &reference, &opts)
        }
        Command::Cache { action, cache, max } => commands::cache(action, &cache, max.as_deref()),
        Command::Completions { shell } => {
            let mut cmd = <Cli as clap::CommandFactory>::command();
            clap_complete::generate(shell, &mut cmd, "avis", &mut std::io::stdout());
            Ok(ExitCode::SUCCESS)
        }
        Command::Export { file, to, output } => commands::export(&file, to, output.as_deref(), cli.quiet),
        Command::GenScene { seed, size, aa, output, assets } => {
            commands::gen_scene(seed, &size, aa, &output, assets.as_deref(), cli.quiet)
        }
        Command::ExportMitsuba { scene, frame, size, output } => {
            commands::export_mitsuba(scene.as_deref(), frame, size.as_deref(), &output, cli.quiet)
        }
    };
    match result {
        Ok(code) => code,
        // Whoever read stdout stopped reading: nothing is wrong with the command.
        Err(e) if closed_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::from(2)
        }
    }
}

/// Whether `e` is stdout's reader having closed the pipe (EPIPE), which
/// Rust reports as an error where C programs would die of SIGPIPE.
fn closed_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}

/// The error and its causes, "outer: inner", leaving out a cause whose text
/// the message already holds (errors that name their source in their own
/// text would otherwise print it twice).
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}
