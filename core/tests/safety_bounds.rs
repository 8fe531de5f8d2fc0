//! What a signed table can make the firmware believe: the bounds the
//! firmware owns (FORMAT.md "Supervision limits"), checked here against
//! their documented values, not against `SafetyLimits::FIRMWARE`.
//!
//! - The committed library's pressure-map windows see their joints: the
//!   least sensitive window's span over its band, as a fraction of the
//!   start tolerance, printed (`-- --nocapture`).
//! - Zeroed or shrunk gains are refused naming `window.gain`, and only
//!   because of that rule.
//! - A proptest over CRC-valid mutants of a table signed with a test key:
//!   no mutant the firmware accepts widens supervision past a bound.

use crane_core::signature::{self, PublicKey, DEVELOPMENT_KEY};
use crane_core::table::EstimatorKind;
use crane_core::{ConfigError, Controller, MotionTable, SafetyLimits};
use ed25519_dalek::{Signer as _, SigningKey};
use proptest::prelude::*;

const LIBRARY: [(&str, &[u8]); 4] = [
    ("circle", include_bytes!("../../motions/library/circle.bin")),
    (
        "parabola",
        include_bytes!("../../motions/library/parabola.bin"),
    ),
    (
        "parabola-trim",
        include_bytes!("../../motions/library/parabola-trim.bin"),
    ),
    (
        "pile-to-bunk",
        include_bytes!("../../motions/library/pile-to-bunk.bin"),
    ),
];

/// The table a committed file signs.
fn table_bytes(file: &[u8]) -> Vec<u8> {
    signature::verify(file, &[DEVELOPMENT_KEY])
        .unwrap()
        .to_vec()
}

fn i32_at(b: &[u8], at: usize) -> i32 {
    i32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

/// Per window and observed joint: Σ_a |K_ja|·(hi_a − lo_a) [rad or m] over
/// the start tolerance (FORMAT.md: gains raw K·2⁴⁸, bands in Pa).
fn span_ratios(t: &MotionTable<'_>) -> Vec<(u8, f64)> {
    let h = t.header();
    let l = t.window_layout();
    let mut out = Vec::new();
    for w in 0..u32::from(h.estimator_count) {
        let b = t.window_bytes(w);
        for (row, &j) in l.row_joints().iter().enumerate() {
            let span: f64 = l
                .column_actuators()
                .iter()
                .enumerate()
                .map(|(c, &a)| {
                    let k = f64::from(i32_at(b, l.gains() + 4 * (row * l.columns() + c)));
                    let a = 4 * usize::from(a);
                    let width = f64::from(i32_at(b, l.domain_high() + a))
                        - f64::from(i32_at(b, l.domain_low() + a));
                    k.abs() / 2f64.powi(48) * width
                })
                .sum();
            let tolerance = h.start_tolerance[usize::from(j)].to_f64();
            out.push((j, span / tolerance));
        }
    }
    out
}

#[test]
fn the_library_windows_see_their_joints() {
    for (name, file) in LIBRARY {
        let bytes = table_bytes(file);
        let t = MotionTable::parse(&bytes).unwrap();
        let ratios = span_ratios(&t);
        for joint in [1u8, 2] {
            let mut r: Vec<f64> = ratios
                .iter()
                .filter(|(j, _)| *j == joint)
                .map(|(_, r)| *r)
                .collect();
            r.sort_by(f64::total_cmp);
            println!(
                "{name} q{}: window span / start tolerance: lowest {:.2}, median {:.2} over {} windows (the firmware's floor: 1/8)",
                joint + 1,
                r[0],
                r[r.len() / 2],
                r.len()
            );
            assert!(r[0] >= 1.0 / 8.0);
        }
        let period = t.header().table_period_us;
        assert!(Controller::new(t, period).is_ok());
    }
}

/// The circle with every window's gains multiplied by `factor`, CRC fixed.
fn scaled_gains(factor: f64) -> Vec<u8> {
    let mut bytes = table_bytes(LIBRARY[0].1);
    let t = MotionTable::parse(&bytes).unwrap();
    let l = *t.window_layout();
    let windows = u32::from(t.header().estimator_count);
    let first = t.window_bytes(0).as_ptr() as usize - bytes.as_ptr() as usize;
    let len = t.window_bytes(0).len();
    for w in 0..windows as usize {
        for g in 0..l.rows() * l.columns() {
            let at = first + w * len + l.gains() + 4 * g;
            let k = (f64::from(i32_at(&bytes, at)) * factor).round() as i32;
            bytes[at..at + 4].copy_from_slice(&k.to_le_bytes());
        }
    }
    crane_core::encode::fix_crc(&mut bytes);
    bytes
}

#[test]
fn zeroed_or_shrunk_gains_are_refused_naming_the_field() {
    let refused = Err(ConfigError::LoosensSafetyLimit {
        field: "window.gain",
    });
    // (the circle's least sensitive window moves q3 by 2.16 of its start
    // tolerance: shrunk 32-fold, 0.068, below the firmware's 1/8)
    for factor in [0.0, 1.0 / 32.0] {
        let bytes = scaled_gains(factor);
        let t = MotionTable::parse(&bytes).unwrap();
        assert_eq!(
            Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).map(|_| ()),
            refused,
            "×{factor}"
        );
        // the rule is what refuses it
        let without = SafetyLimits {
            min_window_span_q8: 0,
            ..SafetyLimits::FIRMWARE
        };
        assert!(Controller::with_limits(t, 10_000, &without).is_ok());
    }
    // halved: the circle's lowest window is at 1.08 of its tolerance
    let bytes = scaled_gains(0.5);
    assert!(Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).is_ok());
}

