//! The accuracy-vs-time study behind `avis bench` (ARCHITECTURE §8): renders a
//! scene's reference once, then the pipeline under each preset and each
//! swept knob, and measures time per stage and error against the
//! reference (over all pixels and over the geometry pixels). Its own crate,
//! so that `avis render` builds neither the charts (plotters) nor the ꟻLIP
//! metric (a C++ build): the CLI takes it behind its default `bench`
//! feature.

pub mod bench;
pub mod corpus;
pub mod report;
pub mod versus;

/// What the study can fail with.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A frame of the pipeline or of the reference failed.
    #[error(transparent)]
    Render(#[from] avis_stages::render::RenderError),
    /// A node failed.
    #[error(transparent)]
    Exec(#[from] avis_pipeline::executor::ExecError),
    /// Two runs of one configuration gave different images (a bug: the
    /// pipeline is deterministic, whatever the thread count).
    #[error("bench --repeat: {0} gave another image than the first run; please report this with the scene")]
    Nondeterministic(String),
    /// `--against-mitsuba`: the export, Mitsuba or an avis run failed.
    #[error("--against-mitsuba: {0}")]
    Versus(#[from] versus::VersusError),
}
