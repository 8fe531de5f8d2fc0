//! The next stage of a commissioning: what a build from a crane's
//! recordings still lacks. A bake asks its sessions stage by stage (the
//! tracking sessions, then the plays of each table it makes from what the
//! earlier stages recorded: the load fit's, the calibration's, the start
//! check's and validation's, the oil points'), and every play of a stage is
//! asked before any of them is used, so a build from an incomplete folder
//! can say exactly which sessions the technician records next: the missing
//! tracking sessions, or the table to flash and the plays to run with it.

use std::sync::Mutex;

use crane_motions::plan::Plan;

use crate::build::bake::{bake_with, BakeSettings};
use crate::build::digest::sha256_hex;
use crate::build::recording::Recorded;
use crate::build::sessions::{
    CraneDescription, RunRequest, SessionLog, Sessions, TrackRequest, TrackingLog,
};
use crate::build::trim_design::ValveInverse;
use crate::error::SimError;
use crane_core::table::FINGERPRINT_LEN;

/// What a build from the recordings needs next.
#[derive(Debug, Clone, PartialEq)]
pub enum Stage {
    /// Every session is recorded: the build writes the table.
    Complete,
    /// These tracking sessions of the commissioning plan are missing.
    Tracking(Vec<TrackRequest>),
    /// These plays of `table` (unsigned) are missing, in kind and index
    /// order: the stage to play next.
    Plays {
        /// The table to flash for them.
        table: Vec<u8>,
        /// The plays to run with it.
        requests: Vec<RunRequest>,
    },
}

/// The recordings' sessions, with the ones they lack noted (asked, but no
/// file there) and refused.
struct Noting<'a> {
    recorded: &'a Recorded,
    tracking: Mutex<Vec<TrackRequest>>,
    plays: Mutex<Vec<(Vec<u8>, RunRequest)>>,
}

fn missing(what: String) -> SimError {
    SimError::Invalid(format!("no recording of {what}"))
}

fn poisoned<T>(_: T) -> SimError {
    SimError::Invalid("commissioning stage: a thread panicked".into())
}

impl Sessions for Noting<'_> {
    fn track(&self, plan: &[u8], request: &TrackRequest) -> Result<TrackingLog, SimError> {
        let path = self.recorded.from.tracking_path(request);
        if !path.exists() {
            self.tracking.lock().map_err(poisoned)?.push(*request);
            return Err(missing(path.display().to_string()));
        }
        self.recorded.track(plan, request)
    }

    fn play(&self, table: &[u8], request: &RunRequest) -> Result<SessionLog, SimError> {
        let path = self.recorded.from.play_path(table, request);
        if !path.exists() {
            self.plays
                .lock()
                .map_err(poisoned)?
                .push((table.to_vec(), *request));
            return Err(missing(path.display().to_string()));
        }
        self.recorded.play(table, request)
    }
}

/// Builds `plan` from `recorded` as `crane-sim build` does, and says what
/// the recordings lack: nothing (the build completes), the tracking
/// sessions missing, or the first table whose plays are missing with those
/// plays. A recording that is there but refused is the build's error, as
/// in `crane-sim build`.
pub fn next_stage(
    plan: Plan,
    recorded: &Recorded,
    nominal: &dyn ValveInverse,
    crane: &CraneDescription<'_>,
    settings: &BakeSettings,
    fingerprint: [u8; FINGERPRINT_LEN],
) -> Result<Stage, SimError> {
    let noting = Noting {
        recorded,
        tracking: Mutex::new(Vec::new()),
        plays: Mutex::new(Vec::new()),
    };
    let built = bake_with(plan, &noting, nominal, crane, settings, fingerprint);
    let mut tracking = noting.tracking.into_inner().map_err(poisoned)?;
    let mut plays = noting.plays.into_inner().map_err(poisoned)?;
    if !tracking.is_empty() {
        tracking.sort_by_key(|r| (r.load_point, r.repeat));
        return Ok(Stage::Tracking(tracking));
    }
    // the stage: the table of the first play missing in the bake's order
    plays.sort_by_key(|(_, r)| (r.kind, r.index));
    let Some((table, _)) = plays.first().cloned() else {
        return built.map(|_| Stage::Complete);
    };
    let sha = sha256_hex(&table);
    let requests = plays
        .into_iter()
        .filter(|(t, _)| sha256_hex(t) == sha)
        .map(|(_, r)| r)
        .collect();
    Ok(Stage::Plays { table, requests })
}
