//! The validated robot ([`Robot`]) and forward kinematics.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::description::{DhRow, JointSpec, LEG_JOINTS, LegSpec, RobotDescription};
use crate::error::ModelError;
use crate::frames::{self, MassFrame, Side};

/// Joint values of one leg, hip to ankle.
pub type LegJoints = [f64; LEG_JOINTS];

/// One DH row with its twist's sine and cosine precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DhConst {
    pub(crate) d_m: f64,
    pub(crate) a_m: f64,
    pub(crate) cos_alpha: f64,
    pub(crate) sin_alpha: f64,
}

impl DhConst {
    fn new(row: &DhRow) -> Self {
        let (sin_alpha, cos_alpha) = row.alpha_rad.sin_cos();
        // Exact zeros for the right angles the thesis uses, so that FK is exact where it can be.
        let snap = |v: f64| if v.abs() < 1e-15 { 0.0 } else { v };
        DhConst { d_m: row.d_m, a_m: row.a_m, cos_alpha: snap(cos_alpha), sin_alpha: snap(sin_alpha) }
    }

    /// `A = Rot(z,θ)·Trans(z,d)·Trans(x,a)·Rot(x,α)` as rotation and translation.
    #[inline(always)]
    pub(crate) fn transform(&self, theta_rad: f64) -> (Matrix3<f64>, Vector3<f64>) {
        // libm's sincos computes both in one argument reduction: about half of `f64::sin_cos`.
        let (st, ct) = libm::sincos(theta_rad);
        self.transform_sc(st, ct)
    }

    #[inline(always)]
    fn transform_sc(&self, st: f64, ct: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (ca, sa) = (self.cos_alpha, self.sin_alpha);
        let r = Matrix3::new(
            ct,
            -st * ca,
            st * sa, //
            st,
            ct * ca,
            -ct * sa, //
            0.0,
            sa,
            ca,
        );
        (r, Vector3::new(self.a_m * ct, self.a_m * st, self.d_m))
    }
}

/// One leg of a validated robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Leg {
    /// Which leg.
    pub side: Side,
    /// The six joints with their ranges.
    pub joints: [JointSpec; LEG_JOINTS],
    /// The DH rows as in the description.
    pub dh: [DhRow; LEG_JOINTS],
    pub(crate) rows: [DhConst; LEG_JOINTS],
    /// Origin of the DH base in the hip DH frame (the thesis' `A_td`/`A_ti` translation).
    pub(crate) base_in_hip_dh_m: Vector3<f64>,
}

impl Leg {
    fn new(side: Side, spec: &LegSpec) -> Self {
        let joints: [JointSpec; LEG_JOINTS] = std::array::from_fn(|i| spec.joints[i].clone());
        let dh: [DhRow; LEG_JOINTS] = std::array::from_fn(|i| spec.dh[i]);
        let rows = std::array::from_fn(|i| DhConst::new(&dh[i]));
        let base_in_hip_dh_m = frames::body_from_dh().inverse() * frames::vec3(spec.base_in_hip_m);
        Leg { side, joints, dh, rows, base_in_hip_dh_m }
    }

    /// The neutral (standing) joint values.
    pub fn neutral(&self) -> LegJoints {
        std::array::from_fn(|i| self.joints[i].neutral_rad)
    }

    /// Checks that every joint lies inside its range.
    pub fn check_range(&self, q: &LegJoints) -> Result<(), ModelError> {
        for (joint, &angle_rad) in self.joints.iter().zip(q) {
            if !joint.contains(angle_rad) {
                return Err(ModelError::JointOutOfRange {
                    joint: joint.name.clone(),
                    angle_rad,
                    min_rad: joint.min_rad,
                    max_rad: joint.max_rad,
                });
            }
        }
        Ok(())
    }

    /// The thesis' `⁰A₆`: DH frame 6 in the leg's DH base frame, as rotation and translation (m).
    ///
    /// This is the hot loop of the genetic algorithm: no allocation, six `sincos`, and each DH
    /// step applied to the frame's axes directly (24 multiplications instead of a 3×3 product).
    #[inline]
    pub fn base_from_link6_dh(&self, q: &LegJoints) -> (Matrix3<f64>, Vector3<f64>) {
        let mut x = Vector3::x();
        let mut y = Vector3::y();
        let mut z = Vector3::z();
        let mut p = Vector3::zeros();
        for (row, &theta) in self.rows.iter().zip(q) {
            let (st, ct) = libm::sincos(theta);
            // Rot(z,θ): the x and y axes turn about z.
            let x_new = x * ct + y * st;
            let u = y * ct - x * st;
            // Trans(z,d)·Trans(x,a): the origin moves along the old z and the new x.
            p += z * row.d_m + x_new * row.a_m;
            // Rot(x,α): the y and z axes turn about the new x.
            let (ca, sa) = (row.cos_alpha, row.sin_alpha);
            let z_new = z * ca - u * sa;
            y = u * ca + z * sa;
            z = z_new;
            x = x_new;
        }
        (Matrix3::from_columns(&[x, y, z]), p)
    }

