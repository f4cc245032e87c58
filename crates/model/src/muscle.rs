//! De Groote et al. (2016) muscle–tendon contraction dynamics and first-order activation
//! dynamics, as used by the 2022 paper (Table 1, eqs. 1.6–1.8).
//!
//! The state is the normalised tendon force `F̃T` (tendon force over maximal isometric force);
//! its time derivative `dF̃T/dt` is a control (implicit formulation 3 of De Groote et al. 2016).
//! Every curve and the Hill equilibrium residual are generic over [`Scalar`], so one code gives
//! values (`f64`) and exact derivatives ([`spatial::Dual`]).
//!
//! Two sets of curve constants are selectable ([`CurveConstants`]): the authors' (De Groote
//! et al. 2016, as stored in `degroote2016_curve_parameters.json`; the default) and OpenSim
//! 4.x's `DeGrooteFregly2016Muscle`, whose constants were adjusted so that the curves pass through
//! (1, 1), (−1, 0), (0, 1) and whose tendon is parameterised by the strain at unit force.

use serde::{Deserialize, Serialize};
use spatial::Scalar;
use std::io::Write;
use std::path::Path;
use std::str::FromStr;

/// Errors of muscle set-up and of curve tabulation.
#[derive(Debug, thiserror::Error)]
pub enum MuscleError {
    #[error("muscle `{muscle}`: {property} must be {requirement}, got {value}")]
    BadParameter {
        muscle: String,
        property: &'static str,
        requirement: &'static str,
        value: f64,
    },
    #[error("muscle settings: {field} must be {requirement}, got {value}")]
    BadSetting {
        field: &'static str,
        requirement: &'static str,
        value: f64,
    },
    #[error("failed to read `{path}`: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("`{path}`: {message}")]
    BadCurveFile { path: String, message: String },
    #[error("unknown curve `{0}` (expected active-force-length, passive-force-length, force-velocity or tendon-force-length)")]
    UnknownCurve(String),
    #[error("unknown curve constants `{0}` (expected degroote2016 or opensim)")]
    UnknownConstants(String),
    #[error("curve range: {0}")]
    BadRange(String),
}

/// Which published constants the curves use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CurveConstants {
    /// De Groote et al. (2016) as used by the authors of the 2022 paper (their
    /// `Faparam`/`Fpparam`/`Fvparam`; tendon c1 = 0.2, c2 = 0.995, c3 = 0.25, shifted so that
    /// f(1) = 0).
    #[default]
    #[serde(rename = "degroote2016")]
    DeGroote2016,
    /// OpenSim 4.x `DeGrooteFregly2016Muscle` (b11 = 0.81507, d1/d4 re-solved, tendon c2 = 1,
    /// c3 = 0.2, kT from the strain at unit normalised force).
    #[serde(rename = "opensim")]
    OpenSim,
}

impl FromStr for CurveConstants {
    type Err = MuscleError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "degroote2016" => Ok(Self::DeGroote2016),
            "opensim" => Ok(Self::OpenSim),
            other => Err(MuscleError::UnknownConstants(other.to_string())),
        }
    }
}

/// OpenSim's default tendon strain at one normalised force (`tendon_strain_at_one_norm_force`).
pub const OPENSIM_DEFAULT_TENDON_STRAIN: f64 = 0.049;
/// De Groote et al. (2016) tendon stiffness kT.
pub const DEGROOTE_TENDON_STIFFNESS: f64 = 35.0;

/// The constants of the four normalised curves (De Groote et al. 2016, supplementary eqs.).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveSet {
    /// Active force–length: three Gaussian-like terms `b1 exp(−½ (l̃ − b2)² / (b3 + b4 l̃)²)`,
    /// rows `[b1, b2, b3, b4]`.
    pub active: [[f64; 4]; 3],
    /// Passive force–length `(exp(kPE (l̃ − 1)/e0) − offset) / denominator`: kPE.
    pub passive_kpe: f64,
    /// Passive strain at unit force e0.
    pub passive_e0: f64,
    pub passive_offset: f64,
    pub passive_denominator: f64,
    /// Force–velocity `d1 ln(d2 ṽ + d3 + √((d2 ṽ + d3)² + 1)) + d4`: `[d1, d2, d3, d4]`.
    pub force_velocity: [f64; 4],
    /// Tendon `c1 exp(kT (l̃T − c2)) − c3 + shift`: `[c1, c2, c3]`.
    pub tendon: [f64; 3],
}

/// The third Gaussian of the active curve, fixed in both sets (De Groote et al. 2016).
const ACTIVE_THIRD_GAUSSIAN: [f64; 4] = [0.1, 1.0, 0.353_553_390_593_273_8, 0.0];
/// Passive curve shape factor and strain, common to both sets.
const PASSIVE_KPE: f64 = 4.0;
const PASSIVE_E0: f64 = 0.6;
/// Lower end of the passive curve's zero (normalised fibre length 0.2).
const PASSIVE_MIN_NORM_FIBER_LENGTH: f64 = 0.2;

