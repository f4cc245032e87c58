//! Pelvis residuals: the generalised forces that actuators on the ground-to-pelvis
//! coordinates add to what the ground does, and whether they are small enough for the motion
//! to be called the athlete's own.
//!
//! A tracking result is judged first by its residuals. The thresholds are those of Hicks et
//! al. 2015 (J Biomech Eng 137:020905): residual forces at most 5 % of the peak net external
//! force, residual moments at most 1 % of the centre-of-mass height times that force. The
//! 2022 paper has no pelvis actuators at all (its residuals are zero by construction).
//!
//! The peak is the largest |τ| over the samples; the RMS is √(∫τ² dt / T) by the trapezoidal
//! rule, so uneven samples (collocation points) weigh by the time they stand for.

use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;
use std::fmt::Write;

/// Hicks et al. 2015: residual forces ≤ this fraction of the peak net external force.
pub const HICKS_FORCE_FRACTION: f64 = 0.05;
/// Hicks et al. 2015: residual moments ≤ this fraction of COM height × peak external force.
pub const HICKS_MOMENT_FRACTION: f64 = 0.01;

/// What the Hicks et al. thresholds scale with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResidualScale {
    /// Largest |net external force| over the window (N): the measured GRF of all feet summed.
    pub peak_external_force_n: f64,
    /// Mean height of the whole-body centre of mass above the floor over the window (m).
    pub com_height_m: f64,
}

impl ResidualScale {
    /// The largest force a residual may have (N).
    pub fn force_threshold_n(&self) -> f64 {
        HICKS_FORCE_FRACTION * self.peak_external_force_n
    }

    /// The largest moment a residual may have (N·m).
    pub fn moment_threshold_nm(&self) -> f64 {
        HICKS_MOMENT_FRACTION * self.com_height_m * self.peak_external_force_n
    }
}

/// Peak and RMS of one pelvis coordinate's residual.
#[derive(Clone, Debug, PartialEq)]
pub struct CoordinateResidual {
    /// The coordinate's OpenSim name (`pelvis_ty`).
    pub coordinate: String,
    /// `true` for a moment (rotational coordinate, N·m), `false` for a force (N).
    pub rotational: bool,
    pub peak: f64,
    pub rms: f64,
}

/// The residuals of a solution and their verdict. In `summary.json` as the `residuals`
/// object: `<coordinate>_peak` and `<coordinate>_rms` (N or N·m) for each pelvis coordinate,
/// then the fractions, the thresholds and the verdict.
#[derive(Clone, Debug, PartialEq)]
pub struct Residuals {
    pub coordinates: Vec<CoordinateResidual>,
    pub scale: ResidualScale,
    /// Largest residual force / peak external force.
    pub force_peak_fraction_of_peak_grf: f64,
    /// Largest residual moment / (COM height × peak external force).
    pub moment_peak_fraction_of_com_height_peak_grf: f64,
}

impl Residuals {
    /// Residuals from sampled generalised forces: `tau[k][i]` at `time[k]` for each
    /// coordinate `i` in `pelvis` (its index into the rows, its name and whether it rotates).
    pub fn new(
        pelvis: &[(usize, &str, bool)],
        time: &[f64],
        tau: &[Vec<f64>],
        scale: ResidualScale,
    ) -> Residuals {
        let coordinates: Vec<CoordinateResidual> = pelvis
            .iter()
            .map(|&(i, name, rotational)| {
                let values: Vec<f64> = tau.iter().map(|row| row[i]).collect();
                CoordinateResidual {
                    coordinate: name.to_string(),
                    rotational,
                    peak: values.iter().fold(0.0, |m: f64, v| m.max(v.abs())),
                    rms: rms(time, &values),
                }
            })
            .collect();
        let largest = |rotational: bool| {
            coordinates
                .iter()
                .filter(|c| c.rotational == rotational)
                .fold(0.0, |m: f64, c| m.max(c.peak))
        };
        let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::INFINITY };
        Residuals {
            force_peak_fraction_of_peak_grf: ratio(largest(false), scale.peak_external_force_n),
            moment_peak_fraction_of_com_height_peak_grf: ratio(
                largest(true),
                scale.com_height_m * scale.peak_external_force_n,
            ),
            coordinates,
            scale,
        }
    }

    pub fn force_threshold_n(&self) -> f64 {
        self.scale.force_threshold_n()
    }

    pub fn moment_threshold_nm(&self) -> f64 {
        self.scale.moment_threshold_nm()
    }

    /// Whether every residual is within the Hicks et al. thresholds.
    pub fn within_thresholds(&self) -> bool {
        self.force_peak_fraction_of_peak_grf <= HICKS_FORCE_FRACTION
            && self.moment_peak_fraction_of_com_height_peak_grf <= HICKS_MOMENT_FRACTION
    }

    /// The printed table: a row per pelvis coordinate and the verdict.
    pub fn format(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Pelvis residuals (Hicks et al. 2015: forces <= {:.1} N, moments <= {:.1} N·m)",
            self.force_threshold_n(),
            self.moment_threshold_nm()
        );
        let _ = writeln!(s, "{:<28}{:>10}{:>10}  unit", "Coordinate", "peak", "RMS");
        for c in &self.coordinates {
            let (unit, limit) = if c.rotational {
                ("N·m", self.moment_threshold_nm())
            } else {
                ("N", self.force_threshold_n())
            };
            let _ = writeln!(
                s,
                "{:<28}{:>10.1}{:>10.1}  {unit:<4}{}",
                c.coordinate,
                c.peak,
                c.rms,
                if c.peak > limit { " exceeds" } else { "" }
            );
        }
        let _ = writeln!(
            s,
            "Verdict: {} (largest force {:.1} % of the peak external force {:.0} N; largest moment {:.2} % of COM height {:.2} m × that force)",
            if self.within_thresholds() {
                "within the thresholds: the ground moves the athlete"
            } else {
                "exceeds the thresholds: the pelvis actuators carry part of the motion"
            },
            100.0 * self.force_peak_fraction_of_peak_grf,
            self.scale.peak_external_force_n,
            100.0 * self.moment_peak_fraction_of_com_height_peak_grf,
            self.scale.com_height_m
        );
        s
    }
}

