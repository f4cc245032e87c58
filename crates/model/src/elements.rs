//! Other force elements of the 2022 paper: ideal coordinate actuators (upper-limb joint
//! actuators and reserve actuators), linear rotational springs at the MTP coordinates, and
//! aerodynamic drag after Samozino et al. (2016).

use spatial::{Scalar, Vec3};

#[derive(Debug, thiserror::Error)]
pub enum ElementError {
    #[error("{element}: {field} must be {requirement}, got {value}")]
    BadParameter {
        element: String,
        field: &'static str,
        requirement: &'static str,
        value: f64,
    },
}

fn check(
    element: &str,
    field: &'static str,
    value: f64,
    positive: bool,
) -> Result<(), ElementError> {
    let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
    if ok {
        Ok(())
    } else {
        Err(ElementError::BadParameter {
            element: element.to_string(),
            field,
            requirement: if positive {
                "finite and positive"
            } else {
                "finite and non-negative"
            },
            value,
        })
    }
}

/// What a coordinate actuator is for (the paper's u_UL and u_RES).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActuatorRole {
    /// An upper-limb joint actuator (14 in the paper).
    Joint,
    /// A reserve actuator beside the muscles (17 in the paper; bounds ±10 N·m, ±40 N·m at the
    /// MTP coordinates).
    Reserve,
}

/// An ideal actuator on one coordinate: generalised force = optimal force × control
/// (OpenSim `CoordinateActuator`).
#[derive(Clone, Debug, PartialEq)]
pub struct CoordinateActuator {
    pub name: String,
    /// The OpenSim coordinate name (`arm_flex_r`).
    pub coordinate: String,
    /// N·m (rotational) or N (translational) per unit control.
    pub optimal_force: f64,
    pub min_control: f64,
    pub max_control: f64,
    pub role: ActuatorRole,
}

impl CoordinateActuator {
    pub fn new(
        name: &str,
        coordinate: &str,
        optimal_force: f64,
        min_control: f64,
        max_control: f64,
        role: ActuatorRole,
    ) -> Result<Self, ElementError> {
        check(name, "optimal_force", optimal_force, true)?;
        if !(min_control.is_finite() && max_control.is_finite() && min_control <= max_control) {
            return Err(ElementError::BadParameter {
                element: name.to_string(),
                field: "min_control/max_control",
                requirement: "finite with min_control ≤ max_control",
                value: min_control,
            });
        }
        Ok(Self {
            name: name.to_string(),
            coordinate: coordinate.to_string(),
            optimal_force,
            min_control,
            max_control,
            role,
        })
    }

    /// An actuator read from the model's `CoordinateActuator`.
    pub fn from_spec(
        model: &crate::multibody::Model,
        spec: &crate::multibody::CoordinateActuatorSpec,
        role: ActuatorRole,
    ) -> Result<Self, ElementError> {
        let coordinate = model
            .coordinates
            .get(spec.coordinate.0)
            .map(|c| c.name.clone())
            .ok_or_else(|| ElementError::BadParameter {
                element: spec.name.clone(),
                field: "coordinate",
                requirement: "a coordinate of the model",
                value: spec.coordinate.0 as f64,
            })?;
        Self::new(
            &spec.name,
            &coordinate,
            spec.optimal_force,
            spec.min_control,
            spec.max_control,
            role,
        )
    }

    /// A reserve actuator with the paper's bounds expressed through the control range:
    /// optimal force 1, controls in ±`max_moment` (N·m).
    pub fn reserve(coordinate: &str, max_moment: f64) -> Result<Self, ElementError> {
        check(coordinate, "max_moment", max_moment, true)?;
        Self::new(
            &format!("reserve_{coordinate}"),
            coordinate,
            1.0,
            -max_moment,
            max_moment,
            ActuatorRole::Reserve,
        )
    }

    /// τ = F_opt · u.
    #[inline]
    pub fn generalized_force<T: Scalar>(&self, control: T) -> T {
        control * self.optimal_force
    }
}

/// A linear rotational spring-damper on a coordinate (the paper's MTP springs, modelling the
/// spikes and forefoot structures): τ = −k (q − q0) − d q̇.
#[derive(Clone, Debug, PartialEq)]
pub struct RotationalSpring {
    pub coordinate: String,
    /// k (N·m/rad).
    pub stiffness: f64,
    /// d (N·m·s/rad).
    pub damping: f64,
    /// q0 (rad).
    pub rest_angle: f64,
}