impl CurveSet {
    /// The authors' constants (`degroote2016_curve_parameters.json`).
    pub fn degroote2016() -> Self {
        Self::from_arrays(
            [
                0.814_483_478_343_008_4,
                1.055_033_428_970_574_5,
                0.162_384_573_599_573_73,
                0.063_303_448_465_464_64,
                0.433_004_984_392_647_34,
                0.716_775_413_397_760_3,
                -0.029_947_116_970_695_593,
                0.200_356_847_296_187_83,
            ],
            [-0.995_172_050_006_168_6, 53.598_150_033_144_236],
            [
                -0.318_323_436_899_127_45,
                -8.149_156_043_475_25,
                -0.374_121_508_647_863_1,
                0.885_644_059_915_003_8,
            ],
        )
    }

    /// Build the authors' set from their stored arrays: `Faparam` (b11, b21, b31, b41, b12, b22,
    /// b32, b42), `Fpparam` (so that f = (exp(kPE(l̃−1)/e0) − 1 − Fp1)/Fp2) and `Fvparam` (d1..d4).
    pub fn from_arrays(fa: [f64; 8], fp: [f64; 2], fv: [f64; 4]) -> Self {
        Self {
            active: [
                [fa[0], fa[1], fa[2], fa[3]],
                [fa[4], fa[5], fa[6], fa[7]],
                ACTIVE_THIRD_GAUSSIAN,
            ],
            passive_kpe: PASSIVE_KPE,
            passive_e0: PASSIVE_E0,
            passive_offset: 1.0 + fp[0],
            passive_denominator: fp[1],
            force_velocity: fv,
            tendon: [0.2, 0.995, 0.25],
        }
    }

    /// OpenSim 4.x `DeGrooteFregly2016Muscle` constants.
    pub fn opensim() -> Self {
        let offset = (PASSIVE_KPE * (PASSIVE_MIN_NORM_FIBER_LENGTH - 1.0) / PASSIVE_E0).exp();
        Self {
            active: [
                [
                    0.815_067_113_424_354_2,
                    1.055_033_428_970_575,
                    0.162_384_573_599_574,
                    0.063_303_448_465_465,
                ],
                [
                    0.433_004_984_392_647,
                    0.716_775_413_397_76,
                    -0.029_947_116_970_696,
                    0.200_356_847_296_188,
                ],
                ACTIVE_THIRD_GAUSSIAN,
            ],
            passive_kpe: PASSIVE_KPE,
            passive_e0: PASSIVE_E0,
            passive_offset: offset,
            passive_denominator: PASSIVE_KPE.exp() - offset,
            force_velocity: [
                -0.321_134_612_798_980_8,
                -8.149,
                -0.374,
                0.882_532_773_324_991_2,
            ],
            tendon: [0.2, 1.0, 0.2],
        }
    }

    pub fn new(constants: CurveConstants) -> Self {
        match constants {
            CurveConstants::DeGroote2016 => Self::degroote2016(),
            CurveConstants::OpenSim => Self::opensim(),
        }
    }

    /// Read the authors' constants from `degroote2016_curve_parameters.json`
    /// (`Faparam`, `Fpparam`, `Fvparam`). Errors name the file and, for malformed JSON or a
    /// missing key, serde_json's line and column (JSON has no NaN or infinity, and a number
    /// that overflows is rejected there as out of range); for a wrong length or a zero
    /// passive denominator, the key.
    pub fn from_degroote_json(path: &Path) -> Result<Self, MuscleError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| MuscleError::Io {
            path: p.clone(),
            source,
        })?;
        #[derive(Deserialize)]
        #[allow(non_snake_case)]
        struct File {
            Faparam: Vec<f64>,
            Fpparam: Vec<f64>,
            Fvparam: Vec<f64>,
        }
        let f: File = serde_json::from_str(&text).map_err(|e| MuscleError::BadCurveFile {
            path: p.clone(),
            message: e.to_string(),
        })?;
        let bad = |name: &str, want: usize, got: usize| MuscleError::BadCurveFile {
            path: p.clone(),
            message: format!("`{name}` must have {want} values, has {got}"),
        };
        let fa: [f64; 8] = f
            .Faparam
            .as_slice()
            .try_into()
            .map_err(|_| bad("Faparam", 8, f.Faparam.len()))?;
        let fp: [f64; 2] = f
            .Fpparam
            .as_slice()
            .try_into()
            .map_err(|_| bad("Fpparam", 2, f.Fpparam.len()))?;
        let fv: [f64; 4] = f
            .Fvparam
            .as_slice()
            .try_into()
            .map_err(|_| bad("Fvparam", 4, f.Fvparam.len()))?;
        if fp[1] == 0.0 {
            return Err(MuscleError::BadCurveFile {
                path: p,
                message: "`Fpparam[1]`, the passive curve's denominator, is zero".into(),
            });
        }
        Ok(Self::from_arrays(fa, fp, fv))
    }
}