/// FORMAT.md "Supervision limits", restated: does an accepted table keep
/// every one?
fn within_documented_bounds(t: &MotionTable<'_>) -> Result<(), String> {
    let h = t.header();
    let check = |ok: bool, what: &str| if ok { Ok(()) } else { Err(what.to_string()) };
    check(
        h.max_deviation.iter().all(|d| d.to_f64() <= 0.06 + 1e-4),
        "deviation limit above 0.06",
    )?;
    check(
        h.start_tolerance.iter().all(|d| d.to_f64() < 0.05),
        "start tolerance at or above 0.05",
    )?;
    check(
        f64::from(h.deviation_ticks) * f64::from(h.table_period_us) <= 200_000.0,
        "debounce above 0.2 s",
    )?;
    check(h.table_period_us <= 20_000, "period above 20 ms")?;
    check(
        h.dp_allowed
            .iter()
            .all(|(lo, hi)| lo.raw() >= -25_000_000 && hi.raw() <= 25_000_000),
        "ΔP range beyond ±25 MPa",
    )?;
    let s = h.sensor;
    check(
        s.valid_min_counts >= 205 && s.valid_max_counts <= 3890,
        "sensor valid range",
    )?;
    check((328..=491).contains(&s.zero_counts), "sensor zero")?;
    let pa_per_count = f64::from(s.pa_per_count_q16) / 65536.0;
    check(
        (10e6 / 3276.0 - 1.0..=60e6 / 3276.0 + 1.0).contains(&pa_per_count),
        "sensor scale outside 10–60 MPa transducers",
    )?;
    // α ≥ 2π·f·T at 0.1 Hz
    let alpha_min = 2.0 * std::f64::consts::PI * 0.1 * f64::from(h.table_period_us) * 1e-6;
    check(
        f64::from(h.filter_alpha_q16) / 65536.0 >= alpha_min * 0.999
            && f64::from(h.filter2_alpha_q16) / 65536.0 >= alpha_min * 0.999,
        "filter cut-off below 0.1 Hz",
    )?;
    if h.estimator == EstimatorKind::PressureMap {
        let l = t.window_layout();
        for w in 0..u32::from(h.estimator_count) {
            let b = t.window_bytes(w);
            for a in 0..4 {
                let width = i64::from(i32_at(b, l.domain_high() + 4 * a))
                    - i64::from(i32_at(b, l.domain_low() + 4 * a));
                check(width <= 50_000_000, "band wider than 50 MPa")?;
            }
        }
        check(
            span_ratios(t).iter().all(|(_, r)| *r >= 1.0 / 8.0 - 1e-9),
            "a window sees less than 1/8 of the start tolerance",
        )?;
    }
    Ok(())
}

/// One rewrite of a supervision field of the parabola's table: a header
/// field (FORMAT.md offsets) or a pressure-map window's gain or band end
/// scaled, or every window's gains scaled, or every window's band of one
/// actuator set to ±`factor` × 20 MPa.
#[derive(Debug, Clone, Copy)]
enum Edit {
    Scale {
        at: usize,
        width: usize,
        factor: f64,
    },
    AllGains {
        factor: f64,
    },
    AllBands {
        actuator: usize,
        factor: f64,
    },
}

/// Edit `which` (0 … 19) at `lane` (a joint, actuator or window index).
fn edit(bytes: &[u8], which: usize, lane: usize, factor: f64) -> Edit {
    let t = MotionTable::parse(bytes).unwrap();
    let l = *t.window_layout();
    let windows = usize::from(t.header().estimator_count);
    let first = t.window_bytes(0).as_ptr() as usize - bytes.as_ptr() as usize;
    let at = first + (lane % windows) * t.window_bytes(0).len();
    let header: [(usize, usize); 14] = [
        (40, 4),  // table period
        (62, 2),  // deviation ticks
        (80, 4),  // start tolerance (per joint)
        (96, 4),  // deviation limit (per joint)
        (112, 4), // ΔP minimum (per actuator)
        (128, 4), // ΔP maximum (per actuator)
        (144, 2), // sensor zero
        (146, 2), // sensor valid minimum
        (148, 2), // sensor valid maximum
        (150, 2), // filter α₁
        (152, 4), // Pa per count
        (176, 2), // filter α₂
        (180, 4), // slew reference window
        (208, 2), // trim authority (open loop: must stay 0)
    ];
    let (at, width) = match which {
        n @ 0..=13 => {
            let (o, w) = header[n];
            let per_lane = if (2..=5).contains(&n) {
                4 * (lane % 4)
            } else {
                0
            };
            (o + per_lane, w)
        }
        14 => (at + l.gains() + 4 * (lane % (l.rows() * l.columns())), 4),
        15 => (at + l.domain_low() + 4 * (lane % 4), 4),
        16 => (at + l.domain_high() + 4 * (lane % 4), 4),
        17 => return Edit::AllGains { factor },
        _ => {
            return Edit::AllBands {
                actuator: lane % 4,
                factor,
            }
        }
    };
    Edit::Scale { at, width, factor }
}

