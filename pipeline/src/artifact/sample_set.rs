//! `SampleSet`: the visibility sample points of stage 3 (two-level adaptive sampling).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// `parent` of a level-1 sample.
pub const NO_PARENT: u32 = u32::MAX;

/// One sample point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Index of the object the sample lies on.
    pub object: u32,
    /// Position in the object's space (samples on moving objects live there).
    pub position_object: Vec3,
    /// Unit geometric normal in object space.
    pub normal_object: Vec3,
    /// World position at the frame the set was posed for.
    pub position: Vec3,
    /// World unit normal at that frame.
    pub normal: Vec3,
    /// Refinement level: 1 for the base spacing, 2 and up for inserted samples.
    pub level: u8,
    /// Index of the sample whose disagreement caused this one, or [`NO_PARENT`].
    pub parent: u32,
    /// Local spacing: the radius within which this sample's SSDF is trusted.
    pub spacing: f32,
}

/// All samples of a frame with their neighbour lists (CSR).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleSet {
    /// The samples; level-1 samples first.
    pub samples: Vec<Sample>,
    /// `samples.len() + 1` offsets into `neighbours`.
    pub neighbour_offsets: Vec<u32>,
    /// Neighbour indices, sample by sample.
    pub neighbours: Vec<u32>,
    /// The base (level-1) spacing in world units.
    pub base_spacing: f32,
    /// The seed the set was drawn with.
    pub seed: u64,
}

impl SampleSet {
    /// Neighbours of sample `i`.
    pub fn neighbours_of(&self, i: usize) -> &[u32] {
        let (a, b) = (self.neighbour_offsets[i] as usize, self.neighbour_offsets[i + 1] as usize);
        &self.neighbours[a..b]
    }

    /// How many samples have each level (index = level).
    pub fn count_per_level(&self) -> Vec<usize> {
        let max = self.samples.iter().map(|s| s.level as usize).max().unwrap_or(0);
        let mut c = vec![0; max + 1];
        for s in &self.samples {
            c[s.level as usize] += 1;
        }
        c
    }
}