/// kT of OpenSim's tendon curve for a strain at unit normalised force:
/// `ln((1 + c3)/c1) / (1 + strain − c2)` (0.049 → 36.57).
pub fn opensim_tendon_stiffness_from_strain(strain: f64) -> f64 {
    let [c1, c2, c3] = CurveSet::opensim().tendon;
    ((1.0 + c3) / c1).ln() / (1.0 + strain - c2)
}

/// The default kT of a constant set: 35 (De Groote 2016) or the OpenSim strain 0.049 → 36.57.
pub fn default_tendon_stiffness(constants: CurveConstants) -> f64 {
    match constants {
        CurveConstants::DeGroote2016 => DEGROOTE_TENDON_STIFFNESS,
        CurveConstants::OpenSim => {
            opensim_tendon_stiffness_from_strain(OPENSIM_DEFAULT_TENDON_STRAIN)
        }
    }
}

/// The normalised curves with a chosen tendon stiffness kT.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MuscleCurves {
    pub set: CurveSet,
    /// Tendon stiffness kT (dimensionless, De Groote et al. 2016).
    pub tendon_stiffness: f64,
    /// Vertical shift of the tendon curve so that f(1) = 0 (Falisse et al.'s `getShift`; zero for
    /// the OpenSim set, whose c2 = 1 and c1 = c3 already give f(1) = 0).
    pub tendon_shift: f64,
}

impl MuscleCurves {
    pub fn new(
        constants: CurveConstants,
        tendon_stiffness: Option<f64>,
    ) -> Result<Self, MuscleError> {
        let kt = tendon_stiffness.unwrap_or_else(|| default_tendon_stiffness(constants));
        if !(kt.is_finite() && kt > 0.0) {
            return Err(MuscleError::BadSetting {
                field: "tendon_stiffness",
                requirement: "finite and positive",
                value: kt,
            });
        }
        Ok(Self::with_set(CurveSet::new(constants), kt))
    }

    pub fn with_set(set: CurveSet, tendon_stiffness: f64) -> Self {
        let [c1, c2, c3] = set.tendon;
        Self {
            set,
            tendon_stiffness,
            tendon_shift: c3 - c1 * (tendon_stiffness * (1.0 - c2)).exp(),
        }
    }

    /// Active force–length multiplier f_L(l̃M): sum of three Gaussian-like terms.
    #[inline]
    pub fn active_force_length<T: Scalar>(&self, norm_fiber_length: T) -> T {
        let mut f = T::zero();
        for [b1, b2, b3, b4] in self.set.active {
            let num = norm_fiber_length - b2;
            let den = norm_fiber_length * b4 + b3;
            f += ((num * num) / (den * den) * -0.5).exp() * b1;
        }
        f
    }

    /// Passive force–length multiplier f_PE(l̃M), zero at l̃M = 0.2.
    #[inline]
    pub fn passive_force_length<T: Scalar>(&self, norm_fiber_length: T) -> T {
        let s = &self.set;
        (((norm_fiber_length - 1.0) * (s.passive_kpe / s.passive_e0)).exp() - s.passive_offset)
            / s.passive_denominator
    }

    /// Force–velocity multiplier f_V(ṽM), ṽM = fibre velocity / (v_max l_M^o), lengthening > 0.
    #[inline]
    pub fn force_velocity<T: Scalar>(&self, norm_fiber_velocity: T) -> T {
        let [d1, d2, d3, d4] = self.set.force_velocity;
        let u = norm_fiber_velocity * d2 + d3;
        (u + (u * u + 1.0).sqrt()).ln() * d1 + d4
    }

    /// Inverse of [`Self::force_velocity`]: ṽM = (sinh((f − d4)/d1) − d3)/d2.
    #[inline]
    pub fn force_velocity_inverse<T: Scalar>(&self, force_velocity_multiplier: T) -> T {
        let [d1, d2, d3, d4] = self.set.force_velocity;
        let z = (force_velocity_multiplier - d4) / d1;
        let ez = z.exp();
        let sinh = (ez - T::one() / ez) * 0.5;
        (sinh - d3) / d2
    }

    /// Normalised tendon force f_T(l̃T) = c1 exp(kT (l̃T − c2)) − c3 + shift, l̃T = l_T / l_T^s.
    #[inline]
    pub fn tendon_force_length<T: Scalar>(&self, norm_tendon_length: T) -> T {
        let [c1, c2, c3] = self.set.tendon;
        ((norm_tendon_length - c2) * self.tendon_stiffness).exp() * c1 - c3 + self.tendon_shift
    }

    /// Inverse tendon curve l̃T(F̃T) = ln((F̃T + c3 − shift)/c1)/kT + c2.
    #[inline]
    pub fn tendon_length_from_force<T: Scalar>(&self, norm_tendon_force: T) -> T {
        let [c1, c2, c3] = self.set.tendon;
        ((norm_tendon_force + (c3 - self.tendon_shift)) / c1).ln() / self.tendon_stiffness + c2
    }

