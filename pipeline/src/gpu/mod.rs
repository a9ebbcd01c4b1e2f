//! The GPU context: one lazily created wgpu device shared by every stage,
//! and a small helper for "upload buffers, dispatch one compute shader,
//! read back the results" — the shape of every GPU twin in avis.
//!
//! On a machine without an adapter, [`GpuContext::shared`] returns
//! [`GpuError::NoAdapter`]; tests go through [`GpuContext::for_test`], which
//! skips them (or fails them under `AVIS_REQUIRE_GPU`), and the CLI's `--backend gpu` fails with that message. Mesa's lavapipe (Debian
//! `mesa-vulkan-drivers`) is a real Vulkan adapter and is what CI uses.

mod dispatch;

pub use dispatch::{Binding, ComputeKernel};

use std::sync::OnceLock;

/// Why no GPU work could be done.
#[derive(Debug, Clone, thiserror::Error)]
pub enum GpuError {
    /// No wgpu adapter on this machine.
    #[error(
        "no GPU adapter: {0} (install a Vulkan driver, e.g. Debian's mesa-vulkan-drivers for lavapipe, or use --backend cpu)"
    )]
    NoAdapter(String),
    /// The adapter refused to create a device.
    #[error("GPU device request failed: {0}")]
    Device(String),
    /// A shader failed validation or a dispatch failed.
    #[error("GPU error in {kernel}: {message}")]
    Dispatch {
        /// Kernel label.
        kernel: String,
        /// wgpu's message.
        message: String,
    },
}

/// The shared device and queue.
pub struct GpuContext {
    /// The wgpu device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Which adapter it runs on (name, backend, driver).
    pub adapter_info: wgpu::AdapterInfo,
    pub(crate) pipelines: std::sync::Mutex<
        std::collections::HashMap<(crate::Digest, String), (wgpu::ComputePipeline, wgpu::BindGroupLayout)>,
    >,
}

static SHARED: OnceLock<Result<GpuContext, GpuError>> = OnceLock::new();

/// Whether creating the context may print what the drivers write to the
/// process's stderr (see [`GpuContext::set_quiet_probe`]).
static QUIET_PROBE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// The environment variable under which a GPU test fails instead of
/// skipping when no adapter loads (`.ci/run` sets it; any value but `0`
/// or empty counts).
pub const REQUIRE_GPU_VAR: &str = "AVIS_REQUIRE_GPU";

/// Whether [`REQUIRE_GPU_VAR`] asks for an adapter.
pub fn gpu_required() -> bool {
    std::env::var_os(REQUIRE_GPU_VAR).is_some_and(|v| !v.is_empty() && v != "0")
}

impl GpuContext {
    /// The process-wide context, created on first use.
    pub fn shared() -> Result<&'static GpuContext, GpuError> {
        SHARED
            .get_or_init(|| {
                if QUIET_PROBE.load(std::sync::atomic::Ordering::Relaxed) {
                    quiet::without_stderr(Self::create)
                } else {
                    Self::create()
                }
            })
            .as_ref()
            .map_err(Clone::clone)
    }

    /// The shared context for a test of a GPU twin. Without an adapter it
    /// prints `<test>: skipped: no GPU adapter (…)` and returns `None`, so
    /// a developer machine without Vulkan still runs the rest; with
    /// [`REQUIRE_GPU_VAR`] set (CI sets it) it panics naming the missing
    /// adapter instead, so that CI cannot pass by skipping every GPU test.
    pub fn for_test(test: &str) -> Option<&'static GpuContext> {
        match Self::shared() {
            Ok(gpu) => Some(gpu),
            Err(e) if gpu_required() => {
                panic!("{test}: {REQUIRE_GPU_VAR} is set and no GPU adapter loads: {e}")
            }
            Err(e) => {
                println!("{test}: skipped: no GPU adapter ({e}); set {REQUIRE_GPU_VAR}=1 to make this a failure");
                None
            }
        }
    }

    /// With `true`, creating the context silences the process's stderr
    /// meanwhile: the Vulkan loader and Mesa's drivers write there
    /// directly (`XDG_RUNTIME_DIR is invalid or not set`, twice, in a
    /// container), which a CPU render under `--backend auto` did not ask
    /// to hear. The CLI sets it unless a GPU is asked for or `-v` is given;
    /// the context's own errors are still returned.
    pub fn set_quiet_probe(quiet: bool) {
        QUIET_PROBE.store(quiet, std::sync::atomic::Ordering::Relaxed);
    }

    /// Whether a hardware adapter exists: what `--backend auto` asks before
    /// it runs a GPU twin. A software adapter (wgpu's device type `Cpu`:
    /// Mesa's lavapipe, SwiftShader, WARP) runs the twins on the same cores
    /// as the rayon twins and several times slower than they do
    /// (docs/speed.md), so `auto` takes the CPU there; `--backend
    /// gpu` still runs on it, which is how CI tests the twins.
    pub fn hardware_available() -> bool {
        Self::shared().is_ok_and(|gpu| !gpu.is_software())
    }

    /// Whether this context's adapter is a software rasteriser on the CPU.
    pub fn is_software(&self) -> bool {
        self.adapter_info.device_type == wgpu::DeviceType::Cpu
    }

    fn create() -> Result<GpuContext, GpuError> {
        // Vulkan, Metal and DX12 only: without a Vulkan driver wgpu would
        // fall back to an OpenGL adapter (Mesa's llvmpipe through EGL) whose
        // compute support is downlevel and that CI does not test, so a
        // missing Vulkan driver would pass unseen. `WGPU_BACKEND=gl` still
        // picks it on purpose.
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::PRIMARY;
        let instance = wgpu::Instance::new(desc.with_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let mut limits = wgpu::Limits::downlevel_defaults();
        let supported = adapter.limits();
        limits.max_storage_buffer_binding_size = supported.max_storage_buffer_binding_size;
        limits.max_buffer_size = supported.max_buffer_size;
        limits.max_storage_buffers_per_shader_stage = supported.max_storage_buffers_per_shader_stage.min(16);
        limits.max_compute_workgroups_per_dimension = supported.max_compute_workgroups_per_dimension;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("avis"),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        tracing::info!(adapter = %adapter_info.name, backend = ?adapter_info.backend, "GPU context created");
        Ok(GpuContext { device, queue, adapter_info, pipelines: Default::default() })
    }

    /// One line naming the adapter, for logs and manifests.
    pub fn describe(&self) -> String {
        format!("{} ({:?}, {})", self.adapter_info.name, self.adapter_info.backend, self.adapter_info.driver)
    }
}

mod quiet {
    /// Runs `f` with file descriptor 2 pointed at /dev/null, then restores it.
    #[cfg(unix)]
    pub fn without_stderr<R>(f: impl FnOnce() -> R) -> R {
        use std::os::fd::AsRawFd;
        let Ok(null) = std::fs::OpenOptions::new().write(true).open("/dev/null") else { return f() };
        // SAFETY: dup and dup2 on the process's own stderr and a file we
        // hold open; the saved descriptor is restored and closed below.
        let saved = unsafe { libc::dup(2) };
        if saved < 0 {
            return f();
        }
        unsafe { libc::dup2(null.as_raw_fd(), 2) };
        let out = f();
        // SAFETY: as above; `saved` is a descriptor this function owns.
        unsafe {
            libc::dup2(saved, 2);
            libc::close(saved);
        }
        out
    }

    /// Elsewhere the probe is not silenced.
    #[cfg(not(unix))]
    pub fn without_stderr<R>(f: impl FnOnce() -> R) -> R {
        f()
    }
}
