//! What a host that builds tables must compute exactly as the controller
//! does, bit for bit, gathered in one place: the table builder
//! (`crane-sim`'s `build` folder) fits and encodes its tables with these,
//! and a table it made from a recording is only right if its arithmetic is
//! the controller's.
//!
//! - [`DpFilter`]: the ΔP filter (the rest average, then the two moving
//!   stages). The builder runs it over a tracking session's pressures to
//!   make the nominal filtered ΔP rows the pressure map subtracts, so
//!   those rows are what the controller's filter would read on that run.
//! - [`window_count`]: how many pressure-map windows a table of that many
//!   samples holds (the rest window plus ⌈(S − 1)/L⌉), the count the
//!   parser checks.
//! - [`MAX_DOMAIN_PA`]: the largest ΔP deviation a window's band may span
//!   (2²⁶ Pa), which every fitted band and oil offset is held to.
//! - [`PRIOR_BITS`], [`LOAD_BIAS_BITS`], [`LOAD_UNIT_KG`]: the fixed-point
//!   scales of the map's prior weights, its load bias and its load input
//!   δm (FORMAT.md, "Estimator kind 2").
//! - [`REST_GAIN_BITS`]: the scale of the rest estimate's gains of the tip
//!   mass (FORMAT.md, "Load points").

pub use crate::estimator::{DpFilter, LOAD_BIAS_BITS, LOAD_UNIT_KG, PRIOR_BITS};
pub use crate::load::REST_GAIN_BITS;
pub use crate::table::{window_count, MAX_DOMAIN_PA};