    /// [`Leg::foot_in_hip_dh`] of four configurations at once, laid out for SIMD (`wide::f64x4`:
    /// the sines and cosines by a branch-free polynomial, accurate to a few ulp). The genetic
    /// algorithm evaluates its population four individuals at a time with it.
    #[inline]
    pub fn foot_in_hip_dh_x4(&self, q: &[LegJoints; 4]) -> FootInHipX4 {
        use wide::f64x4;
        let splat = f64x4::splat;
        let zero = splat(0.0);
        let one = splat(1.0);
        let mut x = [one, zero, zero];
        let mut y = [zero, one, zero];
        let mut z = [zero, zero, one];
        let mut p = [zero, zero, zero];
        for (j, row) in self.rows.iter().enumerate() {
            let (st, ct) = f64x4::new([q[0][j], q[1][j], q[2][j], q[3][j]]).sin_cos();
            let (d, a, ca, sa) = (splat(row.d_m), splat(row.a_m), splat(row.cos_alpha), splat(row.sin_alpha));
            let x_new: [f64x4; 3] = std::array::from_fn(|k| x[k] * ct + y[k] * st);
            let u: [f64x4; 3] = std::array::from_fn(|k| y[k] * ct - x[k] * st);
            for k in 0..3 {
                p[k] += z[k] * d + x_new[k] * a;
            }
            let z_new: [f64x4; 3] = std::array::from_fn(|k| z[k] * ca - u[k] * sa);
            y = std::array::from_fn(|k| u[k] * ca + z[k] * sa);
            z = z_new;
            x = x_new;
        }
        let lanes = |v: [f64x4; 3]| v.map(|c| c.to_array());
        let base = self.base_in_hip_dh_m;
        let p_m = std::array::from_fn(|k| (p[k] + splat(base[k])).to_array());
        FootInHipX4 { axes: [lanes(x), lanes(y), lanes(z)], p_m }
    }

    /// The thesis' `A_C` (`A_CD` right, `A_CI` left): DH frame 6 in the hip DH frame (m).
    #[inline]
    pub fn foot_in_hip_dh(&self, q: &LegJoints) -> (Matrix3<f64>, Vector3<f64>) {
        let (r, p) = self.base_from_link6_dh(q);
        (r, p + self.base_in_hip_dh_m)
    }

    /// The foot frame in the hip frame, both in body convention (x forward, y left, z up).
    pub fn hip_from_foot(&self, q: &LegJoints) -> Isometry3<f64> {
        let (r, p) = self.foot_in_hip_dh(q);
        frames::dh_pose_to_body(&iso(&r, &p))
    }

    /// Every frame of the leg in the hip frame: the DH base, DH links 1–6 and the foot.
    pub fn frames(&self, q: &LegJoints) -> LegFrames {
        let hip_from_base = Isometry3::from_parts(
            Translation3::from(frames::body_from_dh() * self.base_in_hip_dh_m),
            frames::body_from_dh_quat(),
        );
        let mut r = Matrix3::identity();
        let mut p = Vector3::zeros();
        let hip_from_links = std::array::from_fn(|i| {
            let (ri, pi) = self.rows[i].transform(q[i]);
            p += r * pi;
            r *= ri;
            hip_from_base * iso(&r, &p)
        });
        let hip_from_foot = hip_from_links[LEG_JOINTS - 1]
            * Isometry3::from_parts(Translation3::identity(), frames::body_from_dh_quat().inverse());
        LegFrames { hip_from_base, hip_from_links, hip_from_foot }
    }
}

/// Four results of [`Leg::foot_in_hip_dh_x4`], lane `i` from configuration `i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootInHipX4 {
    /// The x, y and z axes of DH frame 6 (the rotation's columns), each `[component][lane]`.
    pub axes: [[[f64; 4]; 3]; 3],
    /// Its origin in the hip DH frame, metres, `[component][lane]`.
    pub p_m: [[f64; 4]; 3],
}

/// Every frame of one leg, in the hip frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegFrames {
    /// The DH base frame (thesis orientation).
    pub hip_from_base: Isometry3<f64>,
    /// DH link frames 1..=6 (index 0 is link 1).
    pub hip_from_links: [Isometry3<f64>; LEG_JOINTS],
    /// The foot frame (body convention, origin at the sole point).
    pub hip_from_foot: Isometry3<f64>,
}

pub(crate) fn iso(r: &Matrix3<f64>, p: &Vector3<f64>) -> Isometry3<f64> {
    // A product of exact rotations: the closed-form conversion, not the iterative projection.
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Isometry3::from_parts(Translation3::from(*p), rotation)
}

