//! The one error type of the crate and the input checks every entry point shares.

/// What can be wrong with a signal or a filter/spline request.
///
/// Indices are 0-based sample indices into the slice the caller passed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SignalError {
    #[error("sample {index} is not finite ({value})")]
    NotFinite { index: usize, value: f64 },
    #[error("too few samples: {what} needs at least {needed}, got {got}")]
    TooFewSamples {
        what: &'static str,
        needed: usize,
        got: usize,
    },
    #[error(
        "non-uniform sampling at sample {index}: step {step} s differs from the first step {expected} s"
    )]
    NonUniformSampling {
        index: usize,
        step: f64,
        expected: f64,
    },
    #[error("time is not strictly increasing at sample {index} ({previous} then {value})")]
    NotIncreasing {
        index: usize,
        previous: f64,
        value: f64,
    },
    #[error("cut-off {cutoff_hz} Hz is not below the Nyquist frequency {nyquist_hz} Hz")]
    CutoffAboveNyquist { cutoff_hz: f64, nyquist_hz: f64 },
    #[error("invalid {name}: {value} ({reason})")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("length mismatch: {what} has {got} values, expected {expected}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("time {t} is outside the data range [{start}, {end}]")]
    OutsideRange { t: f64, start: f64, end: f64 },
    #[error("the {what} system is singular (pivot {index})")]
    Singular { what: &'static str, index: usize },
    /// An error in one data column of a multi-column call; the caller maps the index to the
    /// column's name (coordinate, channel).
    #[error("column {column}: {source}")]
    InColumn {
        column: usize,
        source: Box<SignalError>,
    },
}

impl SignalError {
    /// Attach the data column this error belongs to.
    pub fn in_column(self, column: usize) -> Self {
        SignalError::InColumn {
            column,
            source: Box::new(self),
        }
    }
}

/// Shorthand used throughout the crate.
pub type Result<T> = std::result::Result<T, SignalError>;

/// The first non-finite sample, as an error.
pub fn check_finite(x: &[f64]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(SignalError::NotFinite {
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// Times must be finite and strictly increasing (spline knots, resampling sources).
pub fn check_increasing(t: &[f64]) -> Result<()> {
    check_finite(t)?;
    for i in 1..t.len() {
        if t[i] <= t[i - 1] {
            return Err(SignalError::NotIncreasing {
                index: i,
                previous: t[i - 1],
                value: t[i],
            });
        }
    }
    Ok(())
}

/// Relative tolerance on the sampling step for a time column to count as uniform: text files
/// store times with ~8 significant digits, so steps of a 250 Hz file scatter by ~1e-6 relative.
pub const UNIFORM_STEP_REL_TOL: f64 = 1e-5;

/// The sampling interval of a uniformly sampled time column (mean step), or the first sample
/// whose step departs from the first step by more than [`UNIFORM_STEP_REL_TOL`].
pub fn uniform_step(t: &[f64]) -> Result<f64> {
    if t.len() < 2 {
        return Err(SignalError::TooFewSamples {
            what: "a sampling interval",
            needed: 2,
            got: t.len(),
        });
    }
    check_increasing(t)?;
    let expected = t[1] - t[0];
    for i in 1..t.len() {
        let step = t[i] - t[i - 1];
        if (step - expected).abs() > UNIFORM_STEP_REL_TOL * expected {
            return Err(SignalError::NonUniformSampling {
                index: i,
                step,
                expected,
            });
        }
    }
    Ok((t[t.len() - 1] - t[0]) / (t.len() - 1) as f64)
}

pub(crate) fn check_len(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(SignalError::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}

pub(crate) fn check_count(what: &'static str, needed: usize, got: usize) -> Result<()> {
    if got >= needed {
        Ok(())
    } else {
        Err(SignalError::TooFewSamples { what, needed, got })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_name_the_offending_sample() {
        assert_eq!(uniform_step(&[0.0, 0.004, 0.008, 0.012]).unwrap(), 0.004);
        assert!(matches!(
            uniform_step(&[0.0, 0.004, 0.008, 0.013, 0.017]),
            Err(SignalError::NonUniformSampling { index: 3, .. })
        ));
        assert!(matches!(
            check_increasing(&[0.0, 1.0, 1.0]),
            Err(SignalError::NotIncreasing { index: 2, .. })
        ));
        assert!(matches!(
            check_finite(&[0.0, f64::INFINITY]),
            Err(SignalError::NotFinite { index: 1, .. })
        ));
    }
}