    /// Slope d f_T / d l̃T at `norm_tendon_length` (used to turn dF̃T/dt into tendon velocity).
    #[inline]
    pub fn tendon_force_length_slope<T: Scalar>(&self, norm_tendon_length: T) -> T {
        let [c1, c2, _] = self.set.tendon;
        ((norm_tendon_length - c2) * self.tendon_stiffness).exp() * (c1 * self.tendon_stiffness)
    }
}

/// Settings shared by all muscles of a study (defaults as in OpenSim; see
/// [`DeGrooteSettings::haralabidis2022`] for the paper's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DeGrooteSettings {
    pub constants: CurveConstants,
    /// kT; `None` takes the constant set's default (35, or 36.57 for OpenSim's strain 0.049).
    pub tendon_stiffness: Option<f64>,
    /// Maximal contraction velocity in optimal fibre lengths per second (default 10; the
    /// authors used 12).
    pub max_contraction_velocity: f64,
    /// Multiplier on every maximal isometric force (the authors used 2).
    pub max_isometric_force_scale: f64,
    /// Linear fibre damping added to the normalised fibre force, `d · ṽM` (the authors' code
    /// uses 0.01; OpenSim's `fiber_damping` default is 0).
    pub fiber_damping: f64,
    /// τa of eq. 1.8 (s).
    pub activation_time_constant: f64,
    /// τd of eq. 1.7 (s).
    pub deactivation_time_constant: f64,
}

impl Default for DeGrooteSettings {
    fn default() -> Self {
        Self {
            constants: CurveConstants::DeGroote2016,
            tendon_stiffness: None,
            max_contraction_velocity: 10.0,
            max_isometric_force_scale: 1.0,
            fiber_damping: 0.0,
            activation_time_constant: 0.015,
            deactivation_time_constant: 0.060,
        }
    }
}

impl DeGrooteSettings {
    /// The 2022 paper's choices: De Groote 2016 constants, kT = 35, v_max = 12 l_M^o/s,
    /// F_max × 2, fibre damping 0.01 (from the authors' `ForceEquilibrium_FtildeState_all_tendon`),
    /// τa = 15 ms, τd = 60 ms.
    pub fn haralabidis2022() -> Self {
        Self {
            constants: CurveConstants::DeGroote2016,
            tendon_stiffness: Some(DEGROOTE_TENDON_STIFFNESS),
            max_contraction_velocity: 12.0,
            max_isometric_force_scale: 2.0,
            fiber_damping: 0.01,
            ..Self::default()
        }
    }

    pub fn validate(&self) -> Result<(), MuscleError> {
        let positive = [
            ("max_contraction_velocity", self.max_contraction_velocity),
            ("max_isometric_force_scale", self.max_isometric_force_scale),
            ("activation_time_constant", self.activation_time_constant),
            (
                "deactivation_time_constant",
                self.deactivation_time_constant,
            ),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(MuscleError::BadSetting {
                    field,
                    requirement: "finite and positive",
                    value,
                });
            }
        }
        if !(self.fiber_damping.is_finite() && self.fiber_damping >= 0.0) {
            return Err(MuscleError::BadSetting {
                field: "fiber_damping",
                requirement: "finite and non-negative",
                value: self.fiber_damping,
            });
        }
        MuscleCurves::new(self.constants, self.tendon_stiffness).map(|_| ())
    }
}

/// A muscle's own parameters as the `.osim` file gives them (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MuscleParameters {
    /// OpenSim name, verbatim (`glut_med1_r`).
    pub name: String,
    /// F_M^o (N), before the settings' scale factor.
    pub max_isometric_force: f64,
    /// l_M^o (m).
    pub optimal_fiber_length: f64,
    /// l_T^s (m).
    pub tendon_slack_length: f64,
    /// α_o (rad).
    pub pennation_angle_at_optimal: f64,
}

impl MuscleParameters {
    /// The parameters the `.osim` reader stored for any OpenSim muscle type.
    pub fn from_spec(spec: &crate::multibody::MuscleSpec) -> Self {
        Self {
            name: spec.name.clone(),
            max_isometric_force: spec.max_isometric_force,
            optimal_fiber_length: spec.optimal_fiber_length,
            tendon_slack_length: spec.tendon_slack_length,
            pennation_angle_at_optimal: spec.pennation_angle_at_optimal,
        }
    }
}

/// De Groote muscles for every muscle of the model's `ForceSet`, in file order (the order of
/// [`crate::path::MusclePaths`] built without a selection; match by name otherwise).
pub fn degroote_muscles(
    model: &crate::multibody::Model,
    settings: &DeGrooteSettings,
) -> Result<Vec<DeGrooteMuscle>, MuscleError> {
    model
        .forces
        .iter()
        .filter_map(|f| match f {
            crate::multibody::ForceElement::Muscle(m) => Some(m),
            _ => None,
        })
        .map(|m| DeGrooteMuscle::new(&MuscleParameters::from_spec(m), settings))
        .collect()
}