/// A validated robot description, ready for kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    description: RobotDescription,
    right: Leg,
    left: Leg,
    articulated: Vec<ArticulatedJoint>,
    /// Every mass of the description, its frame parsed once: `masses_in_hip` is called for
    /// every planned pose and every simulated frame.
    masses: Vec<PlacedMass>,
}

/// Where a frame that does not move with the legs sits in the hip frame, among `articulated`.
fn hip_from_upper_frame(articulated: &[ArticulatedJoint], frame: &str) -> Option<Isometry3<f64>> {
    if frame == frames::HIP {
        return Some(Isometry3::identity());
    }
    articulated.iter().find(|a| a.link_frame == frame).map(|a| a.hip_from_link_at_neutral)
}

/// A mass of the description where [`Robot::masses_in_hip`] finds it.
#[derive(Debug, Clone, PartialEq)]
struct PlacedMass {
    /// Its centre in its frame, metres.
    com_m: Vector3<f64>,
    mass_kg: f64,
    place: MassPlace,
}

/// The frame a mass moves with.
#[derive(Debug, Clone, PartialEq)]
enum MassPlace {
    /// Fixed in the hip frame (the hip, or an arm or head link at neutral).
    Hip(Isometry3<f64>),
    /// A leg's DH link 1..=6.
    Leg { side: Side, link: usize },
}

/// An arm or head joint with a place in the description ([`crate::description::JointLink`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ArticulatedJoint {
    /// The joint's (and servo's) name.
    pub name: String,
    /// Its link frame, `<joint>_link`.
    pub link_frame: String,
    /// The parent frame: `hip` or an earlier joint's link frame.
    pub parent: String,
    /// The joint's origin in the parent frame, metres.
    pub origin_in_parent_m: Vector3<f64>,
    /// The unit axis in the parent frame.
    pub axis: nalgebra::Unit<Vector3<f64>>,
    /// The neutral angle.
    pub neutral_rad: f64,
    /// The link frame in the hip frame with every arm and head joint at neutral.
    pub hip_from_link_at_neutral: Isometry3<f64>,
}

impl ArticulatedJoint {
    /// The link frame in the parent frame at `angle_rad`.
    pub fn parent_from_link(&self, angle_rad: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.origin_in_parent_m),
            UnitQuaternion::from_axis_angle(&self.axis, angle_rad),
        )
    }
}

impl Robot {
    /// Builds a robot from a description, validating it.
    pub fn new(description: RobotDescription) -> Result<Self, ModelError> {
        description.validate()?;
        let right = Leg::new(Side::Right, &description.legs.right);
        let left = Leg::new(Side::Left, &description.legs.left);
        let mut articulated: Vec<ArticulatedJoint> = Vec::new();
        for joint in &description.other_joints {
            let Some(link) = &joint.link else { continue };
            // Validation put every parent before its children.
            let hip_from_parent = articulated
                .iter()
                .find(|a| a.link_frame == link.parent)
                .map_or(Isometry3::identity(), |a| a.hip_from_link_at_neutral);
            let mut a = ArticulatedJoint {
                name: joint.name.clone(),
                link_frame: frames::joint_link_frame(&joint.name),
                parent: link.parent.clone(),
                origin_in_parent_m: frames::vec3(link.origin_in_parent_m),
                axis: nalgebra::Unit::new_normalize(frames::vec3(link.axis)),
                neutral_rad: joint.neutral_rad,
                hip_from_link_at_neutral: Isometry3::identity(),
            };
            a.hip_from_link_at_neutral = hip_from_parent * a.parent_from_link(joint.neutral_rad);
            articulated.push(a);
        }
        let masses = description
            .mass
            .links
            .iter()
            .map(|link| {
                let place = match MassFrame::parse(&link.frame) {
                    Some(MassFrame::LegLink { side, link }) => MassPlace::Leg { side, link },
                    Some(MassFrame::Hip | MassFrame::JointLink { .. }) | None => MassPlace::Hip(
                        hip_from_upper_frame(&articulated, &link.frame).unwrap_or_else(Isometry3::identity),
                    ),
                };
                PlacedMass { com_m: frames::vec3(link.com_m), mass_kg: link.mass_kg, place }
            })
            .collect();
        Ok(Robot { description, right, left, articulated, masses })
    }

    /// The arm and head joints that have a place, parents before children.
    pub fn articulated_joints(&self) -> &[ArticulatedJoint] {
        &self.articulated
    }

    /// Where a frame that does not move with the legs sits in the hip frame (arm and head
    /// links at neutral): the hip itself, or an articulated joint's link frame.
    pub fn hip_from_upper_frame(&self, frame: &str) -> Option<Isometry3<f64>> {
        hip_from_upper_frame(&self.articulated, frame)
    }

