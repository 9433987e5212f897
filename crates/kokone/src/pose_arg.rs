//! Command-line forms of poses and joint lists.

use std::str::FromStr;

use kokone_model::frames::pose_from_xyz_rpy;
use nalgebra::Isometry3;

/// `X,Y,Z` in metres, optionally followed by `,ROLL,PITCH,YAW` in degrees
/// (rotation = Rz(yaw)·Ry(pitch)·Rx(roll)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseArg(pub Isometry3<f64>);

impl FromStr for PoseArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let v = parse_numbers(s)?;
        match v.len() {
            3 => Ok(PoseArg(pose_from_xyz_rpy([v[0], v[1], v[2]], [0.0; 3]))),
            6 => Ok(PoseArg(pose_from_xyz_rpy(
                [v[0], v[1], v[2]],
                [v[3].to_radians(), v[4].to_radians(), v[5].to_radians()],
            ))),
            n => Err(format!("expected X,Y,Z (metres) or X,Y,Z,ROLL,PITCH,YAW (metres, degrees), got {n} numbers")),
        }
    }
}

/// Six joint values in degrees, hip to ankle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointsDegArg(pub [f64; 6]);

impl FromStr for JointsDegArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let v = parse_numbers(s)?;
        let q: [f64; 6] = v
            .try_into()
            .map_err(|v: Vec<f64>| format!("expected 6 joint angles in degrees (hip roll, hip yaw, hip pitch, knee, ankle pitch, ankle roll), got {}", v.len()))?;
        Ok(JointsDegArg(q))
    }
}

fn parse_numbers(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|part| {
            let part = part.trim();
            part.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("{part:?} is not a finite number"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_parse_with_and_without_angles() {
        let p: PoseArg = "0.01,-0.0225,-0.2".parse().unwrap();
        assert_eq!(p.0.translation.vector.z, -0.2);
        let p: PoseArg = "0,0,0,0,0,90".parse().unwrap();
        assert!((p.0.rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!("1,2".parse::<PoseArg>().unwrap_err().contains("got 2 numbers"));
        assert!("1,x,3".parse::<PoseArg>().unwrap_err().contains("\"x\""));
        assert!("1,NaN,3".parse::<PoseArg>().is_err());
    }

    #[test]
    fn joints_need_six_values() {
        assert!("90,90,90,0,0".parse::<JointsDegArg>().unwrap_err().contains("got 5"));
        assert_eq!("90,90,90,0,0,0".parse::<JointsDegArg>().unwrap().0[2], 90.0);
    }
}