/// A De Groote muscle ready for evaluation: parameters, curves, and derived constants.
#[derive(Clone, Debug, PartialEq)]
pub struct DeGrooteMuscle {
    pub name: String,
    pub curves: MuscleCurves,
    /// Scaled maximal isometric force (N).
    pub max_isometric_force: f64,
    pub optimal_fiber_length: f64,
    pub tendon_slack_length: f64,
    pub pennation_angle_at_optimal: f64,
    /// Constant fibre-projected thickness w = l_M^o sin α_o (m).
    pub fiber_width: f64,
    /// v_max l_M^o (m/s).
    pub max_fiber_velocity: f64,
    pub fiber_damping: f64,
}

impl DeGrooteMuscle {
    pub fn new(
        params: &MuscleParameters,
        settings: &DeGrooteSettings,
    ) -> Result<Self, MuscleError> {
        settings.validate()?;
        let bad = |property, requirement, value| MuscleError::BadParameter {
            muscle: params.name.clone(),
            property,
            requirement,
            value,
        };
        for (property, value) in [
            ("max_isometric_force", params.max_isometric_force),
            ("optimal_fiber_length", params.optimal_fiber_length),
            ("tendon_slack_length", params.tendon_slack_length),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(property, "finite and positive", value));
            }
        }
        let alpha = params.pennation_angle_at_optimal;
        if !(alpha.is_finite() && (0.0..std::f64::consts::FRAC_PI_2).contains(&alpha)) {
            return Err(bad("pennation_angle_at_optimal", "in [0, π/2)", alpha));
        }
        Ok(Self {
            name: params.name.clone(),
            curves: MuscleCurves::new(settings.constants, settings.tendon_stiffness)?,
            max_isometric_force: params.max_isometric_force * settings.max_isometric_force_scale,
            optimal_fiber_length: params.optimal_fiber_length,
            tendon_slack_length: params.tendon_slack_length,
            pennation_angle_at_optimal: alpha,
            fiber_width: params.optimal_fiber_length * alpha.sin(),
            max_fiber_velocity: settings.max_contraction_velocity * params.optimal_fiber_length,
            fiber_damping: settings.fiber_damping,
        })
    }
}

/// Everything the Hill equilibrium (eq. 1.6) evaluates at one state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HillEquilibrium<T> {
    /// F̃T − cos α (a f_L f_V + d ṽM + f_PE) (eq. 1.6; zero at equilibrium).
    pub residual: T,
    /// Tendon length l_T (m).
    pub tendon_length: T,
    /// Fibre length l_M (m) and l̃M = l_M / l_M^o.
    pub fiber_length: T,
    pub norm_fiber_length: T,
    /// Fibre velocity v_M (m/s, lengthening > 0) and ṽM = v_M / (v_max l_M^o).
    pub fiber_velocity: T,
    pub norm_fiber_velocity: T,
    pub cos_pennation: T,
    pub active_force_length: T,
    pub passive_force_length: T,
    pub force_velocity: T,
    /// Tendon force F̃T F_M^o (N): what the muscle applies along its path.
    pub tendon_force: T,
}

/// The Hill equilibrium of eq. 1.6 at activation `a`, muscle–tendon length `lmt` (m), lengthening
/// speed `vmt` (m/s), normalised tendon force `norm_tendon_force` and its time derivative.
///
/// Tendon length from the inverse tendon curve, fibre length from constant thickness
/// (l_M = √((l_MT − l_T)² + w²)), tendon velocity from dF̃T/dt / f_T'(l̃T), fibre velocity
/// v_M = (v_MT − v_T) cos α (exact for constant thickness), as De Groote et al. (2016).
#[inline]
pub fn hill_equilibrium<T: Scalar>(
    muscle: &DeGrooteMuscle,
    activation: T,
    lmt: T,
    vmt: T,
    norm_tendon_force: T,
    norm_tendon_force_derivative: T,
) -> HillEquilibrium<T> {
    let c = &muscle.curves;
    let norm_tendon_length = c.tendon_length_from_force(norm_tendon_force);
    let tendon_length = norm_tendon_length * muscle.tendon_slack_length;
    let along = lmt - tendon_length;
    let fiber_length = (along * along + muscle.fiber_width * muscle.fiber_width).sqrt();
    let norm_fiber_length = fiber_length / muscle.optimal_fiber_length;
    let cos_pennation = along / fiber_length;
    let tendon_velocity = norm_tendon_force_derivative * muscle.tendon_slack_length
        / c.tendon_force_length_slope(norm_tendon_length);
    let fiber_velocity = (vmt - tendon_velocity) * cos_pennation;
    let norm_fiber_velocity = fiber_velocity / muscle.max_fiber_velocity;
    let fl = c.active_force_length(norm_fiber_length);
    let fv = c.force_velocity(norm_fiber_velocity);
    let fpe = c.passive_force_length(norm_fiber_length);
    let fiber_force = activation * fl * fv + norm_fiber_velocity * muscle.fiber_damping + fpe;
    HillEquilibrium {
        residual: norm_tendon_force - cos_pennation * fiber_force,
        tendon_length,
        fiber_length,
        norm_fiber_length,
        fiber_velocity,
        norm_fiber_velocity,
        cos_pennation,
        active_force_length: fl,
        passive_force_length: fpe,
        force_velocity: fv,
        tendon_force: norm_tendon_force * muscle.max_isometric_force,
    }
}

