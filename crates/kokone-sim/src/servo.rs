//! The hobby servo: a position loop that gives full torque at a given error, limited by the
//! motor's torque–speed line, with a deadband, damping and a rotor inertia.

use serde::{Deserialize, Serialize};

use crate::SimError;

/// One servo model for every joint (the robot has one kind of servo).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoModel {
    /// Torque at stall, N·m (BMS-380MAX at 4.8 V: 4.2 kg·cm = 0.412 N·m, the thesis' table).
    pub stall_torque_n_m: f64,
    /// Speed without load, rad/s (0.16 s/60° at 4.8 V = 6.54 rad/s, the thesis' table).
    pub no_load_speed_rad_s: f64,
    /// Position error at which the servo gives its full torque, rad (its compliance: the
    /// proportional band of the position loop).
    pub full_torque_error_rad: f64,
    /// Errors smaller than this are not corrected, rad.
    pub deadband_rad: f64,
    /// Viscous damping of the joint, N·m·s/rad.
    pub damping_n_m_s_per_rad: f64,
    /// Rotor inertia reflected through the gearbox, kg·m².
    pub rotor_inertia_kg_m2: f64,
}

impl ServoModel {
    /// An analog micro servo of the BMS-380MAX's figures.
    ///
    /// Sources: stall torque and speed from the thesis' servo table (BMS-380MAX, 4.8 V). The
    /// position loop of an analog hobby servo is a proportional controller whose output
    /// saturates within a few degrees of error; we take full torque at 5° (0.087 rad) and a
    /// deadband of 4 µs of pulse (the usual specification of analog servos, ≈ 0.36° at the
    /// calibration's ~11 µs per degree). Damping: the motor's back-EMF at the gearbox, the
    /// stall torque divided by the no-load speed (0.063 N·m·s/rad), halved for the driver's
    /// partial braking. Rotor inertia: a 6 mm coreless-class rotor (~1e-8 kg·m²) times the
    /// square of a ~250:1 gear ratio ≈ 6e-4 kg·m², an estimate.
    pub fn bms380max() -> Self {
        ServoModel {
            stall_torque_n_m: 0.4119,
            no_load_speed_rad_s: 6.544984694978735,
            full_torque_error_rad: 5f64.to_radians(),
            deadband_rad: 0.36f64.to_radians(),
            damping_n_m_s_per_rad: 0.4119 / 6.544984694978735 / 2.0,
            rotor_inertia_kg_m2: 6e-4,
        }
    }

    /// The proportional gain, N·m/rad.
    pub fn stiffness_n_m_per_rad(&self) -> f64 {
        self.stall_torque_n_m / self.full_torque_error_rad
    }

    /// Checks every figure against a physical range.
    pub fn validate(&self) -> Result<(), SimError> {
        let check = |field: &'static str, value: f64, lo: f64, hi: f64| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(SimError::OutOfRange { field, value, min: lo, max: hi })
            }
        };
        check("stall_torque_n_m", self.stall_torque_n_m, 0.01, 20.0)?;
        check("no_load_speed_rad_s", self.no_load_speed_rad_s, 0.1, 100.0)?;
        check("full_torque_error_rad", self.full_torque_error_rad, 1e-4, 1.0)?;
        check("deadband_rad", self.deadband_rad, 0.0, 0.1)?;
        check("damping_n_m_s_per_rad", self.damping_n_m_s_per_rad, 0.0, 10.0)?;
        check("rotor_inertia_kg_m2", self.rotor_inertia_kg_m2, 0.0, 0.1)?;
        Ok(())
    }

    /// The torque the servo can give at joint speed `speed_rad_s` while it drives towards
    /// `error_rad`: the full stall torque when it brakes, the motor's line
    /// `τ_stall·(1 − |ω|/ω₀)` when it drives with the motion (never below 5%).
    pub fn available_torque_n_m(&self, error_rad: f64, speed_rad_s: f64) -> f64 {
        if error_rad * speed_rad_s > 0.0 {
            self.stall_torque_n_m * (1.0 - speed_rad_s.abs() / self.no_load_speed_rad_s).clamp(0.05, 1.0)
        } else {
            self.stall_torque_n_m
        }
    }
}

impl Default for ServoModel {
    fn default() -> Self {
        ServoModel::bms380max()
    }
}
