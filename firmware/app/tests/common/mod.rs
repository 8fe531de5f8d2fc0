//! Fakes the application's host tests share: a pressure ADC and an
//! operator panel whose readings the test sets through shared cells.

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

/// A panel whose reading the test sets directly.
#[derive(Clone, Default)]
pub struct Panel(pub Rc<Cell<PanelReading>>);

impl OperatorPanel for Panel {
    fn read(&mut self) -> PanelReading {
        self.0.get()
    }
}