/// Only the residual of eq. 1.6 (see [`hill_equilibrium`]).
#[inline]
pub fn hill_equilibrium_residual<T: Scalar>(
    muscle: &DeGrooteMuscle,
    activation: T,
    lmt: T,
    vmt: T,
    norm_tendon_force: T,
    norm_tendon_force_derivative: T,
) -> T {
    hill_equilibrium(
        muscle,
        activation,
        lmt,
        vmt,
        norm_tendon_force,
        norm_tendon_force_derivative,
    )
    .residual
}

/// The activation-dynamics path constraints of eqs. 1.7–1.8 (De Groote et al. 2016), for
/// activation `a` and its time derivative (a control) `da_dt`:
/// `[da_dt + a/τd (must be ≥ 0), da_dt + a/τa − 1/τa (must be ≤ 0)]`.
/// Together they keep the excitation implied by first-order dynamics in [0, 1].
#[inline]
pub fn activation_dynamics_constraints<T: Scalar>(
    settings: &DeGrooteSettings,
    activation: T,
    da_dt: T,
) -> [T; 2] {
    let tau_a = settings.activation_time_constant;
    let tau_d = settings.deactivation_time_constant;
    [
        da_dt + activation / tau_d,
        da_dt + activation / tau_a - 1.0 / tau_a,
    ]
}

/// Tendon force (N) of the muscle with a rigid tendon (OpenSim's `DeGrooteFregly2016Muscle`
/// with `ignore_tendon_compliance`, its `calcMuscleLengthInfo` and `calcFiberVelocityInfo`):
/// l_T = l_T^s, constant-thickness pennation, v_M = v_MT cos α, and
/// F_T = F_M^o (a f_L f_V + f_PE + d ṽ_M) cos α at activation `a`, muscle–tendon length `lmt`
/// and lengthening speed `vmt`.
#[inline]
pub fn rigid_tendon_force<T: Scalar>(muscle: &DeGrooteMuscle, activation: T, lmt: T, vmt: T) -> T {
    let along = lmt - muscle.tendon_slack_length;
    let fiber_length = (along * along + muscle.fiber_width * muscle.fiber_width).sqrt();
    let cos_alpha = along / fiber_length;
    let norm_length = fiber_length / muscle.optimal_fiber_length;
    let norm_velocity = vmt * cos_alpha / muscle.max_fiber_velocity;
    let c = &muscle.curves;
    let fiber = activation * c.active_force_length(norm_length) * c.force_velocity(norm_velocity)
        + c.passive_force_length(norm_length)
        + norm_velocity * muscle.fiber_damping;
    fiber * cos_alpha * muscle.max_isometric_force
}

/// First-order activation dynamics with a smooth switch between activation and deactivation
/// (OpenSim's `DeGrooteFregly2016Muscle::calcActivationDerivative`): z = 0.5 + 1.5 a,
/// f = ½ tanh(b (e − a)), ȧ = [(f + ½)/(τa z) + (½ − f) z/τd] (e − a), for excitation `e`,
/// activation `a`, time constants τa, τd and smoothing b (`activation_dynamics_smoothing`).
#[inline]
pub fn smoothed_activation_derivative<T: Scalar>(
    excitation: T,
    activation: T,
    activation_time_constant: f64,
    deactivation_time_constant: f64,
    smoothing: f64,
) -> T {
    let z = activation * 1.5 + 0.5;
    let f = ((excitation - activation) * smoothing).tanh() * 0.5;
    let act = (f + 0.5) / (z * activation_time_constant);
    let deact = (-f + 0.5) * z / deactivation_time_constant;
    (act + deact) * (excitation - activation)
}

/// The curve `sprintsim muscles curve NAME` tabulates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CurveName {
    /// x = normalised fibre length.
    ActiveForceLength,
    /// x = normalised fibre length.
    PassiveForceLength,
    /// x = normalised fibre velocity in [−1, 1], lengthening positive.
    ForceVelocity,
    /// x = tendon length over tendon slack length.
    TendonForceLength,
}

impl FromStr for CurveName {
    type Err = MuscleError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "active-force-length" => Ok(Self::ActiveForceLength),
            "passive-force-length" => Ok(Self::PassiveForceLength),
            "force-velocity" => Ok(Self::ForceVelocity),
            "tendon-force-length" => Ok(Self::TendonForceLength),
            other => Err(MuscleError::UnknownCurve(other.to_string())),
        }
    }
}

/// One row of a curve table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CurveRow {
    pub x: f64,
    pub value: f64,
    /// d value / d x, from a dual number.
    pub derivative: f64,
}

/// Largest table [`curve_table`] builds (a guard against a mistyped step).
pub const MAX_CURVE_ROWS: usize = 10_000_000;

