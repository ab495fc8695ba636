//! The simulator: spherocylinder-cluster particles, their contacts with each
//! other and with walls, and rigid-body dynamics (docs/spec.md §3).

pub mod body;
pub mod checkpoint;
pub mod contact;
pub mod integrate;
pub mod material;
pub mod neighbors;
pub mod output;
pub mod packing;
pub mod scene;
pub mod scene_file;
pub mod shape;
pub mod stage_timer;
pub mod team;
pub mod walls;
