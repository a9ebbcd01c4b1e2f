//! The Mitsuba 3 on this machine: a `python3` that can `import mitsuba` and
//! set the variant asked for, found in this order: the path given
//! (`--mitsuba-python`), `AVIS_MITSUBA_PYTHON`, the virtual environment
//! that `tools/install-mitsuba.sh` makes, `python3` on the `PATH`. Dr.Jit's
//! LLVM variants need libLLVM (19 on Debian 12: 14 is "too old" and 15/16
//! abort): `DRJIT_LIBLLVM_PATH`, or the copy the install script unpacks.
//!
//! A render is one whole process (`mitsuba` through that Python), timed
//! from spawn to exit, as a user would run it.

use crate::artifact::Image;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// How to install Mitsuba, for error messages.
pub const INSTALL_HINT: &str = "install it with `bash tools/install-mitsuba.sh` (pip mitsuba==3.9.1 in a venv under \
     ~/.cache/avis-mitsuba, plus Debian's libLLVM 19 unpacked beside it), or name a Python that has it with \
     --mitsuba-python PATH or AVIS_MITSUBA_PYTHON";

/// A Mitsuba failure.
#[derive(Debug, thiserror::Error)]
pub enum MitsubaError {
    /// No Python that can run the variant.
    #[error("no Mitsuba 3 that runs {variant} was found (tried: {tried}): {INSTALL_HINT}")]
    NotFound {
        /// The variant asked for.
        variant: String,
        /// Each Python tried and why it failed.
        tried: String,
    },
    /// A render failed.
    #[error("Mitsuba failed to render {scene} ({variant}, {spp} spp): {message}")]
    Render {
        /// The scene XML.
        scene: PathBuf,
        /// The variant.
        variant: String,
        /// The sample count.
        spp: u32,
        /// Its exit status and the end of what it printed.
        message: String,
    },
}

/// The install script's folder: `$XDG_CACHE_HOME/avis-mitsuba`, else `~/.cache/avis-mitsuba`.
pub fn install_dir() -> Option<PathBuf> {
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(cache.join("avis-mitsuba"))
}

/// A Python that runs Mitsuba 3.
#[derive(Clone, Debug)]
pub struct Mitsuba {
    /// The interpreter.
    pub python: PathBuf,
    /// libLLVM for Dr.Jit's LLVM variants, when one was found.
    pub libllvm: Option<PathBuf>,
    /// `mitsuba.__version__`.
    pub version: String,
    /// The variant it was checked with.
    pub variant: String,
}

/// The last `n` lines of a process's output, for messages.
fn tail(bytes: &[u8], n: usize) -> String {
    let text = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join(" | ")
}

impl Mitsuba {
    /// The first candidate that imports Mitsuba and sets `variant`
    /// (`llvm_ad_rgb`, `scalar_rgb`, …); `explicit` is `--mitsuba-python`.
    pub fn find(explicit: Option<&Path>, variant: &str) -> Result<Mitsuba, MitsubaError> {
        let mut candidates: Vec<PathBuf> = Vec::new();
        if let Some(p) = explicit {
            candidates.push(p.to_path_buf());
        } else {
            if let Some(p) = std::env::var_os("AVIS_MITSUBA_PYTHON").filter(|v| !v.is_empty()) {
                candidates.push(PathBuf::from(p));
            }
            if let Some(d) = install_dir() {
                let venv = d.join("venv/bin/python");
                if venv.exists() {
                    candidates.push(venv);
                }
            }
            candidates.push(PathBuf::from("python3"));
        }
        let libllvm =
            std::env::var_os("DRJIT_LIBLLVM_PATH").filter(|v| !v.is_empty()).map(PathBuf::from).or_else(|| {
                let lib = install_dir()?.join("llvm19/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1");
                lib.exists().then_some(lib)
            });
        let mut tried = Vec::new();
        for python in candidates {
            let mut cmd = Command::new(&python);
            cmd.arg("-c").arg(format!("import mitsuba as mi; mi.set_variant('{variant}'); print(mi.__version__)"));
            if let Some(lib) = &libllvm {
                cmd.env("DRJIT_LIBLLVM_PATH", lib);
            }
            match cmd.output() {
                Ok(out) if out.status.success() => {
                    let version = String::from_utf8_lossy(&out.stdout).trim().to_string();
                    return Ok(Mitsuba { python, libllvm, version, variant: variant.to_string() });
                }
                Ok(out) => tried.push(format!("{}: {}", python.display(), tail(&out.stderr, 1))),
                Err(e) => tried.push(format!("{}: {e}", python.display())),
            }
        }
        Err(MitsubaError::NotFound { variant: variant.to_string(), tried: tried.join("; ") })
    }

    /// Renders `xml` at `spp` with `sampler` (`independent`, `ldsampler`, …)
    /// and `seed` into `out` (OpenEXR) as one process; returns the image
    /// and the process's wall time in seconds.
    pub fn render(
        &self,
        xml: &Path,
        spp: u32,
        sampler: &str,
        seed: u64,
        out: &Path,
    ) -> Result<(Image, f64), MitsubaError> {
        let fail = |message: String| MitsubaError::Render {
            scene: xml.to_path_buf(),
            variant: self.variant.clone(),
            spp,
            message,
        };
        // A stale image must not pass for this render's.
        let _ = std::fs::remove_file(out);
        let mut cmd = Command::new(&self.python);
        cmd.arg("-c")
            .arg("import sys; from mitsuba.cli import _main; sys.argv[0] = 'mitsuba'; sys.exit(_main())")
            .args(["-m", &self.variant])
            .args(["-D", &format!("spp={spp}"), "-D", &format!("sampler={sampler}"), "-D", &format!("seed={seed}")])
            .arg("-o")
            .arg(out)
            .arg(xml);
        if let Some(lib) = &self.libllvm {
            cmd.env("DRJIT_LIBLLVM_PATH", lib);
        }
        let start = Instant::now();
        let output = cmd.output().map_err(|e| fail(format!("cannot start {}: {e}", self.python.display())))?;
        let secs = start.elapsed().as_secs_f64();
        if !output.status.success() {
            return Err(fail(format!("{}: {}", output.status, tail(&output.stderr, 3))));
        }
        if !out.exists() {
            let said = [tail(&output.stdout, 3), tail(&output.stderr, 3)].join(" ");
            return Err(fail(format!("it wrote no image ({})", said.trim())));
        }
        let image = crate::image_io::read_image_exr(out).map_err(|e| fail(e.to_string()))?;
        Ok((image, secs))
    }
}