/// Tabulate a curve at x = from, from + step, …, up to `to` (included within 1e-9 step).
pub fn curve_table(
    name: CurveName,
    from: f64,
    to: f64,
    step: f64,
    constants: CurveConstants,
    tendon_stiffness: Option<f64>,
) -> Result<Vec<CurveRow>, MuscleError> {
    if !(from.is_finite() && to.is_finite() && step.is_finite()) {
        return Err(MuscleError::BadRange(
            "--from, --to and --step must be finite".into(),
        ));
    }
    if step <= 0.0 {
        return Err(MuscleError::BadRange(format!(
            "--step must be positive, got {step}"
        )));
    }
    if to < from {
        return Err(MuscleError::BadRange(format!(
            "--to ({to}) is below --from ({from})"
        )));
    }
    let n = ((to - from) / step + 1e-9).floor() + 1.0;
    if n > MAX_CURVE_ROWS as f64 {
        return Err(MuscleError::BadRange(format!(
            "{n} rows exceed the limit of {MAX_CURVE_ROWS}"
        )));
    }
    let curves = MuscleCurves::new(constants, tendon_stiffness)?;
    let n = n as usize;
    let mut rows = Vec::with_capacity(n);
    for i in 0..n {
        let x = from + step * i as f64;
        let xd = spatial::Dual::<1>::variable(x, 0);
        let y = match name {
            CurveName::ActiveForceLength => curves.active_force_length(xd),
            CurveName::PassiveForceLength => curves.passive_force_length(xd),
            CurveName::ForceVelocity => curves.force_velocity(xd),
            CurveName::TendonForceLength => curves.tendon_force_length(xd),
        };
        rows.push(CurveRow {
            x,
            value: y.re,
            derivative: y.eps[0],
        });
    }
    Ok(rows)
}

