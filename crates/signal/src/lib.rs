//! Signal processing for motion data, matched to the tools our users compare against:
//!
//! - [`Butterworth`] design exactly like MATLAB/scipy `butter` (as `(b, a)` or second-order
//!   sections), [`filtfilt`]/[`filtfilt_sos`] zero-lag filtering with `filtfilt`'s padding and
//!   initial conditions, and the meaning of the papers' "4th-order 20 Hz, forward and backward";
//! - OpenSim's `lowpassIIR`, padding and the inverse-dynamics tool's coordinate pipeline
//!   ([`opensim`]);
//! - Woltring's GCVSPL smoothing/interpolating splines as OpenSim's `GCVSpline` ([`GcvSpline`]);
//! - B-splines: interpolation, least squares with a chosen knot count and smoothing, analytic
//!   derivatives on any grid ([`BSpline`]);
//! - resampling onto any grid ([`resample_linear`], [`resample_spline`]).
//!
//! Plain functions on `&[f64]` and small structs; every failure is a [`SignalError`] naming the
//! offending sample index or parameter. No printing, no allocation-free claims: these run once
//! per trial, not per collocation node.

pub mod bspline;
pub mod butterworth;
pub mod error;
pub mod filtfilt;
pub mod gcv;
pub mod opensim;
pub mod resample;

pub use bspline::{uniform_knots, BSpline};
pub use butterworth::{sos_magnitude, Band, Butterworth, Sos};
pub use error::{check_finite, check_increasing, uniform_step, Result, SignalError};
pub use filtfilt::{
    filtfilt, filtfilt_sos, lfilter, lfilter_zi, odd_extension, sosfilt, sosfilt_zi, zero_lag,
    Padding,
};
pub use gcv::{GcvCriterion, GcvSpline, GcvStats};
pub use opensim::{id_tool_kinematics, lowpass_iir, pad_and_lowpass, IdToolKinematics};
pub use resample::{resample_linear, resample_spline, uniform_grid};
