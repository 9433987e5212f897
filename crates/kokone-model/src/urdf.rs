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

fn box_visual(centre: Vector3<f64>, size: Vector3<f64>, material: &str) -> String {
    format!(
        "<visual><origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/><geometry><box size=\"{} {} {}\"/></geometry><material name=\"{material}\"/></visual>",
        centre.x, centre.y, centre.z, size.x, size.y, size.z
    )
}

/// The URDF document of `robot`.
pub fn urdf(robot: &Robot) -> String {
    let d = robot.description();
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        s,
        "<!-- Written by kokone from the robot description {:?}. Frames: x forward, y left, z up. -->",
        d.name
    );
    let _ = writeln!(s, "<robot name=\"{}\">", d.name);
    let _ = writeln!(s, "  <material name=\"body\"><color rgba=\"0.75 0.75 0.8 1\"/></material>");
    let _ = writeln!(s, "  <material name=\"sole\"><color rgba=\"0.2 0.4 0.9 1\"/></material>");
    let _ = writeln!(
        s,
        "  <link name=\"{}\">{}{}</link>",
        frames::HIP,
        box_visual(Vector3::new(0.0, 0.0, 0.07), Vector3::new(0.05, 0.09, 0.14), "body"),
        inertial(robot, frames::HIP)
    );
    let thickness = 0.015;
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
        // Drawn as a bar to the next joint of the chain, if any, else from its masses' centre.
        let next = robot.articulated_joints().iter().find(|c| c.parent == joint.link_frame);
        let reach = next
            .map(|c| c.origin_in_parent_m)
            .or_else(|| robot.frame_mass(&joint.link_frame).map(|m| m.com_m * 2.0))
            .unwrap_or_else(Vector3::zeros);
        let size = reach.map(|v| if v.abs() > thickness { v.abs() } else { thickness * 1.5 });
        let _ = writeln!(
            s,
            "  <link name=\"{}\">{}{}</link>",
            joint.link_frame,
            box_visual(reach / 2.0, size, "body"),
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
            let fixed = Isometry3::from_parts(
                nalgebra::Translation3::new(row.a_m, 0.0, row.d_m),
                UnitQuaternion::from_euler_angles(row.alpha_rad, 0.0, 0.0),
            );
            let _ = writeln!(
                s,
                "  <joint name=\"{link}_dh\" type=\"fixed\"><parent link=\"{rotor}\"/><child link=\"{link}\"/>{}</joint>",
                origin(&fixed)
            );
            // The link's geometry: a bar from this frame's origin back to the previous one.
            let back = fixed.inverse().translation.vector;
            let size = back.map(|v| if v.abs() > 1e-9 { v.abs() } else { thickness });
            let _ = writeln!(
                s,
                "  <link name=\"{link}\">{}{}</link>",
                box_visual(back / 2.0, size, "body"),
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
        let sole = d.foot.sole_centre_in_foot_m;
        let _ = writeln!(
            s,
            "  <link name=\"{foot}\">{}</link>",
            box_visual(
                Vector3::new(sole[0], sole[1], 0.002),
                Vector3::new(d.foot.length_m, d.foot.width_m, 0.004),
                "sole"
            )
        );
    }
    let _ = writeln!(s, "</robot>");
    s
}
