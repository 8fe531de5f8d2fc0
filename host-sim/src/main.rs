//! `crane-sim`: the simulated crane's command line.
//!
//! - `demo`: the main job — plans the default motions, replays the
//!   committed library's tables on the lab crane, runs the experiments and
//!   the held-out estimation study, writes everything under `out/` and
//!   prints the summary (it reads `motions/library/`, never writes it);
//! - `bake SPEC`: plan, record on a crane with the commissioning kit, calibrate, gate and
//!   encode one motion table;
//! - `library`: bake every motion of the library into `motions/library/`,
//!   signed, with its manifest;
//! - `manifest DIR`: the manifest of a library put together by hand;
//! - `library-image --out FILE`: the library as the image the board's
//!   library flash region holds (written with probe-rs, no firmware build);
//! - `keygen FILE`: a new production signing key;
//! - `replay TABLE --out DIR`: open-loop replay on a crane under a scenario;
//! - `campaign --out DIR`: the fault matrix over the library;
//! - `working-day`: the library across the crane's envelope of tip mass,
//!   oil temperature and transducer zeros;
//! - `envelope`: the rated load the library's motions allow;
//! - `trim-study`: open loop against the pressure-feedback trim;
//! - `bench`: real-time factor and the accuracy the step costs, and Monte
//!   Carlo throughput;
//! - `golden record --out DIR` / `golden compare EXPECTED ACTUAL`: golden
//!   vectors for the firmware's bit-exact check.
//!
//! Errors are one `error:` line and exit code 1.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};

use crane_motions::crane::Crane;
use crane_motions::spec::MotionSpec;
use crane_sim::build::bake::{bake_with, fingerprint, BakeSettings, EstimatorChoice};
use crane_sim::build::library::{LIBRARY, REFERENCE};
use crane_sim::build::recording::{Recorded, Recorder, SensorBounds, SessionDir};
use crane_sim::build::signing::SigningKey;
use crane_sim::error::{read_file, SimError};
use crane_sim::params::PlantParams;
use crane_sim::replays::mcap_log::write_mcap;
use crane_sim::replays::replay::{metrics, replay};
use crane_sim::replays::scenario::ScenarioFile;
use crane_sim::sim::cranes::{self, SimCrane};
use crane_sim::sim::plant::{Plant, DEFAULT_DT};
use crane_sim::sim::sim_sessions::SimSessions;
use crane_sim::studies::experiments::{run_all, Context};

/// `println!` through [`crane_motions::output::print_line`]: a closed pipe
/// ends the program quietly, a failed write with an `error:` line.
macro_rules! say {
    () => {
        crane_motions::output::print_line(format_args!(""))
    };
    ($($arg:tt)*) => {
        crane_motions::output::print_line(format_args!($($arg)*))
    };
}

const DEFAULT_SPECS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/specs");
const DEFAULT_LIBRARY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/library");
const DEFAULT_REFERENCE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/reference");

