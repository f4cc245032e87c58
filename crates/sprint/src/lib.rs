//! The studies of the papers: the sprinter model generated from anthropometry
//! ([`anthropometry`]), the study-definition file ([`study`]), and atomic output ([`output`]).

pub mod anthropometry;
pub mod output;
pub mod study;
