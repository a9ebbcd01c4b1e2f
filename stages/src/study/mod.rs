//! The accuracy-vs-time study behind `avis bench` (ARCHITECTURE §8): renders a
//! scene's reference once, then the pipeline under each preset and each
//! swept knob, and measures time per stage and error against the
//! reference (over all pixels and over the geometry pixels).

pub mod bench;
pub mod corpus;
pub mod mask;
pub mod report;
pub mod run;
pub mod versus;

pub use mask::geometry_mask;
pub use run::{ReferenceRequest, Rendered, StudyError, Switches, frame_options, reference_frame, render_frame};
