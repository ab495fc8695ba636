//! Geometry of spherocylinders and their clusters. Nothing here can fail:
//! functions return values (never NaN) or `Option`.

mod domain;
pub mod segment;
pub mod union;

pub use domain::Domain;

use serde::{Deserialize, Serialize};

/// The three particle shapes of the study (docs/spec.md §2). In the body frame every
/// element is centred on the origin: a cross has arms along `x` and `y`
/// (plane normal `z`), a star has arms along `x`, `y` and `z`, a sphere is one
/// element of zero segment length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    Sphere,
    Cross,
    Star,
}

impl ShapeKind {
    /// Number of spherocylinder elements (arms) of the shape.
    pub fn element_count(self) -> usize {
        match self {
            ShapeKind::Sphere => 1,
            ShapeKind::Cross => 2,
            ShapeKind::Star => 3,
        }
    }

    /// Lower-case name as used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Sphere => "sphere",
            ShapeKind::Cross => "cross",
            ShapeKind::Star => "star",
        }
    }
}

impl std::fmt::Display for ShapeKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ShapeKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sphere" => Ok(ShapeKind::Sphere),
            "cross" => Ok(ShapeKind::Cross),
            "star" => Ok(ShapeKind::Star),
            other => Err(format!(
                "unknown shape '{other}': choose one of sphere, cross, star"
            )),
        }
    }
}
