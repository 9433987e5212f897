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
    /// The servo of a robot description (`servo_model`, with its sources there); every figure
    /// the simulator needs must be given.
    pub fn from_description(servo: &kokone_model::description::ServoModel) -> Result<Self, SimError> {
        let need = |value: Option<f64>, field: &str| {
            value.ok_or_else(|| SimError::Robot {
                problem: format!(
                    "servo_model.{field} is missing; the simulator needs it (see the built-in kokone.json)"
                ),
            })
        };
        let model = ServoModel {
            stall_torque_n_m: need(servo.stall_torque_n_m, "stall_torque_n_m")?,
            no_load_speed_rad_s: servo.speed_rad_per_s,
            full_torque_error_rad: need(servo.full_torque_error_rad, "full_torque_error_rad")?,
            deadband_rad: need(servo.deadband_rad, "deadband_rad")?,
            damping_n_m_s_per_rad: need(servo.damping_n_m_s_per_rad, "damping_n_m_s_per_rad")?,
            rotor_inertia_kg_m2: need(servo.rotor_inertia_kg_m2, "rotor_inertia_kg_m2")?,
        };
        model.validate()?;
        Ok(model)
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