/// Write rows as CSV with header `x,value,derivative` (full precision).
pub fn write_curve_csv<W: Write>(rows: &[CurveRow], mut out: W) -> std::io::Result<()> {
    writeln!(out, "x,value,derivative")?;
    for r in rows {
        writeln!(out, "{:e},{:e},{:e}", r.x, r.value, r.derivative)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use spatial::Dual;

    /// Each bad curve file gives an error naming it and the place: serde_json's line and column
    /// for malformed text, a missing key and an overflowing number; the key for a wrong length
    /// or a zero passive denominator; the path for a file that cannot be read. The good file
    /// is the authors' constants as `CurveSet::degroote2016` holds them.
    #[test]
    fn curve_file_errors_name_the_file_and_the_place() {
        let good = "{\n  \"Faparam\": [0.81, 1.05, 0.16, 0.06, 0.43, 0.72, -0.03, 0.2],\n  \"Fpparam\": [-0.995, 53.6],\n  \"Fvparam\": [-0.318, -8.149, -0.374, 0.886]\n}\n";
        let dir = std::env::temp_dir().join(format!("sprintsim_curves_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("curves.json");
        let read = |text: &str| {
            std::fs::write(&path, text).unwrap();
            CurveSet::from_degroote_json(&path)
        };
        let set = read(good).unwrap();
        assert_eq!(set.passive_denominator, 53.6);
        let cases = [
            (good.replace("0.2],", "0.2,"), "line 3 column"),
            (
                good.replace("  \"Fpparam\": [-0.995, 53.6],\n", ""),
                "missing field `Fpparam` at line 4",
            ),
            (
                good.replace("53.6", "1e999"),
                "number out of range at line 3",
            ),
            (
                good.replace("53.6", "0.0"),
                "`Fpparam[1]`, the passive curve's denominator, is zero",
            ),
            (
                good.replace(" -0.374,", ""),
                "`Fvparam` must have 4 values, has 3",
            ),
        ];
        for (text, want) in cases {
            let m = read(&text).unwrap_err().to_string();
            assert!(
                m.starts_with(&format!("`{}`: ", path.display())) && m.contains(want),
                "{m}\n{text}"
            );
        }
        std::fs::remove_dir_all(&dir).ok();
        let e = CurveSet::from_degroote_json(&dir.join("curves.json")).unwrap_err();
        assert!(matches!(e, MuscleError::Io { .. }), "{e}");
        assert!(e.to_string().contains("curves.json"), "{e}");
    }

    fn muscle(settings: &DeGrooteSettings) -> DeGrooteMuscle {
        DeGrooteMuscle::new(
            &MuscleParameters {
                name: "soleus_r".into(),
                max_isometric_force: 3549.0,
                optimal_fiber_length: 0.05,
                tendon_slack_length: 0.25,
                pennation_angle_at_optimal: 0.4363,
            },
            settings,
        )
        .unwrap()
    }

    /// ∂residual/∂(a, lMT, vMT, F̃T, dF̃T/dt) by duals equal central differences (step 1e-6;
    /// tolerance 1e-6 relative: truncation ~1e-12·f''' and round-off ~1e-10).
    #[test]
    fn residual_derivatives_match_finite_differences() {
        for settings in [
            DeGrooteSettings::default(),
            DeGrooteSettings::haralabidis2022(),
        ] {
            let m = muscle(&settings);
            let x0 = [0.6, 0.30, -0.2, 0.7, 1.5];
            let xd: [Dual<5>; 5] = std::array::from_fn(|i| Dual::variable(x0[i], i));
            let r = hill_equilibrium_residual(&m, xd[0], xd[1], xd[2], xd[3], xd[4]);
            let f = |x: [f64; 5]| hill_equilibrium_residual(&m, x[0], x[1], x[2], x[3], x[4]);
            assert!((r.re - f(x0)).abs() < 1e-14);
            for k in 0..5 {
                let h = 1e-6;
                let mut xp = x0;
                let mut xm = x0;
                xp[k] += h;
                xm[k] -= h;
                let fd = (f(xp) - f(xm)) / (2.0 * h);
                assert!(
                    (r.eps[k] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "direction {k}: dual {} fd {fd}",
                    r.eps[k]
                );
            }
        }
    }

    /// With the fibre at rest, at optimal length and full activation, the equilibrium tendon
    /// force is cos α (f_L(1) f_V(0) + f_PE(1)); solving eq. 1.6 by Newton (dual derivative)
    /// recovers a consistent state whose fibre length matches the geometry (1e-12).
    #[test]
    fn newton_on_residual_finds_isometric_equilibrium() {
        let m = muscle(&DeGrooteSettings::default());
        let lmt = 0.31;
        let mut ft = 0.5;
        for _ in 0..30 {
            let r = hill_equilibrium_residual(
                &m,
                Dual::<1>::constant(1.0),
                Dual::constant(lmt),
                Dual::constant(0.0),
                Dual::variable(ft, 0),
                Dual::constant(0.0),
            );
            ft -= r.re / r.eps[0];
        }
        let eq = hill_equilibrium(&m, 1.0, lmt, 0.0, ft, 0.0);
        assert!(eq.residual.abs() < 1e-12);
        let fiber_force = eq.active_force_length * eq.force_velocity + eq.passive_force_length;
        assert!((ft - eq.cos_pennation * fiber_force).abs() < 1e-12);
        let along = lmt - eq.tendon_length;
        assert!((eq.fiber_length * eq.cos_pennation - along).abs() < 1e-12);
        assert!(ft > 0.0 && ft < 2.0);
    }

    /// τa = 15 ms, τd = 60 ms bounds: at a = 0.5 the admissible da/dt is [−a/τd, (1−a)/τa].
    #[test]
    fn activation_constraints_bound_rate() {
        let s = DeGrooteSettings::default();
        let a = 0.5;
        let [lo, hi] = activation_dynamics_constraints(&s, a, -a / 0.060);
        assert!(lo.abs() < 1e-12 && hi < 0.0);
        let [lo, hi] = activation_dynamics_constraints(&s, a, (1.0 - a) / 0.015);
        assert!(lo > 0.0 && hi.abs() < 1e-12);
    }

    #[test]
    fn bad_parameters_name_the_muscle() {
        let mut p = MuscleParameters {
            name: "rect_fem_r".into(),
            max_isometric_force: 1000.0,
            optimal_fiber_length: -0.1,
            tendon_slack_length: 0.3,
            pennation_angle_at_optimal: 0.1,
        };
        let e = DeGrooteMuscle::new(&p, &DeGrooteSettings::default()).unwrap_err();
        assert!(
            e.to_string().contains("rect_fem_r") && e.to_string().contains("optimal_fiber_length")
        );
        p.optimal_fiber_length = 0.1;
        p.pennation_angle_at_optimal = 2.0;
        assert!(DeGrooteMuscle::new(&p, &DeGrooteSettings::default()).is_err());
        let s = DeGrooteSettings {
            tendon_stiffness: Some(-3.0),
            ..Default::default()
        };
        assert!(s.validate().is_err());
    }

    #[test]
    fn curve_table_rows_and_errors() {
        let rows = curve_table(
            CurveName::ActiveForceLength,
            0.5,
            1.5,
            0.1,
            CurveConstants::DeGroote2016,
            None,
        )
        .unwrap();
        assert_eq!(rows.len(), 11);
        assert!((rows[10].x - 1.5).abs() < 1e-12);
        assert!(curve_table(
            CurveName::ForceVelocity,
            1.0,
            0.0,
            0.1,
            CurveConstants::OpenSim,
            None
        )
        .is_err());
        assert!(curve_table(
            CurveName::ForceVelocity,
            0.0,
            1.0,
            0.0,
            CurveConstants::OpenSim,
            None
        )
        .is_err());
        assert!("force-length".parse::<CurveName>().is_err());
        assert_eq!(
            "opensim".parse::<CurveConstants>().unwrap(),
            CurveConstants::OpenSim
        );
        let mut buf = Vec::new();
        write_curve_csv(&rows[..2], &mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert!(text.starts_with("x,value,derivative\n"));
        assert_eq!(text.lines().count(), 3);
    }
}