impl RotationalSpring {
    pub fn new(
        coordinate: &str,
        stiffness: f64,
        damping: f64,
        rest_angle: f64,
    ) -> Result<Self, ElementError> {
        check(coordinate, "stiffness", stiffness, false)?;
        check(coordinate, "damping", damping, false)?;
        if !rest_angle.is_finite() {
            return Err(ElementError::BadParameter {
                element: coordinate.to_string(),
                field: "rest_angle",
                requirement: "finite",
                value: rest_angle,
            });
        }
        Ok(Self {
            coordinate: coordinate.to_string(),
            stiffness,
            damping,
            rest_angle,
        })
    }

    #[inline]
    pub fn generalized_force<T: Scalar>(&self, q: T, qdot: T) -> T {
        -((q - self.rest_angle) * self.stiffness + qdot * self.damping)
    }
}

/// Dry-air density at 0 °C and 760 mmHg (kg/m³), Samozino et al. (2016).
pub const AIR_DENSITY_STP: f64 = 1.293;
/// Drag coefficient of a sprinter, Samozino et al. (2016); the authors' code uses 0.9.
pub const SPRINTER_DRAG_COEFFICIENT: f64 = 0.9;

/// Frontal area A = 0.2025 h^0.725 m^0.425 × 0.266 (m²): body surface area (Du Bois) times the
/// frontal fraction 0.266 (Samozino et al. 2016). `height` in m, `mass` in kg.
pub fn samozino_frontal_area(height: f64, mass: f64) -> f64 {
    0.2025 * height.powf(0.725) * mass.powf(0.425) * 0.266
}

/// Air density ρ = ρ0 (P/760) · 273/(273 + T) for barometric pressure `pressure_mmhg` and air
/// temperature `temperature_celsius` (Samozino et al. 2016).
pub fn air_density(pressure_mmhg: f64, temperature_celsius: f64) -> f64 {
    AIR_DENSITY_STP * (pressure_mmhg / 760.0) * 273.0 / (273.0 + temperature_celsius)
}

/// Aerodynamic drag F = ½ ρ A Cd (v − v_wind)² opposing the motion along the horizontal
/// direction of travel, applied at the whole-body centre of mass.
#[derive(Clone, Debug, PartialEq)]
pub struct AirDrag {
    pub drag_coefficient: f64,
    /// m².
    pub frontal_area: f64,
    /// kg/m³.
    pub air_density: f64,
    /// Wind speed along the direction of travel (m/s, tailwind positive).
    pub wind_speed: f64,
    /// Unit horizontal direction of travel in ground (the model's +x for the sprint trial).
    pub direction_in_world: Vec3<f64>,
}

impl AirDrag {
    pub fn new(
        drag_coefficient: f64,
        frontal_area: f64,
        air_density: f64,
        wind_speed: f64,
        direction_in_world: Vec3<f64>,
    ) -> Result<Self, ElementError> {
        check("air drag", "drag_coefficient", drag_coefficient, false)?;
        check("air drag", "frontal_area", frontal_area, false)?;
        check("air drag", "air_density", air_density, false)?;
        let n = direction_in_world.norm();
        if !(wind_speed.is_finite() && n.is_finite() && n > 0.0) {
            return Err(ElementError::BadParameter {
                element: "air drag".into(),
                field: "wind_speed/direction_in_world",
                requirement: "finite, with a non-zero direction",
                value: n,
            });
        }
        Ok(Self {
            drag_coefficient,
            frontal_area,
            air_density,
            wind_speed,
            direction_in_world: direction_in_world.scale_f64(1.0 / n),
        })
    }

    /// The authors' values: Cd = 0.9, A from the athlete's 1.79 m and 72.2 kg (0.5064 m²),
    /// ρ at 760 mmHg and 20 °C (1.2047 kg/m³), no wind, travel along +x.
    pub fn haralabidis2022() -> Self {
        Self {
            drag_coefficient: SPRINTER_DRAG_COEFFICIENT,
            frontal_area: samozino_frontal_area(1.79, 72.2),
            air_density: air_density(760.0, 20.0),
            wind_speed: 0.0,
            direction_in_world: Vec3::new(1.0, 0.0, 0.0),
        }
    }