    /// Parses, validates and builds.
    pub fn from_json_str(json: &str) -> Result<Self, ModelError> {
        Self::new(RobotDescription::from_json_str(json)?)
    }

    /// The thesis' Kokone.
    pub fn kokone() -> Self {
        Self::new(RobotDescription::kokone()).unwrap_or_else(|e| unreachable!("built-in description: {e}"))
    }

    /// The description this robot was built from.
    pub fn description(&self) -> &RobotDescription {
        &self.description
    }

    /// One leg.
    pub fn leg(&self, side: Side) -> &Leg {
        match side {
            Side::Right => &self.right,
            Side::Left => &self.left,
        }
    }

    /// Height of the hip above flat feet in the neutral stance (Kokone: 0.218 m).
    pub fn neutral_hip_height_m(&self) -> f64 {
        let leg = self.leg(Side::Right);
        -leg.hip_from_foot(&leg.neutral()).translation.z
    }

    /// The standing hip: upright, `neutral_hip_height_m` above the world origin.
    pub fn standing_world_from_hip(&self) -> Isometry3<f64> {
        Isometry3::translation(0.0, 0.0, self.neutral_hip_height_m())
    }

    /// Every mass of the description in the hip frame, with its mass, for the given leg joints
    /// (arms and head at neutral).
    pub fn masses_in_hip(&self, right: &LegJoints, left: &LegJoints) -> Vec<(nalgebra::Point3<f64>, f64)> {
        let mut out = Vec::with_capacity(self.masses.len());
        self.for_each_mass_in_hip(right, left, |p, m| out.push((p, m)));
        out
    }

    /// [`masses_in_hip`](Self::masses_in_hip) without the vector.
    fn for_each_mass_in_hip(&self, right: &LegJoints, left: &LegJoints, mut f: impl FnMut(nalgebra::Point3<f64>, f64)) {
        let right_frames = self.right.frames(right);
        let left_frames = self.left.frames(left);
        for mass in &self.masses {
            let com = nalgebra::Point3::from(mass.com_m);
            let com_in_hip = match &mass.place {
                MassPlace::Hip(hip_from_frame) => hip_from_frame.transform_point(&com),
                MassPlace::Leg { side, link } => {
                    let frames = if *side == Side::Right { &right_frames } else { &left_frames };
                    frames.hip_from_links[link - 1].transform_point(&com)
                }
            };
            f(com_in_hip, mass.mass_kg);
        }
    }

    /// The first moment (Σ m·p, hip frame) and the total mass of every mass but those of the
    /// `side` leg: the part of the centre of mass that does not move with that leg's joints.
    pub(crate) fn moment_without_leg(&self, side: Side, other: &LegJoints) -> (Vector3<f64>, f64) {
        let (upper, upper_kg) = self.moment_of(|place| matches!(place, MassPlace::Hip(_)), None);
        let (leg, leg_kg) = self.leg_moment(side.other(), &self.leg(side.other()).frames(other));
        (upper + leg, upper_kg + leg_kg)
    }

    /// The first moment and the mass of the `side` leg's masses, its frames given.
    pub(crate) fn leg_moment(&self, side: Side, frames: &LegFrames) -> (Vector3<f64>, f64) {
        self.moment_of(|place| matches!(place, MassPlace::Leg { side: s, .. } if *s == side), Some(frames))
    }

    /// The first moment and the mass of the masses `included` picks; a leg's masses through
    /// `leg_frames` (only that leg's may be picked when it is given).
    fn moment_of(&self, included: impl Fn(&MassPlace) -> bool, leg_frames: Option<&LegFrames>) -> (Vector3<f64>, f64) {
        let mut moment = (Vector3::zeros(), 0.0);
        for mass in self.masses.iter().filter(|m| included(&m.place)) {
            let com = nalgebra::Point3::from(mass.com_m);
            let p = match (&mass.place, leg_frames) {
                (MassPlace::Hip(hip_from_frame), _) => hip_from_frame.transform_point(&com),
                (MassPlace::Leg { link, .. }, Some(frames)) => frames.hip_from_links[link - 1].transform_point(&com),
                (MassPlace::Leg { .. }, None) => continue,
            };
            moment.0 += p.coords * mass.mass_kg;
            moment.1 += mass.mass_kg;
        }
        moment
    }

    /// Centre of mass in the hip frame for the given leg joints (arms and head at neutral).
    pub fn centre_of_mass_in_hip(&self, right: &LegJoints, left: &LegJoints) -> Vector3<f64> {
        let mut weighted = Vector3::zeros();
        let mut total_kg = 0.0;
        self.for_each_mass_in_hip(right, left, |p, m| {
            weighted += p.coords * m;
            total_kg += m;
        });
        weighted / total_kg
    }
}
