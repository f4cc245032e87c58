//! The tracked data beyond kinematics and GRF: the experimental net joint moments by inverse
//! dynamics of the filtered kinematics with the filtered force-plate loads (2022 paper: "net
//! joint moments from inverse dynamics of the filtered data"), and the Hill-equilibrium guess
//! of the tendon forces.

use crate::study::Foot;
use crate::tracking::{Experiment, TrackingError};
use model::multibody::{rnea, Data, ExternalWrench};
use model::muscle::{hill_equilibrium_residual, DeGrooteMuscle};
use spatial::Vec3;
use std::path::Path;

/// One plate's filtered force, centre of pressure and free torque (ground frame) at times.
struct PlateLoads {
    body: model::BodyId,
    /// [time][0..9]: force x y z, point x y z, torque x y z.
    rows: Vec<[f64; 9]>,
}

/// τ_ID at every target time of `exp` (row per time, column per coordinate): M(q̈) + c − g −
/// Σ Jᵀ f_plate, the plates of each foot applied to its calcaneus at their centre of pressure
/// while the plate's vertical force exceeds `threshold_n` (below it the centre of pressure is
/// undefined). `filter`: Butterworth order per pass and cut-off (Hz), applied forward and
/// backward to every plate column at the plates' rate.
pub fn inverse_dynamics_moments(
    exp: &Experiment,
    grf_path: &Path,
    plates: &[(Foot, Vec<String>)],
    filter: Option<(usize, f64)>,
    threshold_n: f64,
) -> Result<Vec<Vec<f64>>, TrackingError> {
    let model = &exp.model;
    let grf = osim::table::read_table(grf_path).map_err(|e| TrackingError::Input {
        file: grf_path.to_path_buf(),
        message: e.to_string(),
    })?;
    let bad = |message: String| TrackingError::Input {
        file: grf_path.to_path_buf(),
        message,
    };
    let filter = match filter {
        Some((order, cutoff_hz)) => {
            let step = signal::uniform_step(&grf.time)
                .map_err(|e| bad(format!("time column is not uniformly sampled: {e}")))?;
            Some(signal::Butterworth::lowpass(order, cutoff_hz, 1.0 / step))
        }
        None => None,
    };
    let mut loads = Vec::new();
    for (foot, prefixes) in plates {
        let body_name = format!("calcn{}", foot.suffix());
        let body = model
            .body_id(&body_name)
            .ok_or_else(|| TrackingError::Model {
                path: exp.model_path.clone(),
                message: format!("has no body `{body_name}` to apply the plates' loads to"),
            })?;
        for prefix in prefixes {
            let mut columns = Vec::with_capacity(9);
            for kind in ["ground_force_v", "ground_force_p", "ground_torque_"] {
                for axis in ["x", "y", "z"] {
                    let label = format!("{prefix}{kind}{axis}");
                    let c = grf
                        .column_index(&label)
                        .ok_or_else(|| bad(format!("has no column `{label}`")))?;
                    let raw = grf.column_at(c);
                    columns.push(match &filter {
                        Some(f) => signal::zero_lag(f, &raw)
                            .map_err(|e| bad(format!("filtering `{label}`: {e}")))?,
                        None => raw,
                    });
                }
            }
            let rows = exp
                .target_times
                .iter()
                .map(|&t| {
                    let mut r = [0.0; 9];
                    for (k, col) in columns.iter().enumerate() {
                        r[k] = crate::tracking::experiment::interpolate(&grf.time, col, t);
                    }
                    r
                })
                .collect();
            loads.push(PlateLoads { body, rows });
        }
    }
    let nq = exp.nq();
    let mut data = Data::<f64>::new(model);
    let mut out = Vec::with_capacity(exp.target_times.len());
    for (k, row) in exp.targets.iter().enumerate() {
        let ext: Vec<ExternalWrench<f64>> = loads
            .iter()
            .filter(|p| p.rows[k][1] > threshold_n)
            .map(|p| {
                let r = &p.rows[k];
                ExternalWrench {
                    body: p.body,
                    force_in_world: Vec3::new(r[0], r[1], r[2]),
                    point_in_world: Vec3::new(r[3], r[4], r[5]),
                    torque_in_world: Vec3::new(r[6], r[7], r[8]),
                }
            })
            .collect();
        let tau = rnea(
            model,
            &mut data,
            &row[..nq],
            &row[nq..2 * nq],
            &row[2 * nq..3 * nq],
            &ext,
        );
        out.push(tau.to_vec());
    }
    Ok(out)
}

/// The normalised tendon force in [0, 5] at which the Hill equilibrium (eq. 1.6) holds for
/// activation `a`, length `lmt`, speed `vmt` and F̃̇T = 0 (bisection; the residual increases with
/// F̃T). A consistent guess keeps IPOPT's first iterations on the muscles' feasible manifold.
pub fn equilibrium_tendon_force(muscle: &DeGrooteMuscle, a: f64, lmt: f64, vmt: f64) -> f64 {
    let r = |f: f64| hill_equilibrium_residual(muscle, a, lmt, vmt, f, 0.0);
    let (mut lo, mut hi) = (0.0, 5.0);
    let (r_lo, r_hi) = (r(lo), r(hi));
    if r_lo.is_nan() || r_lo >= 0.0 {
        return lo;
    }
    if r_hi.is_nan() || r_hi <= 0.0 {
        return hi;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if r(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}
