//! What the application's host tests share: a pressure ADC and an
//! operator panel whose readings the test sets through shared cells, the
//! development key and the bake's signing, and the commissioning kit of
//! the commissioning and play tests. Each test binary uses a part of it.
#![allow(dead_code)]

use std::cell::Cell;
use std::rc::Rc;

use crane_core::SensorReadings;
use crane_firmware::io::{OperatorPanel, PanelReading, SensorAdc};

/// Pressure counts the test sets (`None`: the read fails), with a fixed
/// oil transmitter reading.
#[derive(Clone)]
pub struct Adc {
    /// The eight channels' counts the next read returns.
    pub counts: Rc<Cell<Option<[u16; 8]>>>,
    /// The oil transmitter's counts every read returns.
    pub oil_counts: u16,
}

impl SensorAdc for Adc {
    type Error = ();
    fn read(&mut self) -> Result<SensorReadings, ()> {
        self.counts
            .get()
            .map(|counts| SensorReadings {
                counts,
                oil_counts: self.oil_counts,
            })
            .ok_or(())
    }
}

/// Commissioning-kit counts the test sets (`None`: the read fails).
pub struct Kit(pub Rc<Cell<Option<[u16; 4]>>>);

impl crane_firmware::commissioning::KitAdc for Kit {
    type Error = ();
    fn read(&mut self) -> Result<[u16; 4], ()> {
        self.0.get().ok_or(())
    }
}

/// A panel whose reading the test sets directly.
#[derive(Clone, Default)]
pub struct Panel(pub Rc<Cell<PanelReading>>);

impl OperatorPanel for Panel {
    fn read(&mut self) -> PanelReading {
        self.0.get()
    }
}

/// Q16.16's one [rad, m].
pub const Q16: f64 = 65536.0;

/// The reference front end's counts at 0 Pa (`SensorCalibration::REFERENCE`).
pub const VENTED: u16 = 410;

/// The development key (`keys/development-signing-key.txt`), as the bake
/// signs with it.
pub fn development_key() -> ed25519_dalek::SigningKey {
    let text = include_str!("../../../../keys/development-signing-key.txt");
    let seed = crane_core::signature::key_from_text(text).unwrap();
    ed25519_dalek::SigningKey::from_bytes(&seed)
}

/// `bytes` signed with `key` as the bake signs: the bytes, then the
/// signature trailer.
pub fn signed_by(key: &ed25519_dalek::SigningKey, bytes: Vec<u8>) -> Vec<u8> {
    use ed25519_dalek::Signer as _;
    let public = crane_core::signature::PublicKey(key.verifying_key().to_bytes());
    let mut file = bytes.clone();
    file.extend_from_slice(&crane_core::signature::trailer(
        &public,
        &key.sign(&bytes).to_bytes(),
    ));
    file
}

/// `bytes` signed with the development key: a table or plan file.
pub fn signed(bytes: Vec<u8>) -> Vec<u8> {
    signed_by(&development_key(), bytes)
}

/// A kit channel of 1e-4 rad per count, 0 rad at mid-scale, plausible from
/// 100 counts to 100 below full scale.
pub fn channel() -> crane_core::commissioning::KitChannel {
    use crane_core::commissioning::{KitChannel, KIT_FULL_SCALE};
    KitChannel {
        min_counts: 100,
        max_counts: KIT_FULL_SCALE - 100,
        origin: -(f64::from(KIT_FULL_SCALE / 2) * 1e-4 * Q16).round() as i32,
        per_count: (1e-4 * 4_294_967_296.0_f64).round() as i32,
    }
}

/// The counts [`channel`] reads at `q` [rad].
pub fn counts_at(q: f64) -> u16 {
    use crane_core::commissioning::KIT_FULL_SCALE;
    (f64::from(KIT_FULL_SCALE / 2) + q / 1e-4).round() as u16
}