    /// k = ½ ρ A Cd (kg/m).
    pub fn coefficient(&self) -> f64 {
        0.5 * self.air_density * self.frontal_area * self.drag_coefficient
    }

    /// Drag force (N, ground frame) for the centre-of-mass velocity: −k (v − v_w)|v − v_w| along
    /// the travel direction, v the velocity component along it. The caller applies it at the
    /// centre of mass, as the 2022 paper does through the pelvis (the point expressed in the
    /// pelvis frame, `com_in_pelvis`), which is where this force acts.
    #[inline]
    pub fn force<T: Scalar>(&self, com_velocity_in_world: Vec3<T>) -> Vec3<T> {
        let e = Vec3::<T>::from_f64(self.direction_in_world);
        let relative = com_velocity_in_world.dot(&e) - self.wind_speed;
        let magnitude = relative * relative.abs() * self.coefficient();
        e.scale(-magnitude)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spatial::Dual;

    /// The authors' constants (their external function hard-codes Af = 0.50641133 and
    /// ρ = 1.20474061) follow from Samozino's formulas with h = 1.79 m, m = 72.2 kg, 760 mmHg,
    /// 20 °C (agreement to 1e-8, the printed digits).
    #[test]
    fn samozino_constants_match_authors() {
        let d = AirDrag::haralabidis2022();
        assert!((d.frontal_area - 0.506_411_33).abs() < 1e-8);
        assert!((d.air_density - 1.204_740_61).abs() < 1e-8);
    }

    /// At 10 m/s in still air drag is k·100 ≈ 27.5 N backwards; a 10 m/s tailwind cancels it;
    /// the dual derivative equals 2 k v (exact) and the vertical velocity has no effect.
    #[test]
    fn drag_sanity_and_derivative() {
        let d = AirDrag::haralabidis2022();
        let k = d.coefficient();
        let f = d.force(Vec3::new(10.0, -1.0, 0.3));
        assert!((f.x + k * 100.0).abs() < 1e-12 && f.y == 0.0 && f.z == 0.0);
        assert!(f.x < -27.0 && f.x > -28.0);
        let tail = AirDrag {
            wind_speed: 10.0,
            ..d.clone()
        };
        assert!(tail.force(Vec3::new(10.0, 0.0, 0.0)).norm() < 1e-12);
        let v = Vec3::new(
            Dual::<1>::variable(8.0, 0),
            Dual::constant(0.5),
            Dual::constant(0.0),
        );
        let fd = d.force(v);
        let h = 1e-6;
        let num = (d.force(Vec3::new(8.0 + h, 0.5, 0.0)).x
            - d.force(Vec3::new(8.0 - h, 0.5, 0.0)).x)
            / (2.0 * h);
        assert!((fd.x.eps[0] + 2.0 * k * 8.0).abs() < 1e-12);
        assert!((fd.x.eps[0] - num).abs() < 1e-7);
    }

    #[test]
    fn actuators_and_springs() {
        let a = CoordinateActuator::new(
            "arm_flex_r_act",
            "arm_flex_r",
            150.0,
            -1.0,
            1.0,
            ActuatorRole::Joint,
        )
        .unwrap();
        assert_eq!(a.generalized_force(0.5), 75.0);
        let r = CoordinateActuator::reserve("mtp_angle_r", 40.0).unwrap();
        assert_eq!((r.min_control, r.max_control), (-40.0, 40.0));
        assert!(CoordinateActuator::new("x", "q", -1.0, 0.0, 1.0, ActuatorRole::Joint).is_err());
        let s = RotationalSpring::new("mtp_angle_r", 25.0, 0.5, 0.0).unwrap();
        // Restoring: positive angle and speed give a negative moment.
        assert!((s.generalized_force(0.2, 1.0) + (25.0 * 0.2 + 0.5)).abs() < 1e-12);
        let qd = s.generalized_force(Dual::<2>::variable(0.2, 0), Dual::variable(1.0, 1));
        assert_eq!(qd.eps, [-25.0, -0.5]);
        let e = RotationalSpring::new("mtp_angle_l", -1.0, 0.0, 0.0).unwrap_err();
        assert!(e.to_string().contains("mtp_angle_l"));
    }
}
