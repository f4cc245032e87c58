//! The studies of the papers: the sprinter model generated from anthropometry
//! ([`anthropometry`]), the study-definition file ([`study`]), torque-driven data tracking with
//! contact calibration ([`tracking`], the 2018 abstract), its RMSE table ([`report`]), plots
//! ([`plot`]) and `report.html` ([`html_report`]), the built-in demo ([`demo`]), and atomic output ([`output`]).

pub mod anthropometry;
pub mod demo;
pub mod html_report;
pub mod moco_trajectory;
pub mod muscle_tracking;
pub mod outcomes;
pub mod output;
pub mod plot;
pub mod prediction;
pub mod report;
pub mod residuals;
pub mod study;
pub mod toml_file;
pub mod tracking;

pub use tracking::{run_tracking, QuietProgress, StudyProgress, TrackingError, TrackingOutcome};
