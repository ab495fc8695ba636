//! `RunDir`: the files of one run directory, named in one place. The run
//! (`campaign run`, [`super::execute`]) writes them, the worker, the CLI and
//! the report read them.

use std::path::{Path, PathBuf};

/// A run directory and the names of its files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir(PathBuf);

impl RunDir {
    pub fn new(path: impl Into<PathBuf>) -> RunDir {
        RunDir(path.into())
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    /// The spec the worker hands to the run (TOML).
    pub fn spec(&self) -> PathBuf {
        self.0.join("spec.toml")
    }

    /// The finished run's [`super::result::RunResult`] (JSON).
    pub fn result(&self) -> PathBuf {
        self.0.join("result.json")
    }

    /// The running run's [`super::progress::RunProgress`] (JSON), rewritten
    /// every two seconds.
    pub fn progress(&self) -> PathBuf {
        self.0.join("progress.json")
    }

    /// Log of every attempt: worker lines, the run's progress lines, its
    /// standard error.
    pub fn log(&self) -> PathBuf {
        self.0.join("run.log")
    }

    /// The state to resume from (deleted when the run completes).
    pub fn checkpoint(&self) -> PathBuf {
        self.0.join("checkpoint.bin")
    }

    /// The measured packing (`dem::packing::Packing`, JSON).
    pub fn packing(&self) -> PathBuf {
        self.0.join("packing.json")
    }

    /// The packing for ParaView (VTK unstructured grid).
    pub fn packing_vtu(&self) -> PathBuf {
        self.0.join("packing.vtu")
    }

    /// The contact network for ParaView (VTK poly data).
    pub fn contacts_vtp(&self) -> PathBuf {
        self.0.join("contacts.vtp")
    }

    /// One row per contact (CSV).
    pub fn contacts_csv(&self) -> PathBuf {
        self.0.join("contacts.csv")
    }

    /// Frames of the packing during the run (`--dump-every`, VTK).
    pub fn series(&self) -> PathBuf {
        self.0.join("series")
    }

    /// The frames and the final packing as one ParaView collection.
    pub fn pvd(&self) -> PathBuf {
        self.0.join("packing.pvd")
    }
}
