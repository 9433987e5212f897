//! A URDF of the robot's legs, with the same link names as the `/tf` frames and the same joint
//! names as `/joint_states`, so that a URDF viewer (Foxglove's 3D panel) can draw and animate a
//! recording.
//!
//! A DH step `Rot(z,θ)·Trans(z,d)·Trans(x,a)·Rot(x,α)` turns before it moves, while a URDF joint
//! moves (its origin) before it turns (its axis). Each DH step is therefore two URDF joints: the
//! revolute one, about z, into a link `<side>_leg_link<i>_rotor`; then a fixed one,
//! `Trans(a, 0, d)·Rot(x, α)`, into `<side>_leg_link<i>`, which is exactly DH frame i. Arm and head
//! joints with a place in the description are revolute joints from their parent into
//! `<joint>_link`, a bar of the description's next joint offset (or a servo-sized box).

use std::fmt::Write;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use crate::frames::{self, Side};
use crate::robot::Robot;

fn origin(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector;
    let (r, pi, y) = p.rotation.euler_angles();
    format!("<origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>", t.x, t.y, t.z, r, pi, y)
}

fn inertial(robot: &Robot, frame: &str) -> String {
    // The masses of the description, the inertias the simulator uses (`Robot::frame_mass`).
    let Some(m) = robot.frame_mass(frame) else { return String::new() };
    let (com, [ixx, iyy, izz], mass) = (m.com_m, m.inertia_kg_m2, m.mass_kg);
    format!(
        "<inertial><origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/><mass value=\"{mass}\"/><inertia ixx=\"{ixx}\" ixy=\"0\" ixz=\"0\" iyy=\"{iyy}\" iyz=\"0\" izz=\"{izz}\"/></inertial>",
        com.x, com.y, com.z
    )
}

/// What a link's visual is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// The body: grey, as the servos and brackets.
    Body,
    /// A sole: blue.
    Sole,
}

impl Material {
    /// The URDF's name of the material.
    pub fn name(self) -> &'static str {
        match self {
            Material::Body => "body",
            Material::Sole => "sole",
        }
    }

    /// Its colour, red, green, blue and alpha in 0–1.
    pub fn rgba(self) -> [f64; 4] {
        match self {
            Material::Body => [0.75, 0.75, 0.8, 1.0],
            Material::Sole => [0.2, 0.4, 0.9, 1.0],
        }
    }
}

/// One link's visual: a box, axis-aligned in the link's frame. The URDF's `<visual>` elements
/// are these, so a viewer that draws them without reading the URDF (rerun) draws the same robot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkVisual {
    /// The link (a `/tf` frame name).
    pub link: String,
    /// The box's centre in the link's frame.
    pub centre_in_link_m: Vector3<f64>,
    /// Its edge lengths along the link's x, y, z.
    pub size_m: Vector3<f64>,
    /// What it is made of.
    pub material: Material,
}

/// The thickness of a bar drawn for a link.
const BAR_M: f64 = 0.015;

/// Every link's visual: the hip as a block, each leg and arm or head link as a bar to the next
/// joint, each foot as its sole.
pub fn visuals(robot: &Robot) -> Vec<LinkVisual> {
    let d = robot.description();
    let body = |link: String, centre: Vector3<f64>, size: Vector3<f64>| LinkVisual {
        link,
        centre_in_link_m: centre,
        size_m: size,
        material: Material::Body,
    };
    let mut out = vec![body(frames::HIP.to_string(), Vector3::new(0.0, 0.0, 0.07), Vector3::new(0.05, 0.09, 0.14))];
    for joint in robot.articulated_joints() {
        // Drawn as a bar to the next joint of the chain, if any, else from its masses' centre.
        let next = robot.articulated_joints().iter().find(|c| c.parent == joint.link_frame);
        let reach = next
            .map(|c| c.origin_in_parent_m)
            .or_else(|| robot.frame_mass(&joint.link_frame).map(|m| m.com_m * 2.0))
            .unwrap_or_else(Vector3::zeros);
        let size = reach.map(|v| if v.abs() > BAR_M { v.abs() } else { BAR_M * 1.5 });
        out.push(body(joint.link_frame.clone(), reach / 2.0, size));
    }
    for side in Side::BOTH {
        for (i, row) in robot.leg(side).dh.iter().enumerate() {
            // A bar from this DH frame's origin back to the previous one.
            let back = dh_fixed(row).inverse().translation.vector;
            let size = back.map(|v| if v.abs() > 1e-9 { v.abs() } else { BAR_M });
            out.push(body(frames::leg_link_frame(side, i + 1), back / 2.0, size));
        }
        let sole = d.foot.sole_centre_in_foot_m;
        out.push(LinkVisual {
            link: frames::foot_frame(side),
            centre_in_link_m: Vector3::new(sole[0], sole[1], 0.002),
            size_m: Vector3::new(d.foot.length_m, d.foot.width_m, 0.004),
            material: Material::Sole,
        });
    }
    out
}