/// The little-endian field at `at` times `factor`, saturated.
fn scale(bytes: &mut [u8], at: usize, width: usize, factor: f64) {
    let v = match width {
        2 => f64::from(u16::from_le_bytes(bytes[at..at + 2].try_into().unwrap())),
        _ => f64::from(i32_at(bytes, at)),
    };
    let scaled = (v * factor).round();
    match width {
        2 => bytes[at..at + 2].copy_from_slice(&(scaled.clamp(0.0, 65535.0) as u16).to_le_bytes()),
        _ => bytes[at..at + 4].copy_from_slice(
            &(scaled.clamp(-(2f64.powi(31)), 2f64.powi(31) - 1.0) as i32).to_le_bytes(),
        ),
    }
}

/// Applies `e` to the table `bytes` (whose layout `original` gives).
fn apply(bytes: &mut [u8], original: &[u8], e: Edit) {
    let t = MotionTable::parse(original).unwrap();
    let l = *t.window_layout();
    let first = t.window_bytes(0).as_ptr() as usize - original.as_ptr() as usize;
    let len = t.window_bytes(0).len();
    let windows = usize::from(t.header().estimator_count);
    match e {
        Edit::Scale { at, width, factor } => scale(bytes, at, width, factor),
        Edit::AllGains { factor } => {
            for w in 0..windows {
                for g in 0..l.rows() * l.columns() {
                    scale(bytes, first + w * len + l.gains() + 4 * g, 4, factor);
                }
            }
        }
        Edit::AllBands { actuator, factor } => {
            let half = (factor.abs() * 20e6).min(2f64.powi(26)) as i32;
            for w in 0..windows {
                let at = first + w * len + 4 * actuator;
                bytes[at + l.domain_low()..at + l.domain_low() + 4]
                    .copy_from_slice(&(-half).to_le_bytes());
                bytes[at + l.domain_high()..at + l.domain_high() + 4]
                    .copy_from_slice(&half.to_le_bytes());
            }
        }
    }
}

/// CRC-valid mutants of the parabola (one to three [`Edit`]s), signed with
/// a test key the "firmware" trusts: whatever the firmware accepts keeps
/// every documented bound. At least a tenth of the mutants are accepted,
/// so the property is exercised.
#[test]
fn no_accepted_signed_mutant_widens_supervision() {
    use proptest::test_runner::{Config, TestRunner};
    let key = SigningKey::from_bytes(&[42; 32]);
    let public = PublicKey(key.verifying_key().to_bytes());
    let original = table_bytes(LIBRARY[1].1);
    let factor = prop_oneof![
        Just(0.0),
        Just(0.1),
        Just(0.5),
        Just(0.9),
        Just(1.1),
        Just(1.5),
        Just(2.0),
        Just(10.0),
        Just(1000.0),
        Just(-1.0),
        0.0f64..4.0,
    ];
    let edits = proptest::collection::vec((0usize..19, 0usize..1000, factor), 1..4);
    let counts = std::cell::Cell::new((0u32, 0u32));
    let mut runner = TestRunner::new(Config::with_cases(400));
    runner
        .run(&edits, |edits| {
            let (mut accepted, cases) = counts.get();
            let mut bytes = original.clone();
            for (which, lane, factor) in edits {
                apply(&mut bytes, &original, edit(&original, which, lane, factor));
            }
            crane_core::encode::fix_crc(&mut bytes);
            let mut file = bytes.clone();
            file.extend_from_slice(&signature::trailer(&public, &key.sign(&bytes).to_bytes()));
            if let Ok(t) = signature::parse_verified(&file, &[public]) {
                let period = t.header().table_period_us;
                if Controller::new(MotionTable::parse(&bytes).unwrap(), period).is_ok() {
                    accepted += 1;
                    prop_assert_eq!(within_documented_bounds(&t), Ok(()));
                }
            }
            counts.set((accepted, cases + 1));
            Ok(())
        })
        .unwrap();
    let (accepted, cases) = counts.get();
    println!("{accepted} of {cases} signed mutants accepted, every one within the bounds");
    assert!(accepted * 10 >= cases, "{accepted} of {cases} accepted");
}
