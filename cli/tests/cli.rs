//! The `avis` binary end to end: exit codes, messages, and that nothing
//! written before an error is lost.

use std::path::Path;
use std::process::{Command, Output};

fn avis(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_avis")).args(args).current_dir(cwd).env("XDG_RUNTIME_DIR", cwd).output().unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn fixtures() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures").canonicalize().unwrap()
}

#[test]
fn default_scene_renders_from_any_directory_and_dumps() {
    let dir = tempfile::tempdir().unwrap();
    let o = avis(&["render", "--backend", "cpu", "--quality", "draft", "--dump", "dump", "--png"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let img = avis_pipeline::image_io::read_image_exr(&dir.path().join("out.exr")).unwrap();
    assert_eq!((img.width, img.height), (512, 384));
    assert_eq!(img.non_finite_count(), 0);
    assert!(dir.path().join("out.png").exists());
    assert!(dir.path().join("dump/manifest.json").exists());
    let o = avis(&["replay", "dump", "--node", "pose_scene"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("identical"));
    let o = avis(&["export", "dump/camera.avis", "--to", "json"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let json = std::fs::read_to_string(dir.path().join("dump/camera.json")).unwrap();
    assert!(json.contains("fov_deg"));
    let o = avis(&["export", "dump/pose_scene.avis", "--to", "ply", "-o", "scene.ply"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let ply = std::fs::read_to_string(dir.path().join("scene.ply")).unwrap();
    assert!(ply.starts_with("ply") && ply.contains("element face 15758"), "plane 2 + box 12 + Suzanne 15744 faces");
    let o = avis(&["export", "dump/environment.avis", "--to", "exr"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let o = avis(&["export", "dump/environment.avis", "--to", "npy", "-o", "env.npy"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(std::fs::read(dir.path().join("env.npy")).unwrap().starts_with(b"\x93NUMPY"));
}

#[test]
fn errors_exit_non_zero_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("bad.toml"), "[render]\nwidth = 4\nheight = 4\nwidht = 3\n").unwrap();
    let o = avis(&["render", "bad.toml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    let t = text(&o);
    assert!(t.contains("bad.toml:4") && t.contains("widht"), "{t}");
    let o = avis(&["render", "missing.toml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("missing.toml"));
    let scene = fixtures().join("scenes/default.toml");
    let o = avis(&["render", scene.to_str().unwrap(), "--frames", "3..5"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("frames 0..1"), "{}", text(&o));
    let o = avis(&["plan", scene.to_str().unwrap(), "--quality", "extreme"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("extreme"));
    let o = avis(&["replay", "nowhere", "--node", "x"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("manifest.json"));
}

#[test]
fn export_refuses_kinds_without_that_form_and_keeps_existing_files() {
    let dir = tempfile::tempdir().unwrap();
    assert!(
        avis(&["render", "--backend", "cpu", "--quality", "draft", "--dump", "d", "-q"], dir.path()).status.success()
    );
    std::fs::write(dir.path().join("keep.ply"), "precious").unwrap();
    let o = avis(&["export", "d/camera.avis", "--to", "ply", "-o", "keep.ply"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("Camera artifact has no ply form"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(dir.path().join("keep.ply")).unwrap(), "precious");
    // A corrupt artifact is named, and nothing is written.
    std::fs::write(dir.path().join("d/camera.avis"), b"AVISART\0garbage").unwrap();
    let o = avis(&["export", "d/camera.avis", "--to", "json", "-o", "c.json"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("camera.avis"));
    assert!(!dir.path().join("c.json").exists());
}

#[test]
fn plan_prints_reasons() {
    let dir = tempfile::tempdir().unwrap();
    let o = avis(&["plan"], dir.path());
    assert!(o.status.success());
    let t = text(&o);
    assert!(t.contains("pose_scene") && t.contains("nodes:"), "{t}");
    let o = avis(&["plan", fixtures().join("conventions/furnace/scene.toml").to_str().unwrap()], dir.path());
    assert!(text(&o).contains("every material is diffuse"), "{}", text(&o));
}

#[test]
fn bench_writes_its_table_chart_and_data() {
    let dir = tempfile::tempdir().unwrap();
    let scene = fixtures().join("conventions/furnace/scene.toml");
    let o = avis(
        &[
            "bench",
            scene.to_str().unwrap(),
            "--spp",
            "16",
            "--presets-only",
            "-o",
            "b",
            "--backend",
            "cpu",
            "--repeat",
            "2",
            "--json",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    // --json: the report bench.json holds, as one object on stdout.
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("b/bench.json")).unwrap()).unwrap();
    assert_eq!(printed, written);
    let csv = std::fs::read_to_string(dir.path().join("b/bench.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "header and four presets: {csv}");
    assert!(csv.lines().skip(1).all(|l| l.starts_with("preset,")));
    for f in ["bench.json", "bench.md", "bench.png", "bench.svg"] {
        assert!(dir.path().join("b").join(f).metadata().unwrap().len() > 100, "{f}");
    }
    // Two runs per preset: the same image both times (else the bench fails), the spread of
    // their totals (slowest over fastest) in the CSV's `spread` column, the table says so.
    let column = |name: &str| csv.lines().next().and_then(|h| h.split(',').position(|c| c == name));
    let value = |name: &str| column(name).and_then(|i| csv.lines().nth(1)?.split(',').nth(i)?.parse::<f64>().ok());
    assert!(value("spread").is_some_and(|s| s >= 1.0), "{csv}");
    // Each run carries its bias (its value is tested in `avis_pipeline::metrics`).
    assert!(value("bias_geometry").is_some_and(f64::is_finite) && value("bias_all").is_some(), "{csv}");
    let md = std::fs::read_to_string(dir.path().join("b/bench.md")).unwrap();
    assert!(md.contains("fastest of 2 runs"), "{md}");
    // --replot rewrites the tables and the chart from bench.json alone: the same CSV and Markdown.
    for f in ["bench.csv", "bench.md", "bench.png", "bench.svg"] {
        std::fs::remove_file(dir.path().join("b").join(f)).unwrap();
    }
    let o = avis(&["bench", "--replot", "b"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(dir.path().join("b/bench.csv")).unwrap(), csv);
    assert_eq!(std::fs::read_to_string(dir.path().join("b/bench.md")).unwrap(), md);
    assert!(dir.path().join("b/bench.png").metadata().unwrap().len() > 100);
    // A directory without a report, or a report that is not one, is a clear error and writes nothing.
    std::fs::create_dir(dir.path().join("empty")).unwrap();
    let o = avis(&["bench", "--replot", "empty"], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("empty/bench.json"), "{}", text(&o));
    assert_eq!(std::fs::read_dir(dir.path().join("empty")).unwrap().count(), 0);
    std::fs::write(dir.path().join("empty/bench.json"), "{\"rows\": 3}").unwrap();
    let o = avis(&["bench", "--replot", "empty"], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("not a bench report"), "{}", text(&o));
    // --replot runs nothing: a scene beside it is refused.
    let o = avis(&["bench", scene.to_str().unwrap(), "--replot", "b"], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = avis(&["bench", scene.to_str().unwrap(), "--repeat", "0", "-o", "b0"], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--repeat 0"), "{}", text(&o));
    // fit-brdf on a grid of the user's: its entries table has that many rows and columns; a bad grid is refused.
    let o = avis(&["fit-brdf", "--lobes", "1", "--grid", "4x3", "--entries"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    let rows: Vec<&str> = out.lines().filter(|l| l.starts_with("| 0.") || l.starts_with("| 1.")).collect();
    // 4 entries in α, then the 3 midway rows; every entry row has 3 θo columns.
    assert_eq!(rows.len(), 4 + 3, "{out}");
    assert!(rows[..4].iter().all(|r| r.matches('|').count() == 5), "{rows:?}");
    for bad in ["1x3", "4by3", "4x200"] {
        let o = avis(&["fit-brdf", "--grid", bad], dir.path());
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains(&format!("--grid {bad}")), "{}", text(&o));
    }
    // compare: an image against itself has zero error; a missing file is a clear error.
    let exr = dir.path().join("ref.exr");
    let o = avis(&["reference", scene.to_str().unwrap(), "--spp", "4", "-o", exr.to_str().unwrap()], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    // The visibility switch takes none (no shadows) and keeps `sg` as another name for ssdf;
    // an unknown value is refused by the parser, naming the values it takes.
    let sc = scene.to_str().unwrap();
    let o = avis(&["reference", sc, "--spp", "4", "--visibility", "none", "-o", "none.exr"], dir.path());
    assert!(o.status.success() && dir.path().join("none.exr").exists(), "{}", text(&o));
    let o = avis(&["reference", sc, "--spp", "4", "--primary", "pipeline", "-o", "floor.exr"], dir.path());
    assert!(o.status.success() && dir.path().join("floor.exr").exists(), "{}", text(&o));
    let o = avis(&["reference", sc, "--spp", "4", "--visibility", "shadowless", "-o", "x.exr"], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("exact, ssdf, none") && !dir.path().join("x.exr").exists(), "{}", text(&o));
    let o = avis(&["compare", "ref.exr", "ref.exr", "--diff", "d.png"], dir.path());
    assert!(o.status.success() && text(&o).contains("rel. RMSE 0.0000"), "{}", text(&o));
    let o = avis(&["compare", "ref.exr", "nope.exr"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("nope.exr"));
}

#[test]
fn inspect_refuses_what_is_not_a_dump() {
    let dir = tempfile::tempdir().unwrap();
    let o = avis(&["inspect", "nowhere"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("nowhere"), "{}", text(&o));
    let o =
        avis(&["inspect", fixtures().join("inspector/dump").to_str().unwrap(), "--node", "no_such_node"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("no_such_node"), "{}", text(&o));
}

/// A reader that closes stdout early (`avis plan | head -1`) ends the
/// command quietly with status 0: Rust reports the closed pipe as a write
/// error, which `println!` would have turned into a panic.
#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_avis"))
        .args(["plan"])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the plan is printed (the scene loads first).
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "status {:?}: {stderr}", o.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// `export-mitsuba` writes the XML and its folder; a scene Mitsuba cannot
/// express, a missing Python and a failing Mitsuba are clear errors with
/// exit 2, and none leaves anything in the output directory or harms an
/// earlier export.
#[test]
fn mitsuba_bad_input_is_a_clear_error_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let city = fixtures().join("scenes/glossy_city.toml");
    let o = avis(&["export-mitsuba", city.to_str().unwrap(), "--size", "32x24", "-o", "m/city.xml"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let xml = std::fs::read_to_string(dir.path().join("m/city.xml")).unwrap();
    assert!(xml.contains("<default name=\"resx\" value=\"32\"/>"), "{xml}");
    assert!(xml.contains("<default name=\"spp\" value=\"4\"/>"), "the default preset's aa 2, squared: {xml}");
    let studio = fixtures().join("scenes/glossy_studio.toml");
    let o = avis(&["export-mitsuba", studio.to_str().unwrap(), "-o", "m/city.xml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("schlick") && text(&o).contains("suzanne"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(dir.path().join("m/city.xml")).unwrap(), xml, "the earlier export stands");
    let names: Vec<String> = std::fs::read_dir(dir.path().join("m"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    // No Python at that path: the bench says so before it renders anything.
    let bench_with = |python: &str| {
        let args = ["bench", city.to_str().unwrap(), "--size", "8x6", "--presets-only", "--against-mitsuba"];
        avis(&[&args[..], &["--mitsuba-python", python, "-o", "b"]].concat(), dir.path())
    };
    let o = bench_with("/no/python");
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("/no/python") && text(&o).contains("install-mitsuba.sh"), "{}", text(&o));
    assert!(!dir.path().join("b").exists(), "nothing written");
    // A "Python" that cannot import Mitsuba: the same error, naming it.
    let fake = dir.path().join("fake-python");
    std::fs::write(&fake, "#!/bin/sh\necho 'No module named mitsuba' >&2\nexit 1\n").unwrap();
    let mut perms = std::fs::metadata(&fake).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&fake, perms).unwrap();
    let o = bench_with(fake.to_str().unwrap());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("No module named mitsuba"), "{}", text(&o));
    // A Mitsuba that fails mid-render.
    let scene = dir.path().join("m/city.xml");
    let runner = avis_pipeline::mitsuba::runner::Mitsuba {
        python: fake.clone(),
        libllvm: None,
        version: "fake".into(),
        variant: "scalar_rgb".into(),
    };
    let e = runner.render(&scene, 4, "independent", 0, &dir.path().join("out.exr")).unwrap_err().to_string();
    assert!(e.contains("Mitsuba failed") && e.contains("No module named mitsuba"), "{e}");
    assert!(!dir.path().join("out.exr").exists());
}

/// `gen-scene` writes a scene whose assets lie beside it, so that it loads,
/// renders and exports to Mitsuba from its own folder; the same seed gives
/// the same bytes; a bad output name is an error that writes nothing.
#[test]
fn gen_scene_writes_a_self_contained_corpus_scene() {
    let dir = tempfile::tempdir().unwrap();
    for seed in ["0", "5", "11"] {
        let out = format!("c{seed}/scene.toml");
        let o = avis(&["gen-scene", "--seed", seed, "--size", "24x16", "-o", &out], dir.path());
        assert!(o.status.success(), "{}", text(&o));
        let scene = dir.path().join(&out);
        let first = std::fs::read(&scene).unwrap();
        let o = avis(&["gen-scene", "--seed", seed, "--size", "24x16", "-o", &out], dir.path());
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(std::fs::read(&scene).unwrap(), first, "seed {seed} gives the same scene twice");
        let o = avis(&["export-mitsuba", scene.to_str().unwrap(), "-o", &format!("m{seed}/s.xml"), "-q"], dir.path());
        assert!(o.status.success(), "seed {seed}: {}", text(&o));
    }
    let scene = dir.path().join("c0/scene.toml");
    let o = avis(
        &["render", scene.to_str().unwrap(), "--quality", "draft", "--backend", "cpu", "-o", "c0.exr", "-q"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = avis(&["gen-scene", "--seed", "1", "-o", "bad/scene.txt"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains(".toml"), "{}", text(&o));
    assert!(!dir.path().join("bad").exists(), "nothing written");
    // --assets names a folder of fixtures (here absolute) instead of copying them; --aa goes into [render].
    let rel = fixtures().canonicalize().unwrap().to_str().unwrap().to_string();
    let o = avis(&["gen-scene", "--seed", "3", "--aa", "3", "--assets", &rel, "-o", "shared/scene.toml"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(!dir.path().join("shared/assets").exists(), "nothing copied");
    let toml = std::fs::read_to_string(dir.path().join("shared/scene.toml")).unwrap();
    assert!(toml.contains("\naa = 3\n") && toml.contains(&format!("\"{rel}/env/")), "{toml}");
    let o =
        avis(&["render", "shared/scene.toml", "--quality", "draft", "--size", "8x6", "-q", "-o", "s.exr"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    // An --assets folder without the fixtures, or a bad --aa, is an error naming it that writes nothing.
    let o = avis(&["gen-scene", "--seed", "3", "--assets", "nowhere", "-o", "bad2/scene.toml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--assets nowhere/"), "{}", text(&o));
    assert!(!dir.path().join("bad2").exists(), "nothing written");
    let o = avis(&["gen-scene", "--seed", "3", "--aa", "0", "-o", "bad3/scene.toml"], dir.path());
    assert!(o.status.code() == Some(2) && text(&o).contains("--aa 0"), "{}", text(&o));
    assert!(!dir.path().join("bad3").exists(), "nothing written");
    // bench --corpus: a count out of range is refused before anything is written; --aa needs
    // --corpus, and a scene and --corpus exclude each other.
    let o = avis(
        &[
            "bench",
            "--corpus",
            "2",
            "--presets",
            "draft",
            "--size",
            "16x12",
            "--aa",
            "1",
            "--spp",
            "4",
            "--backend",
            "cpu",
            "-q",
            "-o",
            "c",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("c/corpus.json")).unwrap()).unwrap();
    assert_eq!(report["scenes"].as_array().unwrap().len(), 2);
    for seed in ["00", "01"] {
        let scene = std::fs::read_to_string(dir.path().join("c").join(seed).join("scene.toml")).unwrap();
        assert!(scene.contains("\naa = 1\n") && scene.contains("\"../assets/"), "{scene}");
        assert!(dir.path().join("c").join(seed).join("bench.json").exists());
    }
    let md = std::fs::read_to_string(dir.path().join("c/corpus.md")).unwrap();
    assert!(md.contains("| draft |") && !md.contains("| default |"), "only the presets asked for: {md}");
    let o = avis(&["bench", "--corpus", "0", "-o", "none0"], dir.path());
    assert!(o.status.code() == Some(2) && text(&o).contains("--corpus 0"), "{}", text(&o));
    assert!(!dir.path().join("none0").exists());
    let o = avis(&["bench", "--corpus", "2", "--aa", "17", "-o", "c17"], dir.path());
    assert!(o.status.code() == Some(2) && text(&o).contains("--aa 17"), "{}", text(&o));
    assert!(!dir.path().join("c17").exists());
    let o = avis(&["bench", "--corpus", "2", "--presets", "default,fast", "-o", "cf"], dir.path());
    assert!(o.status.code() == Some(2) && text(&o).contains("--presets fast"), "{}", text(&o));
    assert!(!dir.path().join("cf").exists());
    let o = avis(&["bench", "--aa", "2"], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = avis(&["bench", "scene.toml", "--corpus", "2"], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

#[test]
fn shards_in_separate_processes_sharing_a_cache_add_up_to_the_whole_run() {
    let dir = tempfile::tempdir().unwrap();
    let scene = fixtures().join("scenes/fox_walk.toml");
    let scene = scene.to_str().unwrap();
    let common =
        ["render", scene, "--frames", "3..8", "--size", "32x24", "--quality", "draft", "--backend", "cpu", "-q"];
    let whole = avis(&[&common[..], &["-o", "whole/f.exr"]].concat(), dir.path());
    assert!(whole.status.success(), "{}", text(&whole));
    // Three processes at once, one cache directory: they write its shared entries concurrently.
    let children: Vec<_> = (0..3)
        .map(|i| {
            let shard = format!("{i}/3");
            Command::new(env!("CARGO_BIN_EXE_avis"))
                .args(common)
                .args(["-o", "sharded/f.exr", "--cache", "cache", "--shard", &shard])
                .current_dir(dir.path())
                .env("XDG_RUNTIME_DIR", dir.path())
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
    }
    let list = |d: &str| {
        let mut v: Vec<String> = std::fs::read_dir(dir.path().join(d))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(list("whole"), ["f.0003.exr", "f.0004.exr", "f.0005.exr", "f.0006.exr", "f.0007.exr"]);
    assert_eq!(list("sharded"), list("whole"), "the shards name their frames as the whole run does");
    for f in list("whole") {
        let a = std::fs::read(dir.path().join("whole").join(&f)).unwrap();
        let b = std::fs::read(dir.path().join("sharded").join(&f)).unwrap();
        assert!(a == b, "{f} differs between the sharded and the whole run");
    }
    // A block of one frame is still named as in the whole run.
    let o = avis(&[&common[..], &["-o", "one/f.exr", "--shard", "4/5", "--cache", "cache"]].concat(), dir.path());
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(list("one"), ["f.0007.exr"]);
    // Out of range, malformed, or auto without a scheduler: clear errors.
    for (shard, want) in [("3/3", "out of range"), ("1-3", "use I/N"), ("auto", "SLURM_ARRAY_TASK_ID")] {
        let o = Command::new(env!("CARGO_BIN_EXE_avis"))
            .args(common)
            .args(["--shard", shard])
            .current_dir(dir.path())
            .env("XDG_RUNTIME_DIR", dir.path())
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("JOB_COMPLETION_INDEX")
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "--shard {shard}: {}", text(&o));
        assert!(text(&o).contains(want), "--shard {shard}: {}", text(&o));
    }
    // A Slurm array task picks its block from the environment.
    let o = Command::new(env!("CARGO_BIN_EXE_avis"))
        .args(common)
        .args(["-o", "slurm/f.exr", "--shard", "auto", "--cache", "cache"])
        .current_dir(dir.path())
        .env("XDG_RUNTIME_DIR", dir.path())
        .env("SLURM_ARRAY_TASK_ID", "11")
        .env("SLURM_ARRAY_TASK_MIN", "10")
        .env("SLURM_ARRAY_TASK_COUNT", "2")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(list("slurm"), ["f.0006.exr", "f.0007.exr"]);

    // deploy/slurm.sbatch, run as two array tasks would run it.
    let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
    for task in ["0", "1"] {
        let o = Command::new("bash")
            .arg(deploy.join("slurm.sbatch"))
            .current_dir(dir.path())
            .env("XDG_RUNTIME_DIR", dir.path())
            .env("AVIS", env!("CARGO_BIN_EXE_avis"))
            .env("SCENE", scene)
            .env("OUT", "sbatch/f.exr")
            .env("FLAGS", "--frames 3..8 --size 32x24 --quality draft --backend cpu -q")
            .env("SLURM_ARRAY_TASK_ID", task)
            .env("SLURM_ARRAY_TASK_MIN", "0")
            .env("SLURM_ARRAY_TASK_COUNT", "2")
            .output()
            .unwrap();
        assert!(o.status.success(), "slurm.sbatch task {task}: {}", text(&o));
    }
    // deploy/k8s-indexed-job.yaml's command, as its pods run it (paths under a stand-in /work).
    let yaml = std::fs::read_to_string(deploy.join("k8s-indexed-job.yaml")).unwrap();
    let completions: u32 = yaml
        .lines()
        .find_map(|l| l.trim().strip_prefix("completions:"))
        .and_then(|v| v.trim().parse().ok())
        .expect("completions");
    let command: Vec<String> = yaml
        .lines()
        .find_map(|l| l.trim().strip_prefix("command:"))
        .map(|c| serde_json::from_str(c.trim()).expect("the command is a flow list"))
        .expect("command");
    let shards = command.iter().position(|a| a == "--shards").map(|i| command[i + 1].clone());
    assert_eq!(shards, Some(completions.to_string()), "--shards equals the Job's completions");
    let work = dir.path().join("work");
    std::fs::create_dir_all(work.join("scene")).unwrap();
    std::fs::copy(fixtures().join("scenes/fox_walk.toml"), work.join("scene/fox_walk.toml")).unwrap();
    for d in ["meshes", "gltf", "env"] {
        std::os::unix::fs::symlink(fixtures().join(d), work.join(d)).unwrap();
    }
    for index in 0..completions {
        let args: Vec<String> = command[1..].iter().map(|a| a.replace("/work", work.to_str().unwrap())).collect();
        let o = Command::new(env!("CARGO_BIN_EXE_avis"))
            .args(&args)
            .args(["--frames", "3..8", "--size", "32x24", "--quality", "draft", "--backend", "cpu", "-q"])
            .current_dir(dir.path())
            .env("XDG_RUNTIME_DIR", dir.path())
            .env("JOB_COMPLETION_INDEX", index.to_string())
            .output()
            .unwrap();
        assert!(o.status.success(), "pod {index}: {}", text(&o));
    }
    let k8s: Vec<String> = {
        let mut v: Vec<String> = std::fs::read_dir(work.join("frames"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v.into_iter().map(|n| n.replace("fox_walk", "f")).collect()
    };
    assert_eq!(list("sbatch"), list("whole"));
    assert_eq!(k8s, list("whole"));
    for f in list("whole") {
        let a = std::fs::read(dir.path().join("whole").join(&f)).unwrap();
        assert!(a == std::fs::read(dir.path().join("sbatch").join(&f)).unwrap(), "sbatch {f}");
        let k = work.join("frames").join(f.replace("f.", "fox_walk."));
        assert!(a == std::fs::read(k).unwrap(), "k8s {f}");
    }
}

#[test]
fn frames_are_written_as_they_finish_and_an_interrupted_run_resumes_from_its_cache() {
    let dir = tempfile::tempdir().unwrap();
    let scene = fixtures().join("scenes/fox_walk.toml");
    let scene = scene.to_str().unwrap();
    let common = ["render", scene, "--frames", "0..6", "--size", "32x24", "--quality", "draft", "--backend", "cpu"];
    let whole = avis(&[&common[..], &["-q", "-o", "whole/f.exr"]].concat(), dir.path());
    assert!(whole.status.success(), "{}", text(&whole));
    // Start the run, and kill it once its second frame is on disk: the first frames are written before the last is made.
    let mut child = Command::new(env!("CARGO_BIN_EXE_avis"))
        .args(common)
        .args(["-q", "-o", "cut/f.exr", "--cache", "cache"])
        .current_dir(dir.path())
        .env("XDG_RUNTIME_DIR", dir.path())
        .spawn()
        .unwrap();
    let second = dir.path().join("cut/f.0001.exr");
    let start = std::time::Instant::now();
    while !second.exists() && child.try_wait().unwrap().is_none() && start.elapsed().as_secs() < 300 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let finished_anyway = child.try_wait().unwrap().is_some();
    let _ = child.kill();
    let _ = child.wait();
    assert!(second.exists(), "frame 1 was written while the run went on");
    if !finished_anyway {
        assert!(!dir.path().join("cut/f.0005.exr").exists(), "killed before the last frame");
    }
    // The rerun reads the finished frames' nodes from the cache and ends with the whole run's bytes.
    let o = avis(&[&common[..], &["-o", "cut/f.exr", "--cache", "cache"]].concat(), dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let log = text(&o);
    let from_disk = log.lines().filter(|l| l.contains(".f0000") && l.contains(" disk ")).count();
    assert!(from_disk >= 5, "frame 0's nodes come from the cache:\n{log}");
    for f in 0..6 {
        let name = format!("f.{f:04}.exr");
        let a = std::fs::read(dir.path().join("whole").join(&name)).unwrap();
        assert!(a == std::fs::read(dir.path().join("cut").join(&name)).unwrap(), "{name}");
    }
}

#[test]
fn the_adapter_probe_is_quiet_unless_asked() {
    // `--backend auto` (the default) probes for a hardware adapter; without
    // XDG_RUNTIME_DIR the Vulkan drivers complain on stderr, which a CPU
    // render did not ask to hear.
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_avis"))
        .args(["render", "-q", "--quality", "draft", "--size", "32x24", "-o", "q.exr"])
        .current_dir(dir.path())
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(String::from_utf8_lossy(&o.stderr), "", "stderr must be empty");
    assert!(dir.path().join("q.exr").exists());
}

#[test]
fn outputs_take_their_format_from_the_extension() {
    let dir = tempfile::tempdir().unwrap();
    let base = ["render", "--quality", "draft", "--size", "32x24", "--backend", "cpu", "-q"];
    for (out, magic) in [("a.exr", &b"\x76\x2f\x31\x01"[..]), ("a.png", b"\x89PNG\r\n"), ("a.hdr", b"#?RADIANCE")] {
        let o = avis(&[&base[..], &["-o", out]].concat(), dir.path());
        assert!(o.status.success(), "{out}: {}", text(&o));
        assert!(std::fs::read(dir.path().join(out)).unwrap().starts_with(magic), "{out} has the wrong magic");
    }
    // The EXR carries avis's metadata, and --half halves its pixel data.
    let meta = avis_pipeline::image_out::read_exr_metadata(&std::fs::read(dir.path().join("a.exr")).unwrap()).unwrap();
    let keys: Vec<&str> = meta.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(keys, ["avis_version", "scene", "preset", "frame", "seed"]);
    assert!(meta.contains(&("preset".into(), "draft".into())) && meta.contains(&("frame".into(), "0".into())));
    let o = avis(&[&base[..], &["-o", "h.exr", "--half"]].concat(), dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let (full, half) = (dir.path().join("a.exr"), dir.path().join("h.exr"));
    assert!(std::fs::metadata(&half).unwrap().len() < std::fs::metadata(&full).unwrap().len());
    let (a, h) = (
        avis_pipeline::image_io::read_image_exr(&full).unwrap(),
        avis_pipeline::image_io::read_image_exr(&half).unwrap(),
    );
    for (x, y) in a.pixels.iter().flatten().zip(h.pixels.iter().flatten()) {
        assert!((x - y).abs() <= x.abs() * 1e-3 + 1e-6, "{x} against its f16 {y}");
    }
    // A brighter exposure gives a brighter PNG; a tone map changes it.
    let png = |args: &[&str]| {
        let o = avis(&[&base[..], &["-o", "p.png"], args].concat(), dir.path());
        assert!(o.status.success(), "{}", text(&o));
        avis_pipeline::image_io::decode_png(&std::fs::read(dir.path().join("p.png")).unwrap(), false).unwrap()
    };
    let mean = |i: &avis_pipeline::image_io::RgbaF32| i.pixels.iter().map(|p| p[0] + p[1] + p[2]).sum::<f32>();
    let (plain, bright, aces) = (png(&[]), png(&["--exposure", "1"]), png(&["--tonemap", "aces"]));
    assert!(mean(&bright) > mean(&plain) && mean(&aces) != mean(&plain));
    // Unknown extensions and a PNG with a PNG preview are errors before anything renders.
    let o = avis(&[&base[..], &["-o", "a.jpg"]].concat(), dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains(".exr") && text(&o).contains(".hdr"), "{}", text(&o));
    let o = avis(&[&base[..], &["-o", "b.png", "--png"]].concat(), dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("drop --png") && !dir.path().join("b.png").exists(), "{}", text(&o));
    // The reference writes by extension too.
    let o = avis(&["reference", "--spp", "1", "--size", "16x12", "-o", "r.hdr", "-q"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(std::fs::read(dir.path().join("r.hdr")).unwrap().starts_with(b"#?RADIANCE"));
}

#[test]
fn aa_and_seed_on_the_command_line_equal_the_scene_edited_by_hand() {
    let dir = tempfile::tempdir().unwrap();
    let src = std::fs::read_to_string(fixtures().join("scenes/default.toml")).unwrap();
    let abs = format!("\"{}/", fixtures().display());
    let edited = src
        .replace("aa = 2\n", "aa = 1\n")
        .replace("[camera]", "[quality]\nseed = 7\n\n[camera]")
        .replace("\"../", &abs);
    assert_ne!(edited, src);
    std::fs::write(dir.path().join("edited.toml"), &edited).unwrap();
    let base = ["render", "--quality", "draft", "--size", "48x36", "--backend", "cpu", "-q"];
    let default = fixtures().join("scenes/default.toml");
    let a = avis(
        &[&base[..], &[default.to_str().unwrap(), "--aa", "1", "--seed", "7", "-o", "a.exr"]].concat(),
        dir.path(),
    );
    let b = avis(&[&base[..], &["edited.toml", "-o", "b.exr"]].concat(), dir.path());
    assert!(a.status.success() && b.status.success(), "{}{}", text(&a), text(&b));
    let (a, b) = (
        avis_pipeline::image_io::read_image_exr(&dir.path().join("a.exr")).unwrap(),
        avis_pipeline::image_io::read_image_exr(&dir.path().join("b.exr")).unwrap(),
    );
    assert_eq!(a.pixels, b.pixels, "the overrides render what the edited scene renders");
    let o = avis(&[&base[..], &["--aa", "17"]].concat(), dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("1 to 16"), "{}", text(&o));
}

#[test]
fn json_summaries_thresholds_and_completions() {
    let dir = tempfile::tempdir().unwrap();
    let base = ["render", "--size", "32x24", "--backend", "cpu", "-q"];
    let o = avis(&[&base[..], &["--quality", "draft", "-o", "draft.exr", "--json"]].concat(), dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    assert_eq!(v["preset"], "draft");
    assert_eq!(v["frames"][0]["path"], "draft.exr");
    assert!(v["nodes"].as_array().unwrap().iter().any(|n| n["stage"] == "shading"));
    let o = avis(&[&base[..], &["--quality", "default", "-o", "default.exr"]].concat(), dir.path());
    assert!(o.status.success(), "{}", text(&o));
    // draft against default: the error is measured, then judged against the threshold.
    let cmp = |extra: &[&str]| avis(&[&["compare", "draft.exr", "default.exr"][..], extra].concat(), dir.path());
    let o = cmp(&["--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let e = v["all"]["rel_rmse"].as_f64().unwrap();
    assert!(e > 0.0 && v["failed"] == false && v["geometry"].is_null());
    let below = format!("{}", e * 0.5);
    let above = format!("{}", e * 2.0);
    assert_eq!(cmp(&["--fail-above", &above]).status.code(), Some(0));
    let o = cmp(&["--fail-above", &below]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("above --fail-above"));
    let o = cmp(&["--fail-above", &below, "--json"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()["failed"], true);
    assert_eq!(cmp(&["--fail-above", "-1"]).status.code(), Some(2), "errors stay 2");
    assert_eq!(cmp(&["--fail-above", "0.1", "missing.exr"]).status.code(), Some(2));
    for shell in ["bash", "zsh", "fish"] {
        let o = avis(&["completions", shell], dir.path());
        assert!(o.status.success(), "{shell}: {}", text(&o));
        let script = String::from_utf8_lossy(&o.stdout);
        assert!(script.contains("avis") && script.contains("render") && script.contains("--shard"), "{shell}");
    }
}

#[test]
fn set_overrides_and_a_scene_on_stdin_equal_the_scene_edited_by_hand() {
    let dir = tempfile::tempdir().unwrap();
    let src = std::fs::read_to_string(fixtures().join("scenes/default.toml")).unwrap();
    let abs = format!("\"{}/", fixtures().display());
    let edited = src
        .replace("fov_deg = 40.0", "fov_deg = 50.0")
        .replace("translate = [1.1, 0.4, -0.4]", "translate = [0.8, 0.4, -0.2]")
        .replace("\"../", &abs);
    std::fs::write(dir.path().join("edited.toml"), &edited).unwrap();
    let base = ["render", "--quality", "draft", "--size", "40x30", "--backend", "cpu", "-q"];
    let default = fixtures().join("scenes/default.toml");
    let sets = ["--set", "camera.fov_deg=50", "--set", "objects[1].translate=[0.8, 0.4, -0.2]"];
    let a = avis(&[&base[..], &[default.to_str().unwrap(), "-o", "a.exr"], &sets[..]].concat(), dir.path());
    let b = avis(&[&base[..], &["edited.toml", "-o", "b.exr"]].concat(), dir.path());
    assert!(a.status.success() && b.status.success(), "{}{}", text(&a), text(&b));
    // `render -`: the scene's text on stdin.
    let mut child = Command::new(env!("CARGO_BIN_EXE_avis"))
        .args(base)
        .args(["-", "-o", "c.exr"])
        .current_dir(dir.path())
        .env("XDG_RUNTIME_DIR", dir.path())
        .stdin(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::io::Write::write_all(&mut child.stdin.take().unwrap(), edited.as_bytes()).unwrap();
    assert!(child.wait().unwrap().success());
    let read = |n: &str| avis_pipeline::image_io::read_image_exr(&dir.path().join(n)).unwrap().pixels;
    assert_eq!(read("a.exr"), read("b.exr"), "--set renders what the edited scene renders");
    assert_eq!(read("c.exr"), read("b.exr"), "the scene on stdin renders the same");
    // Checked as the file is, and named as an override.
    for (set, want) in [
        ("quality.sg_lobes=999", "out of range 1..=512"),
        ("objects[7].scale=2", "has 3 entries"),
        ("camera.fov_deg=abc", "camera"),
        ("nonsense", "KEY=VALUE"),
    ] {
        let o = avis(&["plan", "--set", set], dir.path());
        assert_eq!(o.status.code(), Some(2), "--set {set}: {}", text(&o));
        assert!(text(&o).contains(want), "--set {set}: {}", text(&o));
    }
}

#[test]
fn inspect_without_a_display_keeps_the_dump_and_says_where() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_avis"))
        .args(["render", "--quality", "draft", "--size", "16x12", "--backend", "cpu", "-q", "--inspect"])
        .current_dir(dir.path())
        .env("XDG_RUNTIME_DIR", dir.path())
        .env("TMPDIR", dir.path())
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let t = text(&o);
    let kept = t.split("the dump is kept in ").nth(1).and_then(|r| r.split(' ').next()).expect("where the dump is");
    assert!(Path::new(kept).join("manifest.json").exists(), "{t}");
    assert!(dir.path().join("out.exr").exists(), "the image is written too");
}

#[test]
fn the_auto_cache_its_cap_and_the_cache_command() {
    let dir = tempfile::tempdir().unwrap();
    let xdg = dir.path().join("xdg");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_avis"))
            .args(args)
            .current_dir(dir.path())
            .env("XDG_RUNTIME_DIR", dir.path())
            .env("XDG_CACHE_HOME", &xdg)
            .output()
            .unwrap()
    };
    let render = ["render", "--quality", "draft", "--size", "24x18", "--backend", "cpu", "-q", "--cache", "auto"];
    let o = run(&render);
    assert!(o.status.success(), "{}", text(&o));
    let entries = std::fs::read_dir(xdg.join("avis")).unwrap().count();
    assert!(entries > 5, "the auto cache is $XDG_CACHE_HOME/avis ({entries} entries)");
    let o = run(&["cache", "info"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains(&format!("{entries} entries")), "{}", text(&o));
    // A second run reads every node back.
    let o = run(&[&render[..], &["-o", "again.exr"]].concat());
    assert!(o.status.success());
    // Capped: the least recently used go first, down to the cap.
    let o = run(&["cache", "clean", "--max", "200K"]);
    assert!(o.status.success() && text(&o).contains("removed"), "{}", text(&o));
    let bytes: u64 = std::fs::read_dir(xdg.join("avis")).unwrap().map(|e| e.unwrap().metadata().unwrap().len()).sum();
    assert!(bytes <= 200 << 10, "{bytes} bytes left");
    let o = run(&[&render[..], &["--cache-max", "0"]].concat());
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(std::fs::read_dir(xdg.join("avis")).unwrap().count(), 0, "--cache-max 0 leaves nothing");
    let o = run(&["render", "--cache-max", "1G"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--cache"), "{}", text(&o));
    let o = run(&["cache", "clean", "--max", "lots"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn view_refuses_a_bad_preset_and_says_when_no_window_can_open() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_avis"))
            .args(args)
            .current_dir(dir.path())
            .env("XDG_RUNTIME_DIR", dir.path())
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .env_remove("WAYLAND_SOCKET")
            .output()
            .unwrap()
    };
    let o = run(&["view", "--quality", "fast", "--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--quality fast: use one of draft, default, high, ultra"), "{}", text(&o));
    let o = run(&["view", "no_such.toml"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = run(&["view", "--quality", "draft", "--backend", "cpu"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("no window could be opened"), "{}", text(&o));
}

/// A real window: `tools/view-under-xvfb.sh` opens `avis view` under Xvfb,
/// drags it with xdotool, closes it with Escape and checks the camera it
/// printed turned. CI installs Xvfb and xdotool and sets AVIS_REQUIRE_XVFB,
/// so there a missing one fails; elsewhere the test says why it skipped.
#[test]
fn view_under_xvfb_turns_with_a_drag() {
    let have = |tool: &str| {
        Command::new("sh").args(["-c", &format!("command -v {tool}")]).output().is_ok_and(|o| o.status.success())
    };
    if !(have("Xvfb") && have("xdotool")) {
        assert!(
            std::env::var_os("AVIS_REQUIRE_XVFB").is_none(),
            "AVIS_REQUIRE_XVFB is set but Xvfb or xdotool is missing"
        );
        eprintln!("skipped: Xvfb and xdotool are not installed (apt-get install xvfb xdotool)");
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/view-under-xvfb.sh");
    let o = Command::new("bash").arg(script).arg(env!("CARGO_BIN_EXE_avis")).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("[camera]\norigin = "), "{}", text(&o));
}
