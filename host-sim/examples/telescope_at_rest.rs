//! Why a table of several load points does not observe the telescope: at
//! rest the pressures measure three gravity loads (the inner and the outer
//! boom's torques, the telescope cylinder's force), and those depend on
//! four unknowns (the tip mass and the three boom joints). The study finds,
//! along every library motion and at the lab crane's lightest, middle and
//! heaviest load point, the direction (Δm, Δq2, Δq3, Δq4) that leaves all
//! three loads unchanged (the null vector of their 3 × 4 Jacobian, from
//! the simulator's rigid body) and prints how far the telescope moves per
//! kilogram along it: the telescope offset that 1 kg of tip-mass error
//! hides, or that reads as 1 kg.
//! Run from the repository root:
//! `cargo run --release -p crane-sim --example telescope_at_rest`.

use crane_sim::sim::rigid_body::Chain;
use nalgebra::{Matrix3, Matrix3x4};

/// Step of the finite differences: 1 kg, 1 mrad or 1 mm.
const STEP: f64 = 1e-3;

/// The gravity loads the rest pressures measure: inner and outer boom
/// torques, telescope force.
fn loads(
    params: &crane_sim::params::PlantParams,
    crane: &crane_motions::crane::Crane,
    kg: f64,
    q: &[f64; 4],
) -> [f64; 3] {
    let mut p = params.clone();
    p.payload_kg = kg;
    let t = Chain::of(&p, crane).gravity_torques(q);
    [t[1], t[2], t[3]]
}

/// The null vector (Δm, Δq2, Δq3, Δq4) of the 3 × 4 Jacobian: its signed
/// 3 × 3 minors.
fn null_vector(j: &Matrix3x4<f64>) -> [f64; 4] {
    std::array::from_fn(|skip| {
        let cols: Vec<usize> = (0..4).filter(|c| *c != skip).collect();
        let minor = Matrix3::from_fn(|r, c| j[(r, cols[c])]).determinant();
        if skip % 2 == 0 {
            minor
        } else {
            -minor
        }
    })
}

fn main() {
    let crane = crane_motions::crane::Crane::umea_lab();
    let lab = crane_sim::params::PlantParams::default_lab();
    println!("| motion | tip mass [kg] | at the start: Δq4 per kg [mm] | Δq2 / Δq3 per kg [mrad] | along the motion: \\|Δq4\\| per kg [mm] |");
    println!("|---|---|---|---|---|");
    for motion in ["circle", "parabola", "pile-to-bunk"] {
        let spec = crane_motions::spec::MotionSpec::from_file(std::path::Path::new(&format!(
            "motions/specs/{motion}.toml"
        )))
        .expect("a library spec");
        let trajectory = crane_motions::plan::plan_within_limits(&spec)
            .expect("the library plans")
            .trajectory;
        for kg in [72.0, 146.0, 220.0] {
            let per_kg = |q: &[f64; 4]| {
                let base = loads(&lab, &crane, kg, q);
                let heavier = loads(&lab, &crane, kg + STEP, q);
                let mut j = Matrix3x4::zeros();
                for r in 0..3 {
                    j[(r, 0)] = (heavier[r] - base[r]) / STEP;
                }
                for c in 1..4 {
                    let mut moved = *q;
                    moved[c] += STEP;
                    let m = loads(&lab, &crane, kg, &moved);
                    for r in 0..3 {
                        j[(r, c)] = (m[r] - base[r]) / STEP;
                    }
                }
                let n = null_vector(&j);
                [n[1] / n[0], n[2] / n[0], n[3] / n[0]]
            };
            let start = per_kg(&trajectory.q[0]);
            let along: Vec<f64> = trajectory
                .q
                .iter()
                .step_by(10)
                .map(|q| per_kg(q)[2].abs())
                .collect();
            let (lo, hi) = along
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(*v), h.max(*v)));
            println!(
                "| {motion} | {kg:.0} | {:.1} | {:.2} / {:.2} | {:.1} … {:.1} |",
                1e3 * start[2],
                1e3 * start[0],
                1e3 * start[1],
                1e3 * lo,
                1e3 * hi
            );
        }
    }
}
