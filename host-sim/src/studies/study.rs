//! What every study and the demo share: where they read and write and the
//! cranes they run on ([`Context`]), the report section each writes
//! ([`Report`]), and the circle's deviation per revolution.

use std::path::PathBuf;

use crane_motions::plan::Plan;
use crane_motions::spec::MotionSpec;

use crate::build::bake::BakeSettings;
use crate::error::SimError;
use crate::params::PlantParams;
use crate::replays::replay::{replay, ReplayLog, Scenario};
use crate::sim::cranes::SimCrane;
use crate::sim::plant::Plant;

/// Where the experiments read and write.
pub struct Context {
    /// Nominal plant parameters (the planner-side model).
    pub params: PlantParams,
    /// The nominal plant (the bake's feed-forward model).
    pub nominal: Plant,
    /// The crane the library was recorded on and the experiments run on.
    pub lab: SimCrane,
    /// Other cranes of the same type the tables are also judged on.
    pub fleet: Vec<SimCrane>,
    /// Folder of motion specs.
    pub specs: PathBuf,
    /// Folder of the baked tables (`motions/library`), read only.
    pub library: PathBuf,
    /// Folder of the reference tables (`motions/reference`: the paper's
    /// Bezier estimator), read only.
    pub reference: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Bake settings (for the motions baked on the fly, never written to
    /// the library).
    pub settings: BakeSettings,
    /// Sensor-noise seed of the single replays.
    pub seed: u64,
    /// Monte Carlo runs.
    pub monte_carlo_runs: usize,
    /// Largest initial offset of the Monte Carlo [rad, m].
    pub monte_carlo_offset: f64,
    /// Show progress bars.
    pub progress: bool,
}

/// Figures of one experiment, for the summary.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Markdown section.
    pub markdown: String,
    /// One-line figures for the console.
    pub lines: Vec<String>,
}

impl Context {
    pub(crate) fn spec(&self, name: &str) -> Result<MotionSpec, SimError> {
        MotionSpec::from_file(&self.specs.join(format!("{name}.toml"))).map_err(SimError::from)
    }

    pub(crate) fn file(&self, name: &str) -> PathBuf {
        self.out.join(name)
    }

    /// The committed table `NAME.bin` of the library, or else of the
    /// reference tables.
    pub fn table(&self, name: &str) -> Result<Vec<u8>, SimError> {
        crate::build::signing::find_table(&[&self.library, &self.reference], name)
    }

    /// The plan of `name` (as the library's table was baked from).
    pub(crate) fn plan(&self, name: &str) -> Result<Plan, SimError> {
        let spec = self.spec(name)?;
        Ok(crane_motions::plan::plan_spec(&spec)?)
    }

    pub(crate) fn replay(
        &self,
        table: &[u8],
        offset: [f64; 4],
        seed: u64,
    ) -> Result<ReplayLog, SimError> {
        let mut sensors = self.lab.sensors(seed);
        replay(
            table,
            &self.lab.plant,
            &mut sensors,
            offset,
            &Scenario::NOMINAL,
        )
    }
}

/// Tip deviation per revolution: (max, RMS) \[m\].
pub fn per_revolution(log: &ReplayLog, plan: &Plan) -> Vec<(f64, f64)> {
    let (t0, t1) = plan.spec.path.domain();
    let span = t1 - t0;
    let revs = plan.spec.motion.revolutions;
    let mut acc = vec![(0.0f64, 0.0f64, 0usize); revs];
    for t in &log.ticks {
        let (Some(i), Some(d)) = (t.sample, t.tip_off_plan()) else {
            continue;
        };
        let Some(theta) = plan.trajectory.theta.get(i as usize) else {
            continue;
        };
        let r = (((theta - t0) / span).floor().max(0.0) as usize).min(revs - 1);
        acc[r].0 = acc[r].0.max(d);
        acc[r].1 += d * d;
        acc[r].2 += 1;
    }
    acc.into_iter()
        .map(|(m, s, n)| (m, if n > 0 { (s / n as f64).sqrt() } else { 0.0 }))
        .collect()
}