#[derive(Parser)]
#[command(
    name = "crane-sim",
    version,
    about = "Simulated hydraulic crane: bake, replay, experiments"
)]
struct Cli {
    /// Nominal plant file: the planner-side model whose valve inverse is
    /// the bake's feed-forward and whose valves every crane carries
    /// (default: the built-in umea-lab-hydraulics.toml).
    #[arg(long, global = true)]
    params: Option<PathBuf>,
    /// Largest integration step [s]: the integrator halves it where the
    /// physics needs a shorter one (host-sim/src/sim/plant.rs).
    #[arg(long, global = true, default_value_t = DEFAULT_DT)]
    dt: f64,
    /// Secret key the bake and the library sign their tables with: a file
    /// of 64 hex digits kept outside the repo (default: the committed
    /// development key, which a production firmware refuses; keys/README.md).
    #[arg(long, global = true)]
    signing_key: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum EstimatorArg {
    /// The calibrated multi-pressure map (estimator kind 2).
    Map,
    /// The paper's single-ΔP Bezier segments (estimator kind 1).
    Paper,
}

/// What `bake`, `record` and `build` share: the spec, the crane and the
/// bake's choices.
#[derive(clap::Args)]
struct BakeOptions {
    /// Motion spec (TOML).
    spec: PathBuf,
    /// Crane to record on: lab, nominal, fleet:SEED or a plant file.
    #[arg(long, default_value = "lab")]
    crane: String,
    /// Estimator kind.
    #[arg(long, value_enum, default_value = "map")]
    estimator: EstimatorArg,
    /// Table name (default: the spec's name).
    #[arg(long)]
    name: Option<String>,
    /// Calibration runs from perturbed starts (1 … 1000).
    #[arg(long, default_value_t = BakeSettings::default().calibration_runs)]
    calibration_runs: usize,
    /// Draw the calibration, start-check and validation runs' oil
    /// temperatures over the crane's envelope (default: the oil's
    /// reference temperature).
    #[arg(long)]
    oil_envelope: bool,
    /// Plan at this fraction of the crane's Table II joint velocities
    /// (0.5 … 1) instead of the spec's `[margins] velocity_fraction`: for a
    /// crane whose valves cannot deliver the spec's (the bake's tracking
    /// refusal says so and suggests one). The recordings, the build and
    /// the commissioning plan of the crane must all be given the same.
    #[arg(long)]
    velocity_fraction: Option<f64>,
}

#[derive(Subcommand)]
enum Command {
    /// Plan the default motions, replay the library on the lab crane, run
    /// the experiments; write results into OUT.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Folder of motion specs.
        #[arg(long, default_value = DEFAULT_SPECS)]
        specs: PathBuf,
        /// Folder of the baked tables (read only).
        #[arg(long, default_value = DEFAULT_LIBRARY)]
        library: PathBuf,
        /// Folder of the reference tables (read only).
        #[arg(long, default_value = DEFAULT_REFERENCE)]
        reference: PathBuf,
        /// Monte Carlo runs (1 … 100000).
        #[arg(long, default_value_t = 100)]
        runs: usize,
    },
    /// Plan a motion spec, record it on a crane with the commissioning kit, calibrate the
    /// estimator and write the motion table (record + build in one).
    Bake {
        #[command(flatten)]
        bake: BakeOptions,
        /// Table file (default: motions/library/NAME.bin).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the sessions a bake of SPEC needs on the simulated crane (the
    /// tracking at each load point, every open-loop play) and write each as
    /// a recording into OUT (core/RECORDING.md), as a commissioning board
    /// records them; `build` makes the table from them.
    Record {
        #[command(flatten)]
        bake: BakeOptions,
        /// Folder of the recordings (one MCAP file per session).
        #[arg(long)]
        out: PathBuf,
    },
    /// Build SPEC's table from the recordings in RECORDINGS alone (no
    /// simulation), each session checked: present, of this plan and crane,
    /// as asked, whole, in order, its position sensors plausible and its
    /// start where the plan starts.
    Build {
        #[command(flatten)]
        bake: BakeOptions,
        /// Folder of the recordings (`record` writes them).
        #[arg(long)]
        recordings: PathBuf,
        /// Table file (default: motions/library/NAME.bin).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Say what the recordings in RECORDINGS still lack for SPEC's table:
    /// the tracking sessions missing, or the next stage of plays (the
    /// table to flash, written into OUT as a commissioning-play region with
    /// its request list, and each play to run), or nothing.
    CommissioningStage {
        #[command(flatten)]
        bake: BakeOptions,
        /// Folder of the recordings so far.
        #[arg(long)]
        recordings: PathBuf,
        /// Folder the next stage's region and requests are written into.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write the signed commissioning plan of SPEC for CRANE (the plan its
    /// tracking sessions play on the commissioning kit, core/FORMAT.md
    /// "Commissioning plan"), to be flashed into the board's library region
    /// for commissioning mode.
    CommissioningPlan {
        /// Motion spec (TOML).
        spec: PathBuf,
        /// Crane the plan is for: lab, nominal, fleet:SEED or a plant file.
        #[arg(long, default_value = "lab")]
        crane: String,
        /// Plan file to write.
        #[arg(long)]
        out: PathBuf,
        /// Plan at this fraction of the Table II joint velocities (0.5 … 1)
        /// instead of the spec's (as `bake --velocity-fraction`).
        #[arg(long)]
        velocity_fraction: Option<f64>,
    },
    /// Bake every motion of the library (circle, parabola, parabola-trim,
    /// pile-to-bunk) on the crane (the lab's by default) into OUT, and the
    /// reference tables (parabola-bezier, the paper's estimator) into
    /// REFERENCE.
    Library {
        /// Folder of motion specs.
        #[arg(long, default_value = DEFAULT_SPECS)]
        specs: PathBuf,
        /// Output folder.
        #[arg(long, default_value = DEFAULT_LIBRARY)]
        out: PathBuf,
        /// Output folder of the reference tables (default: the committed
        /// motions/reference with the default OUT, else OUT-reference beside
        /// OUT, so that a library baked elsewhere, e.g. on a fleet crane,
        /// never overwrites the committed reference tables).
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Also write every session each bake runs as recordings, into
        /// RECORD/NAME/ (as `record` does).
        #[arg(long)]
        record: Option<PathBuf>,
        /// Build every table from the recordings in FROM_RECORDINGS/NAME/
        /// alone (as `build` does), instead of simulating.
        #[arg(long, conflicts_with = "record")]
        from_recordings: Option<PathBuf>,
        /// The crane the library is baked on: lab, nominal, fleet:SEED or a
        /// plant file (tables are per crane; `working-day --crane` plays
        /// them there).
        #[arg(long, default_value = "lab")]
        crane: String,
        /// Plan every motion at this fraction of the crane's Table II joint
        /// velocities (0.5 … 1) instead of its spec's (as `bake
        /// --velocity-fraction`).
        #[arg(long)]
        velocity_fraction: Option<f64>,
    },
    /// Write the library image the board's library flash region holds (the
    /// tables of LIBRARY in its manifest's pin order behind a directory
    /// signed with --signing-key; FORMAT.md "Library image"), checked as the
    /// board's boot check would; flash it with probe-rs (docs/firmware.md).
    LibraryImage {
        /// Folder of the library (its manifest and tables).
        #[arg(long, default_value = DEFAULT_LIBRARY)]
        library: PathBuf,
        /// The image file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write DIR/manifest.tsv for the tables in DIR, in file-name order (a
    /// library put together by hand, e.g. the QEMU build's library with the
    /// reference tables; `library` writes its own).
    Manifest {
        /// Folder of motion tables.
        dir: PathBuf,
    },
    /// Make a new table-signing key (a production key): writes its secret
    /// half to OUT (owner-readable only; keep it outside the repo) and
    /// prints its public half, the value of CRANE_PRODUCTION_PUBLIC_KEY for
    /// the firmware and simulator builds that must trust it (keys/README.md).
    Keygen {
        /// The secret key file to write (must not exist).
        out: PathBuf,
    },
    /// Replay a motion table open loop on a crane.
    Replay {
        /// Motion table.
        table: PathBuf,
        /// Output folder (MCAP log and metrics).
        #[arg(long)]
        out: PathBuf,
        /// Crane: lab, nominal, fleet:SEED or a plant file.
        #[arg(long, default_value = "lab")]
        crane: String,
        /// Scenario file (host-sim/scenarios/README.md).
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
    /// The fault campaign: every library motion on a crane (the lab's by
    /// default) under sensor, valve, start-offset, payload and operator
    /// faults plus nominal runs; writes OUT/campaign.md and
    /// OUT/campaign.json.
    Campaign {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// The crane: lab, nominal, fleet:SEED or a plant file (play it the
        /// tables baked on it, `--library`; `--envelope` needs its plant
        /// file's [envelope]).
        #[arg(long, default_value = "lab")]
        crane: String,
        /// Folder of the baked tables (read only).
        #[arg(long, default_value = DEFAULT_LIBRARY)]
        library: PathBuf,
        /// Nominal runs per motion from ±0.02 starts (1 … 100000).
        #[arg(long, default_value_t = 100)]
        runs: usize,
        /// Run the matrix at three tip masses (empty grapple, halfway,
        /// rated) × two oil temperatures (the envelope's ends) of the
        /// crane's envelope too, each into OUT/NAME.
        #[arg(long)]
        envelope: bool,
    },
    /// Real-time factor, the accuracy the step costs, and Monte Carlo
    /// throughput.
    Bench {
        /// Monte Carlo runs of the library's parabola from seeded ±0.02
        /// starts, on every thread (1 … 100000).
        #[arg(long, default_value_t = 1000)]
        runs: usize,
    },
    /// Open loop against the pressure-feedback trim: the library's circle
    /// for N revolutions baked in both control modes on the lab crane and
    /// replayed on the lab crane, with 50 kg more payload, and on the fleet
    /// (the demo's section, on its own).
    TrimStudy {
        /// Revolutions of the circle (1 … 100).
        #[arg(long, default_value_t = crane_sim::studies::trim_study::REVOLUTIONS)]
        revolutions: usize,
        /// Folder of motion specs.
        #[arg(long, default_value = DEFAULT_SPECS)]
        specs: PathBuf,
    },
    /// Golden vectors for the firmware: record them, or compare outputs.
    #[command(subcommand)]
    Golden(GoldenCommand),
    /// Session recordings from a commissioning board.
    #[command(subcommand)]
    Recording(RecordingCommand),
    /// A working day on a crane (the lab's by default): every library
    /// motion from held-out seeds, the tip mass, oil temperature,
    /// transducer zeros and start drawn across the crane's envelope,
    /// against the nominal-positions baseline; then a 50 kPa zero shift on
    /// each channel.
    WorkingDay {
        /// Runs per motion (1 … 100000).
        #[arg(long, default_value_t = 1000)]
        runs: usize,
        /// The crane: lab, nominal, fleet:SEED or a plant file (its plant
        /// file must state its [envelope]; play it the tables baked on it,
        /// `--library`).
        #[arg(long, default_value = "lab")]
        crane: String,
        /// Folder of the motion library.
        #[arg(long, default_value = DEFAULT_LIBRARY)]
        library: PathBuf,
        /// The conditions varied, comma-separated: payload, oil, zeros,
        /// preload (the lower chambers' level at rest before the start;
        /// the others stay at the crane's own).
        #[arg(long, default_value = "payload,oil,zeros,preload")]
        vary: String,
        /// Write the docs' report into this file instead of printing one
        /// variant: every variant the docs show (payload; oil; zeros;
        /// payload,oil; payload,oil,zeros) and the zero shifts
        /// (`docs/working-day.md`, which CI checks).
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// The crane's rated load: the largest tip mass at which every library
    /// motion keeps every chamber 20% below the relief and below the
    /// pressure full valve flow needs, derived from the planned motions;
    /// checked against the plant file's
    /// `envelope.rated_payload_kg` (exit 1 if it states more).
    Envelope {
        /// Folder of motion specs.
        #[arg(long, default_value = DEFAULT_SPECS)]
        specs: PathBuf,
        /// The crane: lab, nominal, fleet:SEED or a plant file.
        #[arg(long, default_value = "lab")]
        crane: String,
    },
}

#[derive(Subcommand)]
enum RecordingCommand {
    /// Decode a commissioning board's defmt stream (the raw frames of its
    /// RTT channel, or of QEMU's semihosting output) against the
    /// firmware's ELF, and write the tracking session of PLAN it recorded
    /// into OUT as `tracking-LL-R.mcap` (core/RECORDING.md).
    Import {
        /// The raw defmt stream.
        log: PathBuf,
        /// The firmware ELF that sent it (its defmt table).
        #[arg(long)]
        elf: PathBuf,
        /// The signed commissioning plan the board played.
        #[arg(long)]
        plan: PathBuf,
        /// Folder of the session recordings.
        #[arg(long)]
        out: PathBuf,
        /// The crane's label, as the build names it (lab, fleet:SEED, a
        /// plant file).
        #[arg(long, default_value = "lab")]
        crane: String,
        /// The load point the session was recorded at.
        #[arg(long, default_value_t = 0)]
        load_point: usize,
        /// Which of the load point's repeated sessions it is (0 … 3: each
        /// test weight is tracked 4 times).
        #[arg(long, default_value_t = 0)]
        repeat: usize,
        /// The tip mass hung for the session [kg] (grapple and test
        /// weight); without it the crane as it is.
        #[arg(long)]
        tip_mass_kg: Option<f64>,
        /// Require the session's rows, phases and commands to equal these
        /// commissioning output records (a golden vector's expected
        /// outputs).
        #[arg(long)]
        expect: Option<PathBuf>,
    },
    /// Decode a commissioning board's defmt stream of plays (one power-up
    /// each: the key-on zeroing, then the table played open loop with the
    /// kit read) and write each play's session into OUT as
    /// `KIND-TABLE-NNNN.mcap` (core/RECORDING.md).
    ImportPlays {
        /// The raw defmt stream.
        log: PathBuf,
        /// The firmware ELF that sent it (its defmt table).
        #[arg(long)]
        elf: PathBuf,
        /// The commissioning-play region the board was flashed with (the
        /// signed plan, then the library image of the table played).
        #[arg(long)]
        region: PathBuf,
        /// The image's table the selection pins named at power-up.
        #[arg(long, default_value_t = 0)]
        table_index: u8,
        /// The plays asked, in the order they were played: a JSON list of
        /// play requests (kind, index, start offset, rest only, tip mass
        /// and oil), as `crane-sim golden record` writes them.
        #[arg(long)]
        requests: PathBuf,
        /// Folder of the session recordings.
        #[arg(long)]
        out: PathBuf,
        /// The crane's label, as the build names it (lab, fleet:SEED, a
        /// plant file).
        #[arg(long, default_value = "lab")]
        crane: String,
    },
}

#[derive(Subcommand)]
enum GoldenCommand {
    /// Replay the library's motions and write inputs + host outputs to OUT.
    Record {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Folder of the baked tables.
        #[arg(long, default_value = DEFAULT_LIBRARY)]
        library: PathBuf,
        /// Folder of the reference tables (a case's motion is looked up in
        /// LIBRARY, then here).
        #[arg(long, default_value = DEFAULT_REFERENCE)]
        reference: PathBuf,
        /// Folder of motion specs (the commissioning vectors' plans).
        #[arg(long, default_value = DEFAULT_SPECS)]
        specs: PathBuf,
    },
    /// Require ACTUAL output records to equal EXPECTED bit for bit.
    Compare {
        /// The host's output records (`NAME.expected`).
        expected: PathBuf,
        /// The firmware's output records.
        actual: PathBuf,
    },
}

fn load_params(path: Option<&Path>) -> Result<PlantParams, SimError> {
    match path {
        Some(p) => PlantParams::from_file(p),
        None => Ok(PlantParams::default_lab()),
    }
}

/// Largest integration steps accepted [s]: 10 µs (below, a replay takes
/// hours) to 10 ms (the controller period: a command holds for one tick,
/// and the integrator halves the step for stiffness and events inside it).
const DT_RANGE_S: (f64, f64) = (1e-5, 0.01);

fn check_dt(dt: f64) -> Result<(), SimError> {
    crane_motions::error::FieldError::check_range("--dt", dt, DT_RANGE_S, "s")
        .map(|_| ())
        .map_err(|e| SimError::Invalid(e.to_string()))
}

/// A count option must be 1 … `max`.
fn check_count(option: &str, value: usize, max: usize) -> Result<(), SimError> {
    if (1..=max).contains(&value) {
        Ok(())
    } else {
        Err(SimError::Invalid(format!(
            "{option}: must be 1 … {max}, got {value}"
        )))
    }
}

/// The key the bake signs with: `--signing-key`, or the development key.
fn signing_key(setup: &Setup) -> Result<SigningKey, SimError> {
    match &setup.signing_key {
        Some(path) => SigningKey::read(path),
        None => SigningKey::development(),
    }
}

fn load_spec(path: &Path) -> Result<MotionSpec, SimError> {
    MotionSpec::from_file(path).map_err(SimError::from)
}

/// `spec` planned at `velocity_fraction` of the Table II joint velocities
/// instead of its own `[margins] velocity_fraction`, if given: within the
/// spec's own bounds (`crane_motions::spec::VELOCITY_FRACTION_RANGE`).
fn planned_at(
    mut spec: MotionSpec,
    velocity_fraction: Option<f64>,
) -> Result<MotionSpec, SimError> {
    if let Some(f) = velocity_fraction {
        let (lo, hi) = crane_motions::spec::VELOCITY_FRACTION_RANGE;
        if !(lo..=hi).contains(&f) {
            return Err(SimError::Invalid(format!(
                "--velocity-fraction {f}: must be in [{lo}, {hi}] (the spec's margins.velocity_fraction bounds)"
            )));
        }
        spec.profile.velocity_fraction = f;
    }
    Ok(spec)
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), SimError> {
    crane_motions::output::write_atomically(path, bytes).map_err(SimError::from)
}

/// Where a bake's sessions come from.
enum Source {
    /// The simulated crane.
    Simulator,
    /// The simulated crane, each session written into the folder (no table).
    Record(PathBuf),
    /// The recordings in the folder alone.
    Recorded(PathBuf),
    /// The recordings in the first folder: what they lack, the next stage
    /// written into the second (no table).
    NextStage(PathBuf, PathBuf),
}

/// The recordings (`*.mcap`) in `dir`.
fn count_sessions(dir: &Path) -> Result<usize, SimError> {
    Ok(std::fs::read_dir(dir)
        .map_err(crane_sim::error::file_error(dir, "cannot read"))?
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".mcap"))
        .count())
}

/// Bakes `spec` on `crane` and prints what the gates saw.
fn bake_one(
    mut spec: MotionSpec,
    name: Option<&str>,
    nominal_params: &PlantParams,
    crane: &SimCrane,
    settings: &BakeSettings,
    key: &SigningKey,
    (source, path): (&Source, Option<&Path>),
) -> Result<(), SimError> {
    if let Some(n) = name {
        spec.name = n.to_string();
    }
    // refuse an output that cannot be written before the bake's work
    if let Some(path) = path {
        crane_motions::output::check_replaceable(path).map_err(SimError::from)?;
    }
    let model = Plant::new(nominal_params, &spec.crane);
    let described = crane.description();
    let fp = fingerprint(&spec, nominal_params, &described, settings);
    let plan = crane_motions::plan::plan_within_limits(&spec)?;
    let sim = SimSessions {
        model: &model,
        crane,
        settings,
    };
    let folder = |dir: &Path| SessionDir {
        dir: dir.to_path_buf(),
        crane: crane.label.clone(),
        fingerprint: fp,
    };
    let recorded = |dir: &Path| Recorded {
        from: folder(dir),
        bounds: SensorBounds::of(&described),
        kit: crane_sim::build::commissioning::Kit::spanning(&described.kinematics.limits),
    };
    let baked = match source {
        Source::Simulator => bake_with(plan, &sim, &model.hydraulics, &described, settings, fp)?,
        Source::Record(dir) => {
            crane_sim::error::create_dir(dir)?;
            let recorder = Recorder {
                inner: &sim,
                to: folder(dir),
            };
            let baked = bake_with(plan, &recorder, &model.hydraulics, &described, settings, fp)?;
            say!(
                "{}: recorded {} sessions into {} on crane {}, fingerprint {}",
                spec.name,
                count_sessions(dir)?,
                dir.display(),
                crane.label,
                crane_sim::build::digest::hex(&fp)
            );
            baked
        }
        Source::Recorded(dir) => bake_with(
            plan,
            &recorded(dir),
            &model.hydraulics,
            &described,
            settings,
            fp,
        )?,
        Source::NextStage(dir, stage_out) => {
            let commissioning = crane_sim::build::bake::tracking_plan(
                &plan.trajectory,
                &model.hydraulics,
                &described,
                settings,
                fp,
            )?;
            let stage = crane_sim::build::stages::next_stage(
                plan,
                &recorded(dir),
                &model.hydraulics,
                &described,
                settings,
                fp,
            )?;
            let signed_plan = key.sign(&commissioning);
            return report_stage(&spec, (dir, stage_out), stage, &signed_plan, key);
        }
    };
    let Some(path) = path else {
        return Ok(());
    };
    write(path, &key.sign(&baked.table))?;
    report_bake(&spec.name, &baked, crane, key);
    say!("wrote {}", path.display());
    Ok(())
}

/// Prints what the recordings in `dir` lack for the bake of `spec`, and
/// for a stage of plays writes into `out` its region (`signed_plan` and
/// the image of the stage's table) and its requests.
fn report_stage(
    spec: &MotionSpec,
    (dir, out): (&Path, &Path),
    stage: crane_sim::build::stages::Stage,
    signed_plan: &[u8],
    key: &SigningKey,
) -> Result<(), SimError> {
    use crane_sim::build::sessions::{RunConditions, JOINT_UNITS};
    use crane_sim::build::stages::Stage;
    let (table, requests) = match stage {
        Stage::Complete => {
            say!(
                "{}: every session is recorded in {}: `crane-sim build` writes the table",
                spec.name,
                dir.display()
            );
            return Ok(());
        }
        Stage::Tracking(missing) => {
            say!(
                "{}: {} tracking sessions missing in {}: track them with the commissioning plan (`crane-sim commissioning-plan`) and import them (`crane-sim recording import`)",
                spec.name,
                missing.len(),
                dir.display()
            );
            for r in &missing {
                let mass = match r.conditions {
                    RunConditions::Under { tip_mass_kg, .. } => format!("{tip_mass_kg:.1} kg"),
                    RunConditions::AsIs => "the crane as it is".into(),
                };
                say!(
                    "  load point {} session {}: tip mass {mass}",
                    r.load_point,
                    r.repeat
                );
            }
            return Ok(());
        }
        Stage::Plays { table, requests } => (table, requests),
    };
    crane_sim::error::create_dir(out)?;
    let sha = crane_sim::build::digest::sha256_hex(&table);
    let stem = out.join(format!("{}-{}", spec.name, &sha[..12]));
    let region = crane_sim::build::library_image::play_region(signed_plan, &key.sign(&table), key)?;
    let region_path = stem.with_extension("region");
    let requests_path = stem.with_extension("requests.json");
    let json = serde_json::to_vec_pretty(&requests)
        .map_err(|e| SimError::Invalid(format!("the stage's requests: {e}")))?;
    write(&region_path, &region)?;
    write(&requests_path, &json)?;
    say!(
        "{}: next stage: {} plays of table {} (flash {} at 0x{:08x}, select 0; import with `crane-sim recording import-plays STREAM --region {} --requests {}`)",
        spec.name,
        requests.len(),
        &sha[..12],
        region_path.display(),
        crane_sim::build::library_image::REGION_ADDRESS,
        region_path.display(),
        requests_path.display()
    );
    for (k, r) in requests.iter().enumerate() {
        let conditions = match r.conditions {
            RunConditions::Under { tip_mass_kg, oil_c } => format!(
                "tip mass {tip_mass_kg:.1} kg, oil {}",
                oil_c.map_or("as it is".to_string(), |c| format!("{c:.0} °C"))
            ),
            RunConditions::AsIs => "the crane as it is".into(),
        };
        let start: Vec<String> = (0..4)
            .map(|j| format!("{:+.4} {}", r.start[j], JOINT_UNITS[j]))
            .collect();
        say!(
            "  play {k}: {} {}: {conditions}, start offset {}, {}",
            r.kind.name(),
            r.index,
            start.join(" "),
            if r.rest_only {
                "at rest (2 s armed, no start)"
            } else {
                "to the end"
            }
        );
    }
    Ok(())
}

/// Prints what the bake of `name` on `crane` measured and set: the load
/// points, tracking, supervision, trim, start check and estimator fit.
fn report_bake(
    name: &str,
    baked: &crane_sim::build::bake::Baked,
    crane: &SimCrane,
    key: &SigningKey,
) {
    say!(
        "{}: {} samples, {} bytes, recorded on crane {}, fingerprint {}, signed with {}",
        name,
        baked.recording.ticks.len(),
        baked.table.len(),
        crane.label,
        crane_sim::build::digest::hex(&baked.fingerprint),
        key.source
    );
    let points: Vec<String> = baked
        .load_points
        .iter()
        .map(|m| format!("{m:.1}"))
        .collect();
    match &baked.load_fit {
        Some(f) => say!(
            "  load points {} kg; tip mass at rest from {} static poses: RMS {:.1} kg, max {:.1} kg; on {} validation plays across the envelope RMS {:.1} kg; starts accepted at {:.1} … {:.1} kg",
            points.join(" / "),
            f.poses,
            f.rms_kg,
            f.max_kg,
            f.validated_rms_kg.1,
            f.validated_rms_kg.0,
            f.range_kg.0,
            f.range_kg.1
        ),
        None => say!("  one load point, {} kg", points.join("")),
    }
    say!(
        "  tracking error max (commissioning kit, every load point): q1 {:.4} q2 {:.4} q3 {:.4} rad, q4 {:.4} m",
        baked.tracking_max[0],
        baked.tracking_max[1],
        baked.tracking_max[2],
        baked.tracking_max[3]
    );
    if let Ok(table) = crane_core::MotionTable::parse(&baked.table) {
        let h = table.header();
        let d = h.max_deviation.map(|v| v.to_f64());
        let t = h.start_tolerance.map(|v| v.to_f64());
        let g = h.max_deviation_growth.map(|v| v.to_f64());
        say!(
            "  supervision: deviation limit q2 {:.4} q3 {:.4} rad, q4 {:.4} m, growth limit q2 {:.4} q3 {:.4} (0: not judged) over {} ticks; start tolerance q2 {:.4} q3 {:.4} rad, q4 {:.4} m",
            d[1], d[2], d[3], g[1], g[2], h.deviation_ticks, t[1], t[2], t[3]
        );
        let m0 = h.band_mass.to_f64();
        if m0 > 0.0 {
            let scale = crane_core::estimator::band_scale_q16(
                h.band_mass,
                h.load.points[0],
                h.load.heaviest(),
            );
            say!(
                "  expected-ΔP band: width scaled with the tip mass, M0 = {m0:.1} kg ({:.2} of it at the lightest load point)",
                f64::from(scale) / 65536.0
            );
        }
    }
    if let Some(t) = &baked.trim {
        say!(
            "  trim: valve gain q2 {:.3} q3 {:.3} rad/s per unit command, gain {:.2} / {:.2} per rad, authority {:.3} / {:.3} of full scale, saturation {} ticks",
            t.valve_gain[1], t.valve_gain[2], t.gain[1], t.gain[2], t.authority[1], t.authority[2], t.params.saturation_ticks
        );
    }
    if let Some(p) = &baked.positioning {
        let s = crane_sim::build::bake::BakeSettings::default().positioning;
        say!(
            "  positioning: a start whose booms put the tip {} m off moved onto it at {} rad/s at most (joints beyond {} rad), commands q2 {:+.3} / {:+.3} q3 {:+.3} / {:+.3} of full scale, {} s to settle, {} passes at most",
            s.tip_threshold_m, s.speed_rad_s, s.tolerance_rad, p.command[1][0], p.command[1][1], p.command[2][0], p.command[2][1], s.settle_s, p.params.passes
        );
    }
    if let Some(c) = &baked.start_check {
        say!(
            "  start check (at rest, {} seeds): accepted starts deviate up to {:.4} / {:.4} / {:.4}, refused ones at least {:.4} / {:.4} / {:.4}{}",
            crane_sim::build::bake::BakeSettings::default().start_check_seeds,
            c.accept_max[1], c.accept_max[2], c.accept_max[3],
            c.refuse_min[1], c.refuse_min[2], c.refuse_min[3],
            if c.overlap == 0 {
                String::new()
            } else {
                format!(
                    "; they overlap on {}: the pressures at rest cannot tell those starts apart there",
                    (0..4)
                        .filter(|j| c.overlap & (1 << j) != 0)
                        .map(|j| format!("q{}", j + 1))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        );
    }
    match &baked.fit.map {
        Some(m) => say!(
            "  pressure map: {} windows from {} calibration runs ({} ticks){}{}; fit RMS q2 {:.4} q3 {:.4} q4 {:.4}, max {:.4} / {:.4} / {:.4}; start (rest window) max {:.4} / {:.4} / {:.4}",
            m.windows, m.runs, m.rows,
            if m.prior { ", with the start-deviation prior" } else { ", without the start-deviation prior" },
            match m.trim_refits { 0 => String::new(), 1 => ", refitted once on trimmed runs".into(), n => format!(", refitted {n} times on trimmed runs") },
            m.rms[1], m.rms[2], m.rms[3], m.max[1], m.max[2], m.max[3],
            m.rest_max[1], m.rest_max[2], m.rest_max[3]
        ),
        None => say!(
            "  paper Bezier estimator: ΔP of actuator {} in {} window(s); fit RMS q2 {:.4} q3 {:.4} q4 {:.4}",
            baked.fit.segments.first().map_or(0, |s| s.2),
            baked.fit.segments.len(),
            baked.fit.rms[1], baked.fit.rms[2], baked.fit.rms[3]
        ),
    }
}

/// The crane `choice` (`cranes::build`) whose replays integrate at `dt`
/// (the global `--dt`).
fn crane_at(
    dt: f64,
    choice: &str,
    nominal: &PlantParams,
    crane: &crane_motions::crane::Crane,
) -> Result<cranes::SimCrane, SimError> {
    let mut c = cranes::build(choice, nominal, crane)?;
    c.plant = c.plant.with_step(dt);
    Ok(c)
}

/// The fleet cranes of the demo (`cranes::fleet`), integrated at `dt`.
fn fleet_at(
    dt: f64,
    nominal: &PlantParams,
    crane: &crane_motions::crane::Crane,
) -> Result<Vec<cranes::SimCrane>, SimError> {
    let mut fleet = cranes::fleet(&cranes::FLEET_SEEDS, nominal, crane)?;
    for c in &mut fleet {
        c.plant.step_s = dt;
    }
    Ok(fleet)
}

/// Wall time of the real-time workload at step `dt`, best of three runs:
/// (simulated seconds, wall seconds). The workload: 60 s of varying valve
/// commands from rest, repeated `repeats` times per run (each run ≥ 0.1 s
/// of wall time, so that the machine's scheduling noise averages out).
fn real_time(plant: &Plant, dt: f64, repeats: usize) -> Result<(f64, f64), SimError> {
    let sim_seconds = 60.0;
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let started = Instant::now();
        for _ in 0..repeats {
            let mut state = plant.at_rest(
                [0.0, 0.5, -1.4, 0.8],
                crane_sim::sim::plant::REST_PRELOAD_PA,
            );
            for k in 0..(sim_seconds / 0.01) as usize {
                let t = k as f64 * 0.01;
                let u = [
                    0.3 * (0.5 * t).sin(),
                    0.4 * (0.3 * t).sin(),
                    -0.4 * (0.4 * t).sin(),
                    0.3 * (0.6 * t).sin(),
                ];
                plant.advance(&mut state, &u, 0.01, dt)?;
            }
        }
        best = best.min(started.elapsed().as_secs_f64());
    }
    Ok((sim_seconds * repeats as f64, best))
}

/// What every command shares: the global `--dt`, the plant parameters,
/// the crane, the nominal plant model and the bake settings at `--dt`.
struct Setup {
    dt: f64,
    /// The `--signing-key` file (the development key when `None`).
    signing_key: Option<PathBuf>,
    params: PlantParams,
    crane: Crane,
    nominal: Plant,
    settings: BakeSettings,
}

fn run(cli: Cli) -> Result<(), SimError> {
    check_dt(cli.dt)?;
    let params = load_params(cli.params.as_deref())?;
    let crane = Crane::umea_lab();
    let setup = Setup {
        dt: cli.dt,
        signing_key: cli.signing_key,
        nominal: Plant::new(&params, &crane),
        settings: BakeSettings {
            dt: cli.dt,
            ..BakeSettings::default()
        },
        params,
        crane,
    };
    match cli.command {
        Command::Campaign {
            out,
            crane,
            library,
            runs,
            envelope,
        } => campaign(&setup, &out, &crane, &library, runs, envelope),
        Command::Demo {
            out,
            specs,
            library,
            reference,
            runs,
        } => demo(&setup, out, specs, library, reference, runs),
        Command::Bake { bake, out } => bake_command(&setup, &bake, Source::Simulator, out),
        Command::Record { bake, out } => bake_command(&setup, &bake, Source::Record(out), None),
        Command::Build {
            bake,
            recordings,
            out,
        } => bake_command(&setup, &bake, Source::Recorded(recordings), out),
        Command::CommissioningStage {
            bake,
            recordings,
            out,
        } => bake_command(&setup, &bake, Source::NextStage(recordings, out), None),
        Command::Library {
            specs,
            out,
            reference,
            record,
            from_recordings,
            crane,
            velocity_fraction,
        } => {
            let source = |name: &str| match (&record, &from_recordings) {
                (Some(dir), _) => Source::Record(dir.join(name)),
                (_, Some(dir)) => Source::Recorded(dir.join(name)),
                _ => Source::Simulator,
            };
            let reference = reference.unwrap_or_else(|| reference_beside(&out));
            library(
                &setup,
                &specs,
                (&crane, velocity_fraction),
                (&out, &reference),
                &source,
            )
        }
        Command::LibraryImage { library, out } => library_image(&setup, &library, &out),
        Command::Manifest { dir } => manifest(&dir),
        Command::Keygen { out } => keygen(&out),
        Command::Replay {
            table,
            out,
            crane,
            scenario,
        } => replay_command(&setup, &table, &out, &crane, scenario.as_deref()),
        Command::Bench { runs } => bench(&setup, runs),
        Command::Envelope { specs, crane } => envelope(&setup, &specs, &crane),
        Command::WorkingDay {
            runs,
            crane,
            library,
            vary,
            report,
        } => working_day(&setup, runs, &crane, &library, &vary, report.as_deref()),
        Command::TrimStudy { revolutions, specs } => trim_study(&setup, revolutions, specs),
        Command::Recording(command) => recording_command(&setup, command),
        Command::CommissioningPlan {
            spec,
            crane,
            out,
            velocity_fraction,
        } => commissioning_plan_command(&setup, &spec, &crane, &out, velocity_fraction),
        Command::Golden(command) => golden_command(&setup, command),
    }
}

/// Where `library --out OUT` writes its reference tables without
/// `--reference`: the committed folder for the committed library, else
/// OUT-reference beside OUT.
fn reference_beside(out: &Path) -> PathBuf {
    if out == Path::new(DEFAULT_LIBRARY) {
        return PathBuf::from(DEFAULT_REFERENCE);
    }
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push("-reference");
    out.with_file_name(name)
}

/// `recording import` and `recording import-plays`.
fn recording_command(setup: &Setup, command: RecordingCommand) -> Result<(), SimError> {
    match command {
        RecordingCommand::Import {
            log,
            elf,
            plan,
            out,
            crane,
            load_point,
            repeat,
            tip_mass_kg,
            expect,
        } => recording_import(
            setup,
            &log,
            &elf,
            &plan,
            &out,
            &crane,
            (load_point, repeat),
            tip_mass_kg,
            expect.as_deref(),
        ),
        RecordingCommand::ImportPlays {
            log,
            elf,
            region,
            table_index,
            requests,
            out,
            crane,
        } => recording_import_plays(
            setup,
            (&log, &elf),
            (&region, table_index),
            &requests,
            &out,
            &crane,
        ),
    }
}

/// `golden record` and `golden compare`.
fn golden_command(setup: &Setup, command: GoldenCommand) -> Result<(), SimError> {
    match command {
        GoldenCommand::Record {
            out,
            library,
            reference,
            specs,
        } => golden_record(setup, &out, &library, &reference, &specs),
        GoldenCommand::Compare { expected, actual } => golden_compare(&expected, &actual),
    }
}

/// `keygen OUT`: a new signing key, and what to build and bake with.
fn keygen(out: &Path) -> Result<(), SimError> {
    let key = SigningKey::generate(out)?;
    say!(
        "wrote the secret key {} (keep it off the repo)",
        out.display()
    );
    say!("public key: {}", key.public_hex());
    say!("build the firmware and crane-sim with CRANE_PRODUCTION_PUBLIC_KEY={}; bake with --signing-key {}", key.public_hex(), out.display());
    Ok(())
}

/// `campaign`: every fault scenario on every library table, then the
/// nominal runs; campaign.md and campaign.json under `out`.
fn campaign(
    setup: &Setup,
    out: &Path,
    crane: &str,
    library: &Path,
    runs: usize,
    envelope: bool,
) -> Result<(), SimError> {
    check_count("--runs", runs, 100_000)?;
    let started = Instant::now();
    let crane = crane_at(setup.dt, crane, &setup.params, &setup.crane)?;
    if envelope {
        campaign_over_envelope(setup, out, library, runs, &crane)?;
    }
    let campaign = crane_sim::studies::campaign::run(library, &crane, &setup.params, runs, true)?;
    crane_sim::error::create_dir(out)?;
    write(&out.join("campaign.md"), campaign.markdown().as_bytes())?;
    let json = serde_json::to_string_pretty(&campaign)?;
    write(&out.join("campaign.json"), json.as_bytes())?;
    for line in campaign.lines() {
        say!("{line}");
    }
    say!(
        "wrote {} ({} runs) in {:.1} s",
        out.join("campaign.md").display(),
        campaign.runs(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The campaign at the crane's envelope corners (three tip masses × two
/// oil temperatures), each into `out/NAME` (campaign.md and campaign.json),
/// with a line per corner.
fn campaign_over_envelope(
    setup: &Setup,
    out: &Path,
    library: &Path,
    runs: usize,
    base: &cranes::SimCrane,
) -> Result<(), SimError> {
    let e = base.params.envelope.ok_or_else(|| {
        SimError::Invalid(format!(
            "--envelope: crane {}: its plant file states no [envelope]",
            base.label
        ))
    })?;
    let masses = [
        e.grapple_kg,
        0.5 * (e.grapple_kg + e.rated_payload_kg),
        e.rated_payload_kg,
    ];
    for kg in masses {
        for t in e.oil_temperature_c {
            let conditions = crane_sim::sim::conditions::Conditions {
                payload_kg: Some(kg),
                oil_temperature_c: Some(t),
                ..Default::default()
            };
            let crane = cranes::SimCrane {
                label: format!("{} at {kg:.0} kg, {t:.0} °C", base.label),
                ..base.under(&conditions, &setup.params, "").map_err(|f| {
                    SimError::Invalid(format!("--envelope: {}: {}", f.field, f.reason))
                })?
            };
            let c = crane_sim::studies::campaign::run(library, &crane, &setup.params, runs, false)?;
            let dir = out.join(format!("{kg:.0}kg-{t:.0}C"));
            crane_sim::error::create_dir(&dir)?;
            write(&dir.join("campaign.md"), c.markdown().as_bytes())?;
            let json = serde_json::to_string_pretty(&c)?;
            write(&dir.join("campaign.json"), json.as_bytes())?;
            let slowest = |label: &str| {
                c.sensor_kinds()
                    .iter()
                    .find(|k| k.label == label)
                    .and_then(|k| k.slowest)
                    .map_or("–".into(), |(l, _)| l.to_string())
            };
            say!(
                "campaign on {}: {} of {} runs ok ({}); slowest stop of a stuck transducer {} ticks, of a drifting one {}",
                crane.label,
                c.ok(),
                c.runs(),
                dir.join("campaign.md").display(),
                slowest("stuck"),
                slowest("drift 1 MPa/s")
            );
        }
    }
    Ok(())
}

/// `demo`, the main job: plans and phase planes of the default motions,
/// then every experiment (`experiments::run_all`) into `out`.
fn demo(
    setup: &Setup,
    out: PathBuf,
    specs: PathBuf,
    library: PathBuf,
    reference: PathBuf,
    runs: usize,
) -> Result<(), SimError> {
    check_count("--runs", runs, 100_000)?;
    let started = Instant::now();
    // plans and phase-plane pictures of every default motion
    crane_sim::error::create_dir(&out)?;
    for name in ["circle", "circle-paper", "parabola", "pile-to-bunk"] {
        let spec = load_spec(&specs.join(format!("{name}.toml")))?;
        let plan = crane_motions::plan::plan_spec(&spec)?;
        for line in plan.summary_lines().iter().take(3) {
            say!("{line}");
        }
        plan.write_json(&out.join(format!("{name}.json")))
            .map_err(SimError::from)?;
        crane_motions::plot::write_phase_plane(&plan, &out.join(format!("{name}-phase.svg")))
            .map_err(SimError::from)?;
    }
    let ctx = experiment_context(setup, specs, library, reference, out.clone(), runs)?;
    let lines = run_all(&ctx)?;
    say!();
    for l in lines {
        say!("{l}");
    }
    say!(
        "wrote {} (summary.md, MCAP logs, SVG figures) in {:.1} s",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `bake SPEC`: one table on the chosen crane.
fn bake_command(
    setup: &Setup,
    options: &BakeOptions,
    source: Source,
    out: Option<PathBuf>,
) -> Result<(), SimError> {
    let BakeOptions {
        spec,
        crane: crane_name,
        estimator,
        name,
        calibration_runs,
        oil_envelope,
        velocity_fraction,
    } = options;
    check_count("--calibration-runs", *calibration_runs, 1000)?;
    // a table name is 1 to 32 bytes (FORMAT.md): refused before any work
    if let Some(n) = &name {
        if n.is_empty() || n.len() > crane_core::table::NAME_LEN || n.contains('\0') {
            return Err(SimError::Invalid(format!(
                "--name {n:?}: a table name is 1 to {} bytes without NUL",
                crane_core::table::NAME_LEN
            )));
        }
    }
    let spec = planned_at(load_spec(spec)?, *velocity_fraction)?;
    let on = crane_at(setup.dt, crane_name, &setup.params, &spec.crane)?;
    let settings = BakeSettings {
        estimator: match estimator {
            EstimatorArg::Map => EstimatorChoice::PressureMap,
            EstimatorArg::Paper => EstimatorChoice::PaperBezier,
        },
        calibration_runs: *calibration_runs,
        oil_conditions: *oil_envelope,
        ..setup.settings
    };
    let table_name = name.clone().unwrap_or_else(|| spec.name.clone());
    let path = match out {
        Some(p) => p,
        None => {
            // the name becomes a file name in the library, never a path
            let plain = !table_name.is_empty()
                && !table_name.starts_with('.')
                && Path::new(&table_name).file_name() == Some(std::ffi::OsStr::new(&table_name));
            if !plain {
                return Err(SimError::Invalid(format!(
                    "motion name {table_name:?} is not a plain file name: give the output with --out"
                )));
            }
            Path::new(DEFAULT_LIBRARY).join(format!("{table_name}.bin"))
        }
    };
    let key = signing_key(setup)?;
    bake_one(
        spec,
        name.as_deref(),
        &setup.params,
        &on,
        &settings,
        &key,
        (
            &source,
            (!matches!(source, Source::Record(_) | Source::NextStage(..)))
                .then_some(path.as_path()),
        ),
    )
}

/// `working-day`: the library across the lab crane's envelope.
fn working_day(
    setup: &Setup,
    runs: usize,
    crane: &str,
    library: &Path,
    vary: &str,
    report: Option<&Path>,
) -> Result<(), SimError> {
    use crane_sim::studies::working_day::{Report, Vary, REPORT_VARIANTS};
    check_count("--runs", runs, 100_000)?;
    let varied = Vary::parse(vary).map_err(|other| {
        SimError::Invalid(format!(
            "--vary {vary}: unknown condition {other:?} (payload, oil, zeros, preload)"
        ))
    })?;
    let lab = crane_at(setup.dt, crane, &setup.params, &setup.crane)?;
    let envelope = lab.params.envelope.ok_or_else(|| {
        SimError::Invalid(format!(
            "crane {}: its plant file states no [envelope]",
            lab.label
        ))
    })?;
    let tables: Vec<(&str, Vec<u8>)> = LIBRARY
        .iter()
        .map(|&(name, _, _)| Ok((name, crane_sim::build::library::table(library, name)?)))
        .collect::<Result<_, SimError>>()?;
    let day = Report {
        tables: &tables,
        crane: &lab,
        nominal: &setup.params,
        envelope: &envelope,
        runs,
    };
    let Some(path) = report else {
        let text = day.section(varied, true)?;
        say!("{}", text.trim_end());
        return Ok(());
    };
    // every variant the docs report, then the zero shifts once
    let mut text = format!(
        "# A working day on crane {}\n\nWritten by `cargo run --release -p crane-sim -- working-day --report docs/working-day.md` ({runs} runs per motion and variant, the committed library; CI checks that this file is what the command writes). Deterministic: the same seeds on every machine.\n\n",
        lab.label
    );
    for (k, &variant) in REPORT_VARIANTS.iter().enumerate() {
        let last = k + 1 == REPORT_VARIANTS.len();
        text.push_str(&day.section(variant, last)?);
        text.push('\n');
    }
    write(path, text.as_bytes())?;
    say!("wrote {}", path.display());
    Ok(())
}

/// `envelope`: the rated load on the library's motions, against what the
/// crane's plant file states.
fn envelope(setup: &Setup, specs: &Path, crane_name: &str) -> Result<(), SimError> {
    use crane_sim::studies::envelope::{pressure_limits, rate, rated_payload_kg, MotionLimit};
    let on = crane_at(setup.dt, crane_name, &setup.params, &setup.crane)?;
    let mut motions = Vec::new();
    for &(name, spec_name, _) in &LIBRARY {
        let spec = load_spec(&specs.join(format!("{spec_name}.toml")))?;
        let plan = crane_motions::plan::plan_within_limits(&spec)?;
        motions.push((name.to_string(), plan.trajectory));
    }
    let mut ratings = rate(&on.params, &on.plant, &motions);
    for (r, (_, traj)) in ratings.iter_mut().zip(&motions) {
        let upper = r.relief.payload_kg.min(r.supply.payload_kg);
        r.tracked = Some(crane_sim::studies::envelope::largest_tracked_payload(
            &on.params,
            &setup.params,
            &setup.crane,
            traj,
            upper,
        )?);
    }
    let (relief, supply) = pressure_limits(&on.params);
    say!(
        "crane {}: largest tip mass (grapple and load) per library motion, every chamber at most {:.1} MPa (relief {:.1} MPa less {:.0}%), and at most {:.1} MPa (supply less the compensator's Δp: full flow)",
        on.label,
        relief * 1e-6,
        on.params.supply.relief_pa * 1e-6,
        100.0 * crane_sim::studies::envelope::RELIEF_MARGIN,
        supply * 1e-6
    );
    let at = |m: &MotionLimit| {
        m.limiting.map_or_else(
            || "none below 1000 kg".to_string(),
            |l| {
                format!(
                    "{} chamber {} at t = {:.2} s",
                    crane_motions::crane::JOINT_NAMES[l.joint],
                    l.chamber,
                    l.t_s
                )
            },
        )
    };
    say!("| motion | rigid body, relief margin [kg] | where | rigid body, full flow [kg] | where | tracked, relief margin [kg] | where |");
    say!("|---|---|---|---|---|---|---|");
    for r in &ratings {
        let tracked = r.tracked.unwrap_or(r.relief);
        say!(
            "| {} | {:.1} | {} | {:.1} | {} | {:.1} | {} |",
            r.motion,
            r.relief.payload_kg,
            at(&r.relief),
            r.supply.payload_kg,
            at(&r.supply),
            tracked.payload_kg,
            at(&tracked)
        );
    }
    let rated = rated_payload_kg(&ratings);
    say!("rated tip mass: {rated:.1} kg (the smallest over the motions and the three limits)");
    match on.params.envelope {
        Some(e) => {
            say!(
                "the plant file states {:.1} kg (grapple {:.1} kg: {:.1} kg of load), oil {} … {} °C, transducer zeros ±{:.0} kPa",
                e.rated_payload_kg,
                e.grapple_kg,
                e.rated_payload_kg - e.grapple_kg,
                e.oil_temperature_c[0],
                e.oil_temperature_c[1],
                e.transducer_zero_spread_pa * 1e-3
            );
            if e.rated_payload_kg > rated + crane_sim::studies::envelope::PAYLOAD_RESOLUTION_KG {
                return Err(SimError::Invalid(format!(
                    "crane {}: its plant file's envelope.rated_payload_kg = {} kg is above the derived {rated:.1} kg",
                    on.label, e.rated_payload_kg
                )));
            }
        }
        None => say!("the plant file states no [envelope]"),
    }
    Ok(())
}

/// `library`: every table of the library and of the reference set.
fn library(
    setup: &Setup,
    specs: &Path,
    (crane, velocity_fraction): (&str, Option<f64>),
    (out, reference): (&Path, &Path),
    source: &dyn Fn(&str) -> Source,
) -> Result<(), SimError> {
    let key = signing_key(setup)?;
    crane_sim::error::create_dir(out)?;
    crane_sim::error::create_dir(reference)?;
    let tables = LIBRARY
        .iter()
        .map(|t| (t, out))
        .chain(REFERENCE.iter().map(|t| (t, reference)));
    for (&(name, spec_name, estimator), out) in tables {
        let spec = planned_at(
            load_spec(&specs.join(format!("{spec_name}.toml")))?,
            velocity_fraction,
        )?;
        let on = crane_at(setup.dt, crane, &setup.params, &spec.crane)?;
        let settings = BakeSettings {
            estimator,
            ..setup.settings
        };
        bake_one(
            spec,
            Some(name),
            &setup.params,
            &on,
            &settings,
            &key,
            (&source(name), Some(&out.join(format!("{name}.bin")))),
        )?;
    }
    // the manifest last: a library cut short never matches it; pins in
    // file-name order (the board's pins before the manifest)
    let mut files: Vec<String> = LIBRARY.iter().map(|(n, _, _)| format!("{n}.bin")).collect();
    files.sort();
    crane_sim::build::library::write_manifest(out, &files)
}

/// `library-image`: the image of the library in `dir`, written to `out`.
fn library_image(setup: &Setup, dir: &Path, out: &Path) -> Result<(), SimError> {
    let key = signing_key(setup)?;
    let img = crane_sim::build::library_image::build(dir, &key)?;
    crane_motions::output::write_atomically(out, &img)?;
    say!(
        "wrote {} ({} bytes of the {}-byte library region at {:#010x}, signed with {}{})",
        out.display(),
        img.len(),
        crane_sim::build::library_image::REGION_BYTES,
        crane_sim::build::library_image::REGION_ADDRESS,
        key.public_hex(),
        if key.is_development() {
            ", the development key"
        } else {
            ""
        }
    );
    Ok(())
}

/// `manifest DIR`: the manifest of the tables in `dir`, in file-name order.
fn manifest(dir: &Path) -> Result<(), SimError> {
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .map_err(crane_sim::error::file_error(dir, "cannot read"))?
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".bin") && !n.starts_with('.'))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(SimError::Invalid(format!(
            "{}: no *.bin motion tables",
            dir.display()
        )));
    }
    crane_sim::build::library::write_manifest(dir, &files)?;
    say!(
        "wrote {} ({} tables)",
        dir.join(crane_sim::build::library::MANIFEST).display(),
        files.len()
    );
    Ok(())
}

/// `replay TABLE`: one open-loop replay under a scenario, its MCAP log and
/// metrics under `out`.
fn replay_command(
    setup: &Setup,
    table: &Path,
    out: &Path,
    crane_name: &str,
    scenario: Option<&Path>,
) -> Result<(), SimError> {
    let crane = &setup.crane;
    let (bytes, header) = table_for_crane(table, crane)?;
    let period_s = f64::from(header.table_period_us) * 1e-6;
    let duration_s = f64::from(header.sample_count - 1) * period_s;
    let mut resolved = match scenario {
        Some(path) => ScenarioFile::from_file(path)?.resolve(
            &path.display().to_string(),
            period_s,
            duration_s,
            crane_sim::replays::golden::GOLDEN_SEED,
        )?,
        None => ScenarioFile::default().resolve(
            "",
            period_s,
            duration_s,
            crane_sim::replays::golden::GOLDEN_SEED,
        )?,
    };
    let mut on = crane_at(setup.dt, crane_name, &setup.params, crane)?;
    resolved.put_on(
        &mut on,
        crane,
        &setup.params,
        setup.dt,
        &scenario.map_or(String::new(), |p| p.display().to_string()),
    )?;
    crane_sim::error::create_dir(out)?;
    let mut sensors = on.sensors(resolved.seed);
    let log = replay(
        &bytes,
        &on.plant,
        &mut sensors,
        resolved.start_offset,
        &resolved.scenario,
    )?;
    // the outputs are named after the files given on the command line,
    // never after the table's own name (a table is data: its name could be
    // a path): TABLE-SCENARIO.mcap in --out
    let stem = |p: &Path| {
        p.file_stem().map_or_else(
            || "replay".to_string(),
            |s| s.to_string_lossy().into_owned(),
        )
    };
    let name = scenario.map_or_else(|| stem(table), |s| format!("{}-{}", stem(table), stem(s)));
    write_mcap(&log, &out.join(format!("{name}.mcap")))?;
    let me = metrics(&log);
    write_replay_metrics(
        &log,
        &me,
        &on.label,
        &out.join(format!("{name}-metrics.json")),
    )?;
    print_replay(&name, &log, &me, &on.label);
    say!("wrote {}", out.display());
    Ok(())
}

/// The signed table at `path`, its signature verified, parsed, and made
/// for `crane` (its initial configuration within the crane's limits).
fn table_for_crane(
    path: &Path,
    crane: &Crane,
) -> Result<(Vec<u8>, crane_core::table::TableHeader), SimError> {
    let bytes = crane_sim::build::signing::read_table(path)?;
    let parsed = crane_core::MotionTable::parse(&bytes).map_err(|e| SimError::Table {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let header = *parsed.header();
    let initial = header.initial.map(|v| v.to_f64());
    if let Some((joint, bound, limit)) = crane.limits.position_violation(&initial, 1e-6) {
        return Err(SimError::Table {
            path: path.display().to_string(),
            message: format!(
                "made for another crane: its initial {} = {:.4} is {bound} {limit} of crane {}",
                crane_motions::crane::JOINT_NAMES[joint],
                initial[joint],
                crane.name
            ),
        });
    }
    Ok((bytes, header))
}

/// A replay's metrics as JSON (`TABLE-SCENARIO-metrics.json`).
fn write_replay_metrics(
    log: &crane_sim::replays::replay::ReplayLog,
    me: &crane_sim::replays::replay::Metrics,
    crane_label: &str,
    path: &Path,
) -> Result<(), SimError> {
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "motion": log.name,
        "crane": crane_label,
        "final_state": log.final_state.name(),
        "fault": log.fault,
        "abort_t_s": log.abort_t_s,
        "tip_max_m": me.tip_max_m,
        "tip_rms_m": me.tip_rms_m,
        "tip_at_end_m": me.tip_final_m,
        "joint_limit_contact": log.joint_limit_contact,
        "estimate_rms": me.estimate_rms,
        "estimate_max": me.estimate_max,
        "estimate_out_of_domain": me.estimate_out_of_domain,
        "nominal_baseline_rms": me.joint_rms,
        "nominal_baseline_max": me.joint_max,
        "fingerprint": log.fingerprint,
        "events": log.events,
    }))?;
    write(path, text.as_bytes())
}

/// What a replay did, for the terminal: its end, the tip's deviation, the
/// estimate against the nominal positions, its events.
fn print_replay(
    name: &str,
    log: &crane_sim::replays::replay::ReplayLog,
    me: &crane_sim::replays::replay::Metrics,
    crane_label: &str,
) {
    say!(
        "{name}: {} on crane {} ({} running samples), table fingerprint {}",
        log.final_state,
        crane_label,
        me.samples,
        log.fingerprint
    );
    say!(
        "  tip deviation max {:.1} mm, RMS {:.1} mm",
        1e3 * me.tip_max_m,
        1e3 * me.tip_rms_m
    );
    say!(
        "  estimate error RMS q2 {:.4} q3 {:.4} q4 {:.4} (nominal positions {:.4} / {:.4} / {:.4})",
        me.estimate_rms[1],
        me.estimate_rms[2],
        me.estimate_rms[3],
        me.joint_rms[1],
        me.joint_rms[2],
        me.joint_rms[3]
    );
    for e in &log.events {
        say!("  t = {:.2} s: {}", e.t, e.message);
    }
}

/// The experiments' context: the lab crane and the fleet at `--dt`, the
/// folders, `runs` Monte Carlo runs from ±0.02 starts, the golden seed for
/// the single replays, progress bars on.
fn experiment_context(
    setup: &Setup,
    specs: PathBuf,
    library: PathBuf,
    reference: PathBuf,
    out: PathBuf,
    runs: usize,
) -> Result<Context, SimError> {
    Ok(Context {
        lab: crane_at(setup.dt, "lab", &setup.params, &setup.crane)?,
        fleet: fleet_at(setup.dt, &setup.params, &setup.crane)?,
        params: setup.params.clone(),
        nominal: setup.nominal.clone(),
        specs,
        library,
        reference,
        out,
        settings: setup.settings,
        seed: crane_sim::replays::golden::GOLDEN_SEED,
        monte_carlo_runs: runs,
        monte_carlo_offset: 0.02,
        progress: true,
    })
}

/// `trim-study`: the demo's open loop against the trim, on its own (it
/// writes nothing: the lines go to standard output).
fn trim_study(setup: &Setup, revolutions: usize, specs: PathBuf) -> Result<(), SimError> {
    check_count("--revolutions", revolutions, 100)?;
    let ctx = experiment_context(
        setup,
        specs,
        PathBuf::from(DEFAULT_LIBRARY),
        PathBuf::from(DEFAULT_REFERENCE),
        PathBuf::new(),
        1,
    )?;
    let study = crane_sim::studies::trim_study::study(&ctx, revolutions)?;
    if let Some(t) = &study.trim {
        say!(
            "trim (the booms): valve gain q2 {:.3} q3 {:.3} rad/s per unit command, gain {:.2} / {:.2} per rad, authority {:.3} / {:.3} of full scale",
            t.valve_gain[1], t.valve_gain[2], t.gain[1], t.gain[2], t.authority[1], t.authority[2]
        );
    }
    for line in crane_sim::studies::trim_study::lines(&study) {
        say!("{line}");
    }
    Ok(())
}

/// `bench`: the real-time factor at `--dt` and at the reference step, the
/// accuracy the step costs, and the Monte Carlo throughput.
fn bench(setup: &Setup, runs: usize) -> Result<(), SimError> {
    check_count("--runs", runs, 100_000)?;
    // the step asked for and the fine reference, each: 60 simulated
    // seconds of varying commands, best of three runs
    for dt in [setup.dt, crane_sim::studies::experiments::REFERENCE_DT] {
        // the fine reference is 40 times slower: one repeat is long enough
        let repeats = if dt >= 1e-3 { 10 } else { 1 };
        let (sim_seconds, best) = real_time(&setup.nominal, dt, repeats)?;
        say!(
            "real-time factor: {:.0} (simulated {sim_seconds} s in {best:.3} s, best of 3, one thread, dt = {dt} s)",
            sim_seconds / best
        );
    }
    // what the step costs in accuracy: the library's motions replayed
    // at dt against the same replays at the reference step
    let lab = crane_at(setup.dt, "lab", &setup.params, &setup.crane)?;
    for motion in ["circle", "parabola"] {
        let table = crane_sim::build::signing::read_table(
            &Path::new(DEFAULT_LIBRARY).join(format!("{motion}.bin")),
        )?;
        let d = crane_sim::studies::experiments::step_accuracy(&table, &lab, setup.dt)?;
        say!(
            "accuracy at dt = {} s against {} s, {motion}: tip {:.3} mm; q1 / q2 / q3 {:.3} / {:.3} / {:.3} mrad, q4 {:.3} mm (largest differences over {} ticks)",
            setup.dt,
            crane_sim::studies::experiments::REFERENCE_DT,
            1e3 * d.tip_m,
            1e3 * d.joints[0],
            1e3 * d.joints[1],
            1e3 * d.joints[2],
            1e3 * d.joints[3],
            d.ticks
        );
    }
    // Monte Carlo throughput: the library's parabola (the table the
    // firmware flashes) from seeded offset starts, streamed over threads
    let spec = load_spec(&Path::new(DEFAULT_SPECS).join("parabola.toml"))?;
    let plan = crane_motions::plan::plan_spec(&spec)?;
    let table =
        crane_sim::build::signing::read_table(&Path::new(DEFAULT_LIBRARY).join("parabola.bin"))?;
    let ctx = Context {
        params: setup.params.clone(),
        nominal: setup.nominal.clone(),
        lab,
        fleet: Vec::new(),
        specs: PathBuf::from(DEFAULT_SPECS),
        library: PathBuf::from(DEFAULT_LIBRARY),
        reference: PathBuf::from(DEFAULT_REFERENCE),
        out: std::env::temp_dir().join("crane-sim-bench"),
        settings: setup.settings,
        seed: crane_sim::replays::golden::GOLDEN_SEED,
        monte_carlo_runs: runs,
        monte_carlo_offset: 0.02,
        progress: false,
    };
    crane_sim::error::create_dir(&ctx.out)?;
    let started = Instant::now();
    let lines = crane_sim::studies::experiments::monte_carlo(&ctx, &table, &plan)?.lines;
    for l in lines {
        say!("{l}");
    }
    say!(
        "monte carlo wall time: {runs} parabola replays in {:.2} s on {} threads",
        started.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    Ok(())
}

/// `golden record`: the golden vectors of the library and reference tables.
fn golden_record(
    setup: &Setup,
    out: &Path,
    library: &Path,
    reference: &Path,
    specs: &Path,
) -> Result<(), SimError> {
    let lab = crane_at(setup.dt, "lab", &setup.params, &setup.crane)?;
    for line in
        crane_sim::replays::golden::write_cases(&lab, &setup.params, &[library, reference], out)?
    {
        say!("{line}");
    }
    // the commissioning vectors: each plan signed as `commissioning-plan`
    // writes it, its tracking session on the lab crane
    let key = signing_key(setup)?;
    let (mut lines, mut play_lines) = (Vec::new(), Vec::new());
    for name in crane_sim::replays::golden::COMMISSIONING_MOTIONS {
        let spec = load_spec(&specs.join(format!("{name}.toml")))?;
        let plan = commissioning_plan_of(setup, &spec, &lab)?;
        let signed = key.sign(&plan);
        let model = Plant::new(&setup.params, &spec.crane);
        // each session as `crane-sim record` writes it: the board's
        // imported streams must be these files byte for byte
        let sim_recordings = SessionDir {
            dir: out.join(format!("{name}-commissioning-sim")),
            crane: "lab".into(),
            fingerprint: fingerprint(&spec, &setup.params, &lab.description(), &setup.settings),
        };
        crane_sim::error::create_dir(&sim_recordings.dir)?;
        let (_, requests) =
            crane_sim::build::bake::tracking_requests(&lab.description(), &setup.settings);
        write(&out.join(format!("{name}-commissioning.plan")), &signed)?;
        for request in requests {
            let v = crane_sim::replays::golden::record_commissioning(
                name,
                &plan,
                &model,
                &lab,
                &setup.settings,
                request,
            )?;
            let case = format!(
                "{name}-commissioning-{:02}-{}",
                request.load_point, request.repeat
            );
            write(&out.join(format!("{case}.in")), &v.input)?;
            write(&out.join(format!("{case}.expected")), &v.expected)?;
            crane_sim::build::recording::write_tracking(&sim_recordings, &plan, &request, &v.log)?;
            let tip_mass = match request.conditions {
                crane_sim::build::sessions::RunConditions::Under { tip_mass_kg, .. } => {
                    tip_mass_kg.to_string()
                }
                crane_sim::build::sessions::RunConditions::AsIs => "-".into(),
            };
            lines.push(format!(
                "{case}\t{name}\t{}\t{}\t{}\t{tip_mass}",
                v.rows, request.load_point, request.repeat
            ));
            say!(
                "{case}\t{name}\t{} rows, load point {} session {} (tip mass {tip_mass} kg)",
                v.rows,
                request.load_point,
                request.repeat
            );
        }
        play_lines.extend(golden_plays(
            setup,
            out,
            (name, &spec),
            (&signed, &key),
            &lab,
            &sim_recordings,
        )?);
    }
    write(
        &out.join("commissioning.tsv"),
        format!("{}\n", lines.join("\n")).as_bytes(),
    )?;
    write(
        &out.join("plays.tsv"),
        format!("{}\n", play_lines.join("\n")).as_bytes(),
    )?;
    say!("wrote {}", out.display());
    Ok(())
}

/// The play vectors of the motion `name`'s bake on `crane`, one batch per
/// stage (a table and a kind, as `commissioning-stage` names them):
/// `NAME-plays-K.region` (the signed plan, then the image of the stage's
/// table), `.in` and `.expected` (the plays' vectors in order) and
/// `.requests.json` (what each play was asked), and each play's session
/// as the simulator records it in `sim_recordings`; returns the lines of
/// `plays.tsv` (case, motion, plays, the table's SHA-256 prefix, kind).
fn golden_plays(
    setup: &Setup,
    out: &Path,
    (name, spec): (&str, &MotionSpec),
    (signed_plan, key): (&[u8], &SigningKey),
    crane: &SimCrane,
    sim_recordings: &SessionDir,
) -> Result<Vec<String>, SimError> {
    let model = Plant::new(&setup.params, &spec.crane);
    let tables = crane_sim::replays::play_vectors::record_plays(
        spec,
        &model,
        crane,
        &setup.settings,
        sim_recordings.fingerprint,
    )?;
    let mut lines = Vec::new();
    for (k, t) in tables.iter().enumerate() {
        let case = format!("{name}-plays-{k}");
        let region =
            crane_sim::build::library_image::play_region(signed_plan, &key.sign(&t.table), key)?;
        write(&out.join(format!("{case}.region")), &region)?;
        let (mut input, mut expected) = (Vec::new(), Vec::new());
        for p in &t.plays {
            input.extend_from_slice(&p.input);
            expected.extend_from_slice(&p.expected);
            crane_sim::build::recording::write_play(sim_recordings, &t.table, &p.request, &p.log)?;
        }
        write(&out.join(format!("{case}.in")), &input)?;
        write(&out.join(format!("{case}.expected")), &expected)?;
        let requests: Vec<_> = t.plays.iter().map(|p| p.request).collect();
        let json = serde_json::to_vec_pretty(&requests)
            .map_err(|e| SimError::Invalid(format!("{case}: the requests: {e}")))?;
        write(&out.join(format!("{case}.requests.json")), &json)?;
        let sha = crane_sim::build::digest::sha256_hex(&t.table);
        say!(
            "{case}\t{name}\t{} plays of table {}",
            t.plays.len(),
            &sha[..12]
        );
        let kind = t.plays.first().map_or("", |p| p.request.kind.name());
        lines.push(format!(
            "{case}\t{name}\t{}\t{}\t{kind}",
            t.plays.len(),
            &sha[..12]
        ));
    }
    Ok(lines)
}

/// The unsigned commissioning plan of `spec` for `crane`, with the bake's
/// default settings and fingerprint.
fn commissioning_plan_of(
    setup: &Setup,
    spec: &MotionSpec,
    crane: &SimCrane,
) -> Result<Vec<u8>, SimError> {
    let model = Plant::new(&setup.params, &spec.crane);
    let described = crane.description();
    let fp = fingerprint(spec, &setup.params, &described, &setup.settings);
    let plan = crane_motions::plan::plan_within_limits(spec)?;
    crane_sim::build::bake::tracking_plan(
        &plan.trajectory,
        &model.hydraulics,
        &described,
        &setup.settings,
        fp,
    )
}

/// The streamed session's rows, phases and commands are the golden
/// vector's expected outputs at `expected` (QEMU's check), or the first
/// tick they differ.
fn check_streamed_outputs(
    decoded: &crane_sim::build::board_stream::Decoded,
    expected: &Path,
    log: &Path,
) -> Result<(), SimError> {
    let bytes = read_file(expected)?;
    let streamed: Vec<u8> = decoded
        .records
        .iter()
        .flat_map(|r| {
            crane_core::vector::encode_commissioning_output(
                r.row,
                r.phase,
                &r.commands.map(crane_core::ValveCommand::from_raw),
            )
        })
        .collect();
    if streamed != bytes {
        let n = crane_core::vector::COMMISSIONING_OUTPUT_LEN;
        let tick = streamed
            .chunks(n)
            .zip(bytes.chunks(n))
            .position(|(a, b)| a != b)
            .unwrap_or(streamed.len().min(bytes.len()) / n);
        return Err(SimError::Invalid(format!(
            "{}: the streamed session differs from {} from tick {tick} ({} and {} ticks)",
            log.display(),
            expected.display(),
            streamed.len() / n,
            bytes.len() / n
        )));
    }
    Ok(())
}

/// The folder `out` (created) a board's sessions of crane `crane` and the
/// bake `fingerprint` are imported into, served as a build reads it (the
/// crane's joint limits and end stops, the kit spanning its limits).
fn import_folder(
    setup: &Setup,
    out: &Path,
    crane: &str,
    fingerprint: [u8; crane_core::table::FINGERPRINT_LEN],
) -> Result<Recorded, SimError> {
    // the crane the sessions are for: the builder's checks of a written
    // recording need its joint limits
    let on = crane_at(setup.dt, crane, &setup.params, &setup.crane)?;
    let described = on.description();
    crane_sim::error::create_dir(out)?;
    Ok(Recorded {
        from: SessionDir {
            dir: out.to_path_buf(),
            crane: crane.to_string(),
            fingerprint,
        },
        bounds: SensorBounds::of(&described),
        kit: crane_sim::build::commissioning::Kit::spanning(&described.kinematics.limits),
    })
}

/// `recording import LOG --elf ELF --plan PLAN --out DIR`: the board's
/// stream as a tracking session.
#[allow(clippy::too_many_arguments)]
fn recording_import(
    setup: &Setup,
    log: &Path,
    elf: &Path,
    plan_path: &Path,
    out: &Path,
    crane: &str,
    (load_point, repeat): (usize, usize),
    tip_mass_kg: Option<f64>,
    expect: Option<&Path>,
) -> Result<(), SimError> {
    use crane_core::commissioning::TrackingPlan;
    if repeat >= crane_sim::build::bake::TRACKING_REPEATS {
        return Err(SimError::Invalid(format!(
            "--repeat {repeat}: a load point is tracked {} times (0 … {})",
            crane_sim::build::bake::TRACKING_REPEATS,
            crane_sim::build::bake::TRACKING_REPEATS - 1
        )));
    }
    let stream = read_file(log)?;
    let plan_file = read_file(plan_path)?;
    let unsigned = crane_sim::build::signing::verified_table(&plan_file, plan_path)?;
    let plan = TrackingPlan::parse(&unsigned)
        .map_err(|e| SimError::Invalid(format!("{}: {e}", plan_path.display())))?;
    if let Some(m) = tip_mass_kg {
        if !(m.is_finite() && m > 0.0 && m < 10_000.0) {
            return Err(SimError::Invalid(format!(
                "--tip-mass-kg {m}: a tip mass is above 0 and below 10000 kg"
            )));
        }
    }
    let decoded = crane_sim::build::board_stream::decode(&stream, &read_file(elf)?)
        .map_err(|e| SimError::Invalid(format!("{}: {e}", log.display())))?;
    let session = crane_sim::build::board_stream::tracking_log(&decoded, &plan)
        .map_err(|e| SimError::Invalid(format!("{}: {e}", log.display())))?;
    if let Some(expected) = expect {
        check_streamed_outputs(&decoded, expected, log)?;
    }
    let request = crane_sim::build::bake::track_request(
        &setup.settings,
        load_point,
        repeat,
        match tip_mass_kg {
            Some(m) => crane_sim::build::sessions::RunConditions::Under {
                tip_mass_kg: m,
                oil_c: None,
            },
            None => crane_sim::build::sessions::RunConditions::AsIs,
        },
    );
    let recorded = import_folder(setup, out, crane, plan.fingerprint())?;
    let path =
        crane_sim::build::recording::write_tracking(&recorded.from, &unsigned, &request, &session)?;
    // read back as a build reads it: every check of a recording applies
    use crane_sim::build::sessions::Sessions as _;
    if let Err(e) = recorded.track(&unsigned, &request) {
        let _ = std::fs::remove_file(&path);
        return Err(e);
    }
    let ticks = decoded.records.len().max(1);
    say!(
        "{}: {} records ({} rows tracked) and {} other lines in {} stream bytes: {:.1} bytes per tick, {:.2} kB/s at the plan's {} µs period",
        log.display(),
        decoded.records.len(),
        session.ticks.len(),
        decoded.other_lines.len(),
        stream.len(),
        stream.len() as f64 / ticks as f64,
        stream.len() as f64 / ticks as f64 / (f64::from(plan.period_us()) * 1e-6) / 1e3,
        plan.period_us()
    );
    if expect.is_some() {
        say!("rows, phases and commands identical to the expected records");
    }
    say!("wrote {}", path.display());
    Ok(())
}

/// The unsigned commissioning plan and table of a commissioning-play
/// `region` (read from `path`): the signed plan at its start, and the
/// table at `index` of the library image after it, each verified against
/// the build's trusted keys.
fn play_region_parts(
    region: &[u8],
    path: &Path,
    index: u8,
) -> Result<(Vec<u8>, Vec<u8>), SimError> {
    use crane_core::commissioning::{plan_len, play_image_offset};
    let refused = |why: String| SimError::Invalid(format!("{}: {why}", path.display()));
    let signed_plan = plan_len(region)
        .map(|n| n + crane_core::signature::TRAILER_LEN)
        .and_then(|n| region.get(..n))
        .ok_or_else(|| refused("does not start with a commissioning plan".into()))?;
    let plan = crane_sim::build::signing::verified_table(signed_plan, path)?;
    let trusted = crane_sim::build::signing::trusted_keys()?;
    let image = play_image_offset(region)
        .and_then(|at| region.get(at..))
        .ok_or_else(|| refused("no library image after the plan".into()))?;
    let image = crane_core::image::LibraryImage::parse_verified(image, &trusted)
        .map_err(|e| refused(format!("the library image after the plan: {e}")))?;
    let table = image
        .table(usize::from(index))
        .ok_or_else(|| refused(format!("the image has no table {index}")))?;
    Ok((
        plan,
        crane_sim::build::signing::verified_table(table, path)?,
    ))
}

/// `recording import-plays LOG --elf ELF --region REGION --requests FILE
/// --out DIR`: the board's stream of plays as play sessions.
fn recording_import_plays(
    setup: &Setup,
    (log, elf): (&Path, &Path),
    (region_path, table_index): (&Path, u8),
    requests_path: &Path,
    out: &Path,
    crane: &str,
) -> Result<(), SimError> {
    use crane_core::commissioning::TrackingPlan;
    use crane_sim::build::sessions::{RunRequest, Sessions as _};
    let stream = read_file(log)?;
    let (plan_bytes, table_bytes) =
        play_region_parts(&read_file(region_path)?, region_path, table_index)?;
    let plan = TrackingPlan::parse(&plan_bytes)
        .map_err(|e| SimError::Invalid(format!("{}: {e}", region_path.display())))?;
    let table = crane_sim::build::sessions::parse_table(&table_bytes)?;
    if table.header().fingerprint != plan.fingerprint() {
        return Err(SimError::Invalid(format!(
            "{}: the table is of another bake than the plan (fingerprints differ)",
            region_path.display()
        )));
    }
    let requests: Vec<RunRequest> = serde_json::from_slice(&read_file(requests_path)?)
        .map_err(|e| SimError::Invalid(format!("{}: {e}", requests_path.display())))?;
    let decoded = crane_sim::build::board_stream::decode(&stream, &read_file(elf)?)
        .map_err(|e| SimError::Invalid(format!("{}: {e}", log.display())))?;
    let sessions = crane_sim::build::board_stream::play_logs(&decoded, &plan, &table, &requests)
        .map_err(|e| SimError::Invalid(format!("{}: {e}", log.display())))?;
    // read back as a build reads them: every check of a recording applies
    let recorded = import_folder(setup, out, crane, plan.fingerprint())?;
    // all or nothing: a refused play removes every session written here
    let mut written = Vec::with_capacity(sessions.len());
    for (request, session) in requests.iter().zip(&sessions) {
        let checked =
            crane_sim::build::recording::write_play(&recorded.from, &table_bytes, request, session)
                .and_then(|path| {
                    written.push(path);
                    recorded.play(&table_bytes, request)
                });
        if let Err(e) = checked {
            for path in &written {
                let _ = std::fs::remove_file(path);
            }
            return Err(e);
        }
    }
    let records: usize = decoded.plays.iter().map(|p| p.records.len()).sum();
    let ticks = records.max(1);
    let period_s = f64::from(table.header().table_period_us) * 1e-6;
    say!(
        "{}: {} plays, {records} play records and {} other lines in {} stream bytes: {:.1} bytes per tick, {:.2} kB/s at the table's {} µs period",
        log.display(),
        decoded.plays.len(),
        decoded.other_lines.len(),
        stream.len(),
        stream.len() as f64 / ticks as f64,
        stream.len() as f64 / ticks as f64 / period_s / 1e3,
        table.header().table_period_us
    );
    for line in &decoded.other_lines {
        say!("board: {line}");
    }
    say!(
        "wrote {} play sessions into {}",
        sessions.len(),
        out.display()
    );
    Ok(())
}

/// `commissioning-plan SPEC --crane CRANE --out FILE`.
fn commissioning_plan_command(
    setup: &Setup,
    spec: &Path,
    crane_name: &str,
    out: &Path,
    velocity_fraction: Option<f64>,
) -> Result<(), SimError> {
    crane_motions::output::check_replaceable(out).map_err(SimError::from)?;
    let spec = planned_at(load_spec(spec)?, velocity_fraction)?;
    let crane = crane_at(setup.dt, crane_name, &setup.params, &spec.crane)?;
    let plan = commissioning_plan_of(setup, &spec, &crane)?;
    let key = signing_key(setup)?;
    let parsed = crane_core::commissioning::TrackingPlan::parse(&plan)
        .map_err(|e| SimError::Invalid(format!("commissioning plan: {e}")))?;
    write(out, &key.sign(&plan))?;
    say!(
        "{}: commissioning plan for crane {}, {} rows at {} µs, {} bytes signed with the {} key, fingerprint {}",
        spec.name,
        crane.label,
        parsed.rows(),
        parsed.period_us(),
        plan.len() + crane_core::signature::TRAILER_LEN,
        if key.is_development() { "development" } else { "given" },
        crane_sim::build::digest::hex(&parsed.fingerprint())
    );
    say!(
        "flash it into the library region (commissioning mode needs the commissioning key held at power-up): probe-rs download --chip STM32F407VGTx --binary-format bin --base-address 0x08020000 {}",
        out.display()
    );
    Ok(())
}

/// `golden compare EXPECTED ACTUAL`: the firmware's outputs against the host's.
fn golden_compare(expected: &Path, actual: &Path) -> Result<(), SimError> {
    let ticks = crane_sim::replays::golden::compare(&read_file(expected)?, &read_file(actual)?)
        .map_err(|e| match e {
            SimError::GoldenMismatch { .. } | SimError::Invalid(_) => SimError::Invalid(format!(
                "{} vs {}: {e}",
                actual.display(),
                expected.display()
            )),
            e => e,
        })?;
    say!("{}: {ticks} ticks identical", actual.display());
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
