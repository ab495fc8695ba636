//! A time series of the packing for ParaView (`campaign run --dump-every
//! SECONDS`), like LIGGGHTS' `dump custom/vtk`: a `.vtu` frame of the
//! particles every so many simulated seconds in `series/`, and
//! `packing.pvd`, the collection that lists them with their times (the
//! final `packing.vtu` last), which ParaView opens as one animated data set.
//!
//! A frame is written at the end of the first chunk of steps at or after
//! each multiple of the interval, so frames fall within a chunk (200 steps)
//! of their nominal time. Frame times come from the simulation's own step
//! count, so a resumed run writes the frames it had not written yet, and
//! rewrites bit-identical ones at the resume point.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use super::dir::RunDir;
use super::protocol::PackingRun;
use crate::atomic_file::write_atomically;
use crate::dem::output::save_packing_vtu;
use crate::dem::packing::Packing;

/// Digits of the step in a frame's file name.
const STEP_DIGITS: usize = 10;

/// Frames every `every_s` simulated seconds.
#[derive(Debug, Clone)]
pub struct FrameSeries {
    every_s: f64,
    /// Index of the next frame: frame `n` is due at `n · every_s`.
    next: u64,
}

impl FrameSeries {
    /// A series with a positive, finite interval [s], its next frame the
    /// first due after simulated time `now_s` (0 for a fresh run: the
    /// initial state is frame 0).
    pub fn new(every_s: f64, now_s: f64) -> Result<FrameSeries, String> {
        if !(every_s.is_finite() && every_s > 0.0) {
            return Err(format!(
                "--dump-every {every_s}: give a positive number of simulated seconds (e.g. 0.01)"
            ));
        }
        let next = if now_s <= 0.0 {
            0
        } else {
            (now_s / every_s).floor() as u64 + 1
        };
        Ok(FrameSeries { every_s, next })
    }

    /// Write a frame if one is due at the run's current time; returns
    /// whether it did.
    pub fn after_chunk(&mut self, run: &PackingRun, dir: &Path) -> io::Result<bool> {
        if run.sim.time + 1e-12 < self.next as f64 * self.every_s {
            return Ok(false);
        }
        let packing = Packing::of(&run.sim);
        let path = frame_path(dir, run.sim.step);
        std::fs::create_dir_all(RunDir::new(dir).series())?;
        save_packing_vtu(&packing, None, &path)?;
        self.next = (run.sim.time / self.every_s).floor() as u64 + 1;
        Ok(true)
    }
}

/// `series/packing_<step>.vtu`.
fn frame_path(dir: &Path, step: u64) -> PathBuf {
    RunDir::new(dir)
        .series()
        .join(format!("packing_{step:0STEP_DIGITS$}.vtu"))
}

/// The frames in `dir/series/`, by step (none when there is no such
/// folder: a run resumed with `--dump-every` near its end may have had no
/// frame due).
fn frames(dir: &Path) -> io::Result<Vec<(u64, String)>> {
    let series = RunDir::new(dir).series();
    let mut out = Vec::new();
    if !series.is_dir() {
        return Ok(out);
    }
    for entry in std::fs::read_dir(series)? {
        let name = entry?.file_name().to_string_lossy().into_owned();
        let step = name
            .strip_prefix("packing_")
            .and_then(|s| s.strip_suffix(".vtu"))
            .and_then(|s| s.parse::<u64>().ok());
        if let Some(step) = step {
            out.push((step, name));
        }
    }
    out.sort();
    Ok(out)
}

/// Write `packing.pvd`: every frame of `series/` at `step · dt_s`, then the
/// final `packing.vtu` at `final_time_s` (when it exists).
pub fn write_collection(dir: &Path, dt_s: f64, final_time_s: f64) -> io::Result<()> {
    let files = RunDir::new(dir);
    let mut entries: Vec<(f64, String)> = frames(dir)?
        .into_iter()
        .map(|(step, name)| (step as f64 * dt_s, format!("series/{name}")))
        .collect();
    if files.packing_vtu().exists() {
        entries.push((final_time_s, "packing.vtu".into()));
    }
    write_atomically(&files.pvd(), |w| {
        writeln!(w, "<?xml version=\"1.0\"?>")?;
        writeln!(
            w,
            "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">"
        )?;
        writeln!(w, "  <Collection>")?;
        for (t, file) in &entries {
            writeln!(
                w,
                "    <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{file}\"/>"
            )?;
        }
        writeln!(w, "  </Collection>")?;
        writeln!(w, "</VTKFile>")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_collection_without_frames_lists_the_final_packing_only() {
        let dir = std::env::temp_dir().join(format!("gc-series-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(RunDir::new(&dir).packing_vtu(), "<VTKFile/>").unwrap();
        write_collection(&dir, 1e-5, 0.5).unwrap();
        let pvd = std::fs::read_to_string(RunDir::new(&dir).pvd()).unwrap();
        assert_eq!(pvd.matches("<DataSet").count(), 1, "{pvd}");
        assert!(pvd.contains("timestep=\"5e-1\"") && pvd.contains("file=\"packing.vtu\""));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_next_frame_follows_the_time_and_bad_intervals_are_refused() {
        assert_eq!(FrameSeries::new(0.01, 0.0).unwrap().next, 0);
        assert_eq!(FrameSeries::new(0.01, 0.0301).unwrap().next, 4);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let err = FrameSeries::new(bad, 0.0).unwrap_err();
            assert!(err.contains("positive number"), "{err}");
        }
    }
}
