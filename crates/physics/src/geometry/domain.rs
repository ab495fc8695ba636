//! `Domain`: the four simulation domains of the study (docs/spec.md §4) and
//! their paper defaults. Next to `ShapeKind` because both are plain
//! vocabulary that every layer (geometry of the packing, the run, the
//! analysis, the campaign) shares.

use serde::{Deserialize, Serialize};

use super::ShapeKind;

/// The four domains of docs/spec.md §4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Domain {
    /// Box `x ∈ [0, W]`, planar particles (crosses).
    #[serde(rename = "2d")]
    TwoD,
    /// Box `W × H × T`, `T = (1 + p) L`.
    #[serde(rename = "pseudo2d-T1")]
    Pseudo2dT1,
    /// Box `W × H × T`, `T = 2 (1 + p) L`.
    #[serde(rename = "pseudo2d-T2")]
    Pseudo2dT2,
    /// Cylinder of diameter `D` along `y`.
    #[serde(rename = "3d")]
    ThreeD,
}

impl Domain {
    /// All domains, in the paper's order.
    pub const ALL: [Domain; 4] = [
        Domain::TwoD,
        Domain::Pseudo2dT1,
        Domain::Pseudo2dT2,
        Domain::ThreeD,
    ];

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Domain::TwoD => "2d",
            Domain::Pseudo2dT1 => "pseudo2d-T1",
            Domain::Pseudo2dT2 => "pseudo2d-T2",
            Domain::ThreeD => "3d",
        }
    }

    /// The shape used in the paper: crosses in 2D, stars elsewhere.
    pub fn default_shape(self) -> ShapeKind {
        match self {
            Domain::TwoD => ShapeKind::Cross,
            _ => ShapeKind::Star,
        }
    }

    /// Default width over nominal length: 30 L for boxes, a cylinder of
    /// diameter 10 L (docs/spec.md §4).
    pub fn default_width_over_length(self) -> f64 {
        match self {
            Domain::ThreeD => 10.0,
            _ => 30.0,
        }
    }

    /// Whether particles move in the plane only.
    pub fn is_planar(self) -> bool {
        self == Domain::TwoD
    }
}

impl std::fmt::Display for Domain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Domain {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Domain::ALL
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| {
                format!("unknown domain '{s}': choose one of 2d, pseudo2d-T1, pseudo2d-T2, 3d")
            })
    }
}