/// The fixed part of a DH step, `Trans(a, 0, d)·Rot(x, α)`.
fn dh_fixed(row: &crate::description::DhRow) -> Isometry3<f64> {
    Isometry3::from_parts(
        nalgebra::Translation3::new(row.a_m, 0.0, row.d_m),
        UnitQuaternion::from_euler_angles(row.alpha_rad, 0.0, 0.0),
    )
}

/// The `<visual>` element of `link`'s visual, if it has one.
fn visual_element(visuals: &[LinkVisual], link: &str) -> String {
    visuals.iter().find(|v| v.link == link).map_or(String::new(), |v| {
        let (c, s) = (v.centre_in_link_m, v.size_m);
        format!(
            "<visual><origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/><geometry><box size=\"{} {} {}\"/></geometry><material name=\"{}\"/></visual>",
            c.x,
            c.y,
            c.z,
            s.x,
            s.y,
            s.z,
            v.material.name()
        )
    })
}

/// The URDF document of `robot`.
pub fn urdf(robot: &Robot) -> String {
    let d = robot.description();
    let visuals = visuals(robot);
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        s,
        "<!-- Written by kokone from the robot description {:?}. Frames: x forward, y left, z up. -->",
        d.name
    );
    let _ = writeln!(s, "<robot name=\"{}\">", d.name);
    for m in [Material::Body, Material::Sole] {
        let [r, g, b, a] = m.rgba();
        let _ = writeln!(s, "  <material name=\"{}\"><color rgba=\"{r} {g} {b} {a}\"/></material>", m.name());
    }
    let _ = writeln!(
        s,
        "  <link name=\"{}\">{}{}</link>",
        frames::HIP,
        visual_element(&visuals, frames::HIP),
        inertial(robot, frames::HIP)
    );
    for joint in robot.articulated_joints() {
        let spec = d.other_joints.iter().find(|j| j.name == joint.name);
        let (min_rad, max_rad) = spec.map_or((0.0, 0.0), |j| (j.min_rad, j.max_rad));
        let _ = writeln!(
            s,
            "  <joint name=\"{}\" type=\"revolute\"><parent link=\"{}\"/><child link=\"{}\"/>{}<axis xyz=\"{} {} {}\"/><limit lower=\"{min_rad}\" upper=\"{max_rad}\" effort=\"{}\" velocity=\"{}\"/></joint>",
            joint.name,
            joint.parent,
            joint.link_frame,
            origin(&Isometry3::translation(
                joint.origin_in_parent_m.x,
                joint.origin_in_parent_m.y,
                joint.origin_in_parent_m.z
            )),
            joint.axis.x,
            joint.axis.y,
            joint.axis.z,
            d.servo_model.stall_torque_n_m.unwrap_or(0.4),
            d.servo_model.speed_rad_per_s
        );
        let _ = writeln!(
            s,
            "  <link name=\"{}\">{}{}</link>",
            joint.link_frame,
            visual_element(&visuals, &joint.link_frame),
            inertial(robot, &joint.link_frame)
        );
    }
    for side in Side::BOTH {
        let leg = robot.leg(side);
        let f = leg.frames(&leg.neutral());
        let base = frames::leg_base_frame(side);
        let _ = writeln!(s, "  <link name=\"{base}\"/>");
        let _ = writeln!(
            s,
            "  <joint name=\"{base}_fixed\" type=\"fixed\"><parent link=\"{}\"/><child link=\"{base}\"/>{}</joint>",
            frames::HIP,
            origin(&f.hip_from_base)
        );
        let mut parent = base;
        for (i, (row, joint)) in leg.dh.iter().zip(&leg.joints).enumerate() {
            let link = frames::leg_link_frame(side, i + 1);
            let rotor = format!("{link}_rotor");
            let _ = writeln!(s, "  <link name=\"{rotor}\"/>");
            let _ = writeln!(
                s,
                "  <joint name=\"{}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"{rotor}\"/><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/><axis xyz=\"0 0 1\"/><limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/></joint>",
                joint.name,
                joint.min_rad,
                joint.max_rad,
                d.servo_model.stall_torque_n_m.unwrap_or(0.4),
                d.servo_model.speed_rad_per_s
            );
            let fixed = dh_fixed(row);
            let _ = writeln!(
                s,
                "  <joint name=\"{link}_dh\" type=\"fixed\"><parent link=\"{rotor}\"/><child link=\"{link}\"/>{}</joint>",
                origin(&fixed)
            );
            let _ = writeln!(
                s,
                "  <link name=\"{link}\">{}{}</link>",
                visual_element(&visuals, &link),
                inertial(robot, &link)
            );
            parent = link;
        }
        let foot = frames::foot_frame(side);
        let last = f.hip_from_links[5];
        let _ = writeln!(
            s,
            "  <joint name=\"{foot}_fixed\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"{foot}\"/>{}</joint>",
            origin(&(last.inverse() * f.hip_from_foot))
        );
        let _ = writeln!(s, "  <link name=\"{foot}\">{}</link>", visual_element(&visuals, &foot));
    }
    let _ = writeln!(s, "</robot>");
    s
}