impl Serialize for Residuals {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut m = serializer.serialize_map(None)?;
        for c in &self.coordinates {
            m.serialize_entry(&format!("{}_peak", c.coordinate), &c.peak)?;
            m.serialize_entry(&format!("{}_rms", c.coordinate), &c.rms)?;
        }
        m.serialize_entry(
            "force_peak_fraction_of_peak_grf",
            &self.force_peak_fraction_of_peak_grf,
        )?;
        m.serialize_entry(
            "moment_peak_fraction_of_com_height_peak_grf",
            &self.moment_peak_fraction_of_com_height_peak_grf,
        )?;
        m.serialize_entry("peak_external_force_n", &self.scale.peak_external_force_n)?;
        m.serialize_entry("com_height_m", &self.scale.com_height_m)?;
        m.serialize_entry("force_threshold_n", &self.force_threshold_n())?;
        m.serialize_entry("moment_threshold_nm", &self.moment_threshold_nm())?;
        m.serialize_entry("within_hicks_thresholds", &self.within_thresholds())?;
        m.end()
    }
}

/// √(∫v² dt / T) by the trapezoidal rule; |v| for a single sample.
pub(crate) fn rms(time: &[f64], v: &[f64]) -> f64 {
    if v.len() < 2 {
        return v.first().map_or(0.0, |x| x.abs());
    }
    let mut integral = 0.0;
    for k in 1..v.len() {
        integral += 0.5 * (v[k - 1].powi(2) + v[k].powi(2)) * (time[k] - time[k - 1]);
    }
    let span = time[v.len() - 1] - time[0];
    if span > 0.0 {
        (integral / span).sqrt()
    } else {
        v.iter().fold(0.0, |m: f64, x| m.max(x.abs()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand computation: τ_ty = 30 N constant, τ_tilt = 0 → 6 → 0 N·m on t = 0, 0.1, 0.2
    /// (∫τ² = 2 · ½(0 + 36) · 0.1 = 3.6 over 0.2 s: RMS √18), peak GRF 1000 N, COM 1 m:
    /// thresholds 50 N and 10 N·m; fractions 0.03 and 0.006.
    #[test]
    fn peaks_rms_fractions_and_verdict_match_a_hand_computation() {
        let time = [0.0, 0.1, 0.2];
        let tau = vec![
            vec![30.0, 0.0, 99.0],
            vec![-30.0, 6.0, 99.0],
            vec![30.0, 0.0, 99.0],
        ];
        let pelvis = [(0, "pelvis_ty", false), (1, "pelvis_tilt", true)];
        let scale = ResidualScale {
            peak_external_force_n: 1000.0,
            com_height_m: 1.0,
        };
        let r = Residuals::new(&pelvis, &time, &tau, scale);
        assert_eq!(r.coordinates[0].peak, 30.0);
        assert!((r.coordinates[0].rms - 30.0).abs() < 1e-12);
        assert_eq!(r.coordinates[1].peak, 6.0);
        assert!((r.coordinates[1].rms - 18f64.sqrt()).abs() < 1e-12);
        assert!((r.force_peak_fraction_of_peak_grf - 0.03).abs() < 1e-15);
        assert!((r.moment_peak_fraction_of_com_height_peak_grf - 0.006).abs() < 1e-15);
        assert!(r.within_thresholds());
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["pelvis_ty_peak"], 30.0);
        assert_eq!(json["force_threshold_n"], 50.0);
        assert_eq!(json["within_hicks_thresholds"], true);
        // 11 N·m is over 1 % of 1 m × 1000 N; the table says which row.
        let tau: Vec<Vec<f64>> = tau
            .iter()
            .map(|r| vec![r[0], 11.0 * r[1] / 6.0, r[2]])
            .collect();
        let r = Residuals::new(&pelvis, &time, &tau, scale);
        assert!(!r.within_thresholds());
        let text = r.format();
        assert!(text
            .lines()
            .any(|l| l.starts_with("pelvis_tilt") && l.ends_with("exceeds")));
        assert!(!text
            .lines()
            .any(|l| l.starts_with("pelvis_ty") && l.ends_with("exceeds")));
    }
}
