//! Every artifact that flows along an edge of the DAG (ARCHITECTURE §3).
//!
//! An artifact is plain data: serde types with no behaviour beyond lookups
//! that every consumer needs (the environment map's bilinear lookup, an
//! image's pixel access). The stages compute them; the codec stores them;
//! the inspector and `avis export` read them. [`AnyArtifact`] is the closed
//! set of all of them, keyed by [`ArtifactKind`], so that dumps, replay and
//! the inspector can handle any node's output without knowing its stage.

mod brdf_sg_table;
mod camera;
mod environment;
pub mod image;
mod lighting_sg;
mod material;
pub mod packed;
mod posed_scene;
mod rig;
mod sample_set;
mod scene_asset;
mod shading_visibility;
mod visibility;

pub use brdf_sg_table::{BrdfFitEntry, BrdfLobe, BrdfSgTable};
pub use camera::Camera;
pub use environment::{EnvTransform, EnvironmentMap, direction_of_uv, uv_of_direction};
pub use image::Image;
pub use lighting_sg::{FitResidual, LightingSg, ResidualLevel, SgLobe};
pub use material::{ALPHA_RANGE, BrdfParams, ColorParam, Fresnel, Material, ScalarParam, Texture};
pub use posed_scene::{Aabb, PosedObject, PosedScene};
pub use rig::{Channel, ChannelPath, Clip, Deform, Interpolation, ROOT, Rig, RigNode, RigPose, Skin};
pub use sample_set::{NO_PARENT, Sample, SampleSet};
pub use scene_asset::{Keyframe, Mesh, ObjectDesc, SceneAsset, Trs};
pub use shading_visibility::{Cell, CellBoundary, ShadingPoint, ShadingVisibility};
pub use visibility::{MapLayout, Ssdf, VisibilityMaps};

use serde::{Serialize, de::DeserializeOwned};
use std::fmt::Debug;

/// A value that can flow along a DAG edge and be stored by the codec.
pub trait Artifact: Serialize + DeserializeOwned + Clone + Debug + Send + Sync + 'static {
    /// The tag written into artifact file headers.
    const KIND: ArtifactKind;
    /// Wraps the value into the closed set of artifacts.
    fn into_any(self) -> AnyArtifact;
    /// Borrows the value back out, if `any` holds this type.
    fn from_any(any: &AnyArtifact) -> Option<&Self>;
}

macro_rules! artifact_set {
    ($($ty:ident = $tag:literal, $file:literal;)*) => {
        /// The type of an artifact, as written in file headers and manifests.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
        pub enum ArtifactKind { $(#[doc = concat!("[`", stringify!($ty), "`]")] $ty,)* }

        impl ArtifactKind {
            /// Every kind, in tag order.
            pub const ALL: &'static [ArtifactKind] = &[$(ArtifactKind::$ty,)*];

            /// The stable numeric tag of the kind (never reused).
            pub fn tag(self) -> u16 {
                match self { $(ArtifactKind::$ty => $tag,)* }
            }

            /// The kind with the given tag.
            pub fn from_tag(tag: u16) -> Option<Self> {
                match tag { $($tag => Some(ArtifactKind::$ty),)* _ => None }
            }

            /// The type name, e.g. `"VisibilityMaps"`.
            pub fn name(self) -> &'static str {
                match self { $(ArtifactKind::$ty => stringify!($ty),)* }
            }

            /// A short snake-case name used in file names, e.g. `"visibility_maps"`.
            pub fn file_stem(self) -> &'static str {
                match self { $(ArtifactKind::$ty => $file,)* }
            }
        }

        /// Any artifact: the closed set of values the DAG carries.
        #[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
        pub enum AnyArtifact { $(#[doc = concat!("A [`", stringify!($ty), "`].")] $ty($ty),)* }

        impl AnyArtifact {
            /// The kind of the value held.
            pub fn kind(&self) -> ArtifactKind {
                match self { $(AnyArtifact::$ty(_) => ArtifactKind::$ty,)* }
            }

            /// Encodes the inner value (without the enum tag) as the codec payload.
            pub(crate) fn encode_payload(&self) -> Result<Vec<u8>, bincode::error::EncodeError> {
                match self {
                    $(AnyArtifact::$ty(v) => bincode::serde::encode_to_vec(v, crate::codec::payload_config()),)*
                }
            }

            /// Encodes the inner value, as [`AnyArtifact::encode_payload`] does, into `writer`.
            pub(crate) fn encode_payload_into<W: bincode::enc::write::Writer>(
                &self,
                writer: W,
            ) -> Result<(), bincode::error::EncodeError> {
                match self {
                    $(AnyArtifact::$ty(v) => bincode::serde::encode_into_writer(v, writer, crate::codec::payload_config()),)*
                }
            }

            /// Decodes a payload of the given kind.
            pub(crate) fn decode_payload(kind: ArtifactKind, bytes: &[u8]) -> Result<Self, bincode::error::DecodeError> {
                match kind {
                    $(ArtifactKind::$ty => {
                        let (v, used): ($ty, usize) = bincode::serde::decode_from_slice(bytes, crate::codec::payload_config())?;
                        if used != bytes.len() {
                            return Err(bincode::error::DecodeError::OtherString(format!(
                                "{} trailing bytes after the payload", bytes.len() - used)));
                        }
                        Ok(AnyArtifact::$ty(v))
                    })*
                }
            }

            /// The value as JSON (for `avis export --to json` and for comparisons).
            pub fn to_json(&self) -> serde_json::Value {
                match self {
                    $(AnyArtifact::$ty(v) => serde_json::to_value(v).unwrap_or(serde_json::Value::Null),)*
                }
            }

            /// The inner value through a serde serializer (the comparisons' flat walk).
            pub(crate) fn serialize_with<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                match self {
                    $(AnyArtifact::$ty(v) => serde::Serialize::serialize(v, s),)*
                }
            }
        }

        $(impl Artifact for $ty {
            const KIND: ArtifactKind = ArtifactKind::$ty;
            fn into_any(self) -> AnyArtifact { AnyArtifact::$ty(self) }
            fn from_any(any: &AnyArtifact) -> Option<&Self> {
                match any { AnyArtifact::$ty(v) => Some(v), #[allow(unreachable_patterns)] _ => None }
            }
        })*
    };
}

artifact_set! {
    SceneAsset = 1, "scene_asset";
    EnvironmentMap = 2, "environment_map";
    PosedScene = 3, "posed_scene";
    Camera = 4, "camera";
    LightingSg = 5, "lighting_sg";
    BrdfSgTable = 6, "brdf_sg_table";
    SampleSet = 7, "sample_set";
    VisibilityMaps = 8, "visibility_maps";
    Ssdf = 9, "ssdf";
    ShadingVisibility = 10, "shading_visibility";
    Image = 11, "image";
}
