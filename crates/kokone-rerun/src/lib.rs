//! Export of a Kokone recording to rerun's `.rrd`, so that a run can be looked at in the rerun
//! viewer. Only the `kokone` binary links this crate: the rerun crate is heavy to build.
//!
//! Timelines: `time` (seconds of the session, the MCAP log time), `pose` (the pose index) and,
//! for the GA, `generation` (within a pose and leg; restarts continue it).
//!
//! | entity | from | what |
//! |---|---|---|
//! | `world/hip/<side>_leg_base/…/<side>_foot` | `/tf` | every link frame, as a chain of `Transform3D` |
//! | `world/scene/robot`, `…/centre_of_mass`, `…/support_polygon`, `…/foot_targets` | `/scene` | legs (line strips), soles (boxes), CoM and its ground projection, support polygon, foot targets (points) |
//! | `world/targets/feet` | `/plan/targets` | the planned feet, to compare with the reached soles |
//! | `ga/pose_<k>/<leg>/best_fitness`, `…/mean_fitness` | `/ik/ga/generation` | scalar series |
//! | `joints/<joint>` | `/joint_states` | joint angles, degrees |
//! | `pulses/<joint>` | `/ssc32/command` | servo pulses, µs |
//! | `ssc32/commands`, `log`, `plan` | `/ssc32/command`, `/log`, `/plan/targets` | text logs |
//! | `world/sim/hip/…` | `/sim/tf` | the simulated robot's frames, beside the planned ones |
//! | `sim/tilt_deg`, `sim/max_torque_percent`, `sim/hip_m/{x,y,z}`, `world/sim_centre_of_pressure` | `/sim/state` | the simulated robot over time |
//! | `sim/verdict` | `/sim/verdict` | text log |
//! | `world/footsteps` | `/plan/footsteps` | a dynamic walk's footsteps, sole outlines (static) |
//! | `world/scene/footsteps`, `world/scene/zmp` | `/scene` | the footsteps, the reference ZMP and cart CoM paths; each tick's three ZMPs |
//! | `zmp/{x,y}_mm/{reference,cart,multibody,com}`, `zmp/multibody_margin_mm` | `/plan/zmp`, `/plan/com` | a dynamic walk's ZMPs and centre of mass over time |

use std::collections::BTreeMap;
use std::path::Path;

use kokone_log::foxglove::{FrameTransforms, JointStates, Log, SceneUpdate};
use kokone_log::messages::{GaGeneration, PlanCom, PlanFootsteps, PlanTarget, PlanZmp, Ssc32Command};
use kokone_log::{Recording, Topic};

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum RerunError {
    /// The rerun stream could not be created or written.
    #[error("rerun: {0}")]
    Rerun(String),
    /// A message could not be decoded.
    #[error(transparent)]
    Log(#[from] kokone_log::LogError),
}

fn rr<E: std::fmt::Display>(e: E) -> RerunError {
    RerunError::Rerun(e.to_string())
}

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ExportReport {
    /// Messages converted, per topic.
    pub messages: BTreeMap<String, usize>,
}

fn color(c: &kokone_log::foxglove::Color) -> rerun::Color {
    let b = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    rerun::Color::from_unmultiplied_rgba(b(c.r), b(c.g), b(c.b), b(c.a))
}

fn v3(v: &kokone_log::foxglove::Vector3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Writes `rec` as an `.rrd` file at `path`.
pub fn export(rec: &Recording, path: &Path) -> Result<ExportReport, RerunError> {
    let stream = rerun::RecordingStreamBuilder::new("kokone").save(path).map_err(rr)?;
    let mut report = ExportReport::default();
    let t0 = rec.messages.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
    stream.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP()).map_err(rr)?;
    // The frame tree from the first /tf: child → parent.
    let mut parents: BTreeMap<String, String> = BTreeMap::new();
    let mut pose_of_time: BTreeMap<u64, i64> = BTreeMap::new();
    for m in rec.on(Topic::PlanTargets) {
        let t: PlanTarget = m.decode()?;
        pose_of_time.insert(m.log_time_ns, i64::from(t.pose_index));
    }
    let pose_at = |ns: u64| pose_of_time.range(..=ns).next_back().map_or(0, |(_, p)| *p);
    let mut generation_counter: BTreeMap<(u32, String), i64> = BTreeMap::new();
    for m in &rec.messages {
        let Some(topic) = m.kokone_topic() else { continue };
        stream.set_duration_secs("time", (m.log_time_ns.saturating_sub(t0)) as f64 / 1e9);
        stream.set_time_sequence("pose", pose_at(m.log_time_ns));
        let mut converted = true;
        match topic {
            Topic::Tf | Topic::SimTf => {
                let tf: FrameTransforms = m.decode()?;
                for t in &tf.transforms {
                    parents.entry(t.child_frame_id.clone()).or_insert_with(|| t.parent_frame_id.clone());
                }
                for t in &tf.transforms {
                    let mut chain = vec![t.child_frame_id.clone()];
                    let mut at = t.child_frame_id.clone();
                    while let Some(p) = parents.get(&at) {
                        chain.push(p.clone());
                        at = p.clone();
                        if chain.len() > 64 {
                            break;
                        }
                    }
                    chain.reverse();
                    let entity = chain.join("/");
                    let q = rerun::Quaternion::from_xyzw([
                        t.rotation.x as f32,
                        t.rotation.y as f32,
                        t.rotation.z as f32,
                        t.rotation.w as f32,
                    ]);
                    stream
                        .log(entity, &rerun::Transform3D::from_translation_rotation(v3(&t.translation), q))
                        .map_err(rr)?;
                }
            }
            Topic::Scene => {
                let scene: SceneUpdate = m.decode()?;
                for e in &scene.entities {
                    let base = format!("world/scene/{}", e.id);
                    if !e.lines.is_empty() {
                        let strips: Vec<Vec<[f32; 3]>> = e
                            .lines
                            .iter()
                            .map(|l| {
                                let mut pts: Vec<[f32; 3]> = l.points.iter().map(v3).collect();
                                if l.line_type == 1 && !pts.is_empty() {
                                    pts.push(pts[0]);
                                }
                                pts
                            })
                            .collect();
                        let colors: Vec<rerun::Color> = e.lines.iter().map(|l| color(&l.color)).collect();
                        let radii: Vec<f32> = e.lines.iter().map(|l| (l.thickness / 2.0) as f32).collect();
                        stream
                            .log(
                                format!("{base}/lines"),
                                &rerun::LineStrips3D::new(strips).with_colors(colors).with_radii(radii),
                            )
                            .map_err(rr)?;
                    }
                    if !e.cubes.is_empty() {
                        let centres: Vec<[f32; 3]> = e.cubes.iter().map(|c| v3(&c.pose.position)).collect();
                        let sizes: Vec<[f32; 3]> = e.cubes.iter().map(|c| v3(&c.size)).collect();
                        let quats: Vec<rerun::Quaternion> = e
                            .cubes
                            .iter()
                            .map(|c| {
                                let o = &c.pose.orientation;
                                rerun::Quaternion::from_xyzw([o.x as f32, o.y as f32, o.z as f32, o.w as f32])
                            })
                            .collect();
                        stream
                            .log(
                                format!("{base}/boxes"),
                                &rerun::Boxes3D::from_centers_and_sizes(centres, sizes)
                                    .with_quaternions(quats)
                                    .with_colors(e.cubes.iter().map(|c| color(&c.color))),
                            )
                            .map_err(rr)?;
                    }
                    if !e.spheres.is_empty() {
                        stream
                            .log(
                                format!("{base}/points"),
                                &rerun::Points3D::new(e.spheres.iter().map(|s| v3(&s.pose.position)))
                                    .with_radii(e.spheres.iter().map(|s| (s.size.x / 2.0) as f32))
                                    .with_colors(e.spheres.iter().map(|s| color(&s.color))),
                            )
                            .map_err(rr)?;
                    }
                }
            }
            Topic::PlanTargets => {
                let t: PlanTarget = m.decode()?;
                let p = |q: &kokone_model::frames::PoseJson| {
                    [q.position.x as f32, q.position.y as f32, q.position.z as f32]
                };
                stream
                    .log(
                        "world/targets/feet",
                        &rerun::Points3D::new([p(&t.right_foot), p(&t.left_foot)])
                            .with_radii([0.004f32, 0.004])
                            .with_labels(["right foot target", "left foot target"]),
                    )
                    .map_err(rr)?;
                stream
                    .log(
                        "plan",
                        &rerun::TextLog::new(format!(
                            "pose {} {} ({} support), margin {:.1} mm",
                            t.pose_index,
                            t.phase,
                            t.support,
                            t.stability_margin_m * 1000.0
                        )),
                    )
                    .map_err(rr)?;
                stream
                    .log("stability/margin_mm", &rerun::Scalars::single(t.stability_margin_m * 1000.0))
                    .map_err(rr)?;
            }
            Topic::GaGeneration => {
                let g: GaGeneration = m.decode()?;
                let n = generation_counter.entry((g.pose_index, g.leg.to_string())).or_insert(0);
                stream.set_time_sequence("generation", *n);
                *n += 1;
                let base = format!("ga/pose_{:03}/{}", g.pose_index, g.leg);
                stream.log(format!("{base}/best_fitness"), &rerun::Scalars::single(g.best_fitness)).map_err(rr)?;
                stream.log(format!("{base}/mean_fitness"), &rerun::Scalars::single(g.mean_fitness)).map_err(rr)?;
                stream.reset_time();
            }
            Topic::JointStates => {
                let j: JointStates = m.decode()?;
                for joint in &j.joints {
                    stream
                        .log(format!("joints/{}", joint.name), &rerun::Scalars::single(joint.position.to_degrees()))
                        .map_err(rr)?;
                }
            }
            Topic::Ssc32Command => {
                let c: Ssc32Command = m.decode()?;
                for s in &c.servos {
                    stream
                        .log(format!("pulses/{}", s.joint), &rerun::Scalars::single(f64::from(s.pulse_width_us)))
                        .map_err(rr)?;
                }
                stream.log("ssc32/commands", &rerun::TextLog::new(c.ascii.trim_end().to_string())).map_err(rr)?;
            }
            Topic::Log => {
                let l: Log = m.decode()?;
                let level = match l.level {
                    4 | 5 => rerun::TextLogLevel::ERROR,
                    3 => rerun::TextLogLevel::WARN,
                    _ => rerun::TextLogLevel::INFO,
                };
                stream.log("log", &rerun::TextLog::new(l.message).with_level(level)).map_err(rr)?;
            }
            Topic::SimState => {
                let state: serde_json::Value = m.decode()?;
                let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
                stream
                    .log("sim/tilt_deg", &rerun::Scalars::single(num(&state["tilt_rad"]).to_degrees()))
                    .map_err(rr)?;
                let top = state["torque_ratio"].as_array().map_or(0.0, |a| a.iter().map(num).fold(0.0, f64::max));
                stream.log("sim/max_torque_percent", &rerun::Scalars::single(100.0 * top)).map_err(rr)?;
                for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                    let v = num(&state["hip_position_m"][k]);
                    stream.log(format!("sim/hip_m/{axis}"), &rerun::Scalars::single(v)).map_err(rr)?;
                }
                if let Some(cop) = state["centre_of_pressure_m"].as_array() {
                    let p = [num(&cop[0]) as f32, num(&cop[1]) as f32, 0.0];
                    stream
                        .log("world/sim_centre_of_pressure", &rerun::Points3D::new([p]).with_radii([0.004]))
                        .map_err(rr)?;
                }
            }
            Topic::PlanFootsteps => {
                let f: PlanFootsteps = m.decode()?;
                let strips: Vec<Vec<[f32; 3]>> = f
                    .footsteps
                    .iter()
                    .map(|s| {
                        let mut ring: Vec<[f32; 3]> =
                            s.sole_polygon_m.iter().map(|p| [p[0] as f32, p[1] as f32, 0.0]).collect();
                        ring.extend(ring.first().copied());
                        ring
                    })
                    .collect();
                let labels =
                    f.footsteps.iter().map(|s| format!("step {} {} at {:.2} s", s.index, s.side, s.down_from_s));
                stream
                    .log_static("world/footsteps", &rerun::LineStrips3D::new(strips).with_labels(labels))
                    .map_err(rr)?;
            }
            Topic::PlanZmp => {
                let z: PlanZmp = m.decode()?;
                for (name, p) in [("reference", z.reference_m), ("cart", z.cart_m), ("multibody", z.multibody_m)] {
                    for (k, axis) in ["x", "y"].iter().enumerate() {
                        stream
                            .log(format!("zmp/{axis}_mm/{name}"), &rerun::Scalars::single(1000.0 * p[k]))
                            .map_err(rr)?;
                    }
                }
                stream
                    .log("zmp/multibody_margin_mm", &rerun::Scalars::single(1000.0 * z.multibody_margin_m))
                    .map_err(rr)?;
            }
            Topic::PlanCom => {
                let c: PlanCom = m.decode()?;
                for (k, axis) in ["x", "y"].iter().enumerate() {
                    stream
                        .log(format!("zmp/{axis}_mm/com"), &rerun::Scalars::single(1000.0 * c.cart_m[k]))
                        .map_err(rr)?;
                }
            }
            Topic::SimVerdict => {
                let v: serde_json::Value = m.decode()?;
                let text = if v["fell"] == true {
                    format!("simulated robot FELL at {:.2} s", v["fell_at_s"].as_f64().unwrap_or(f64::NAN))
                } else {
                    format!(
                        "simulated robot stood; largest tilt {:.1}°",
                        v["max_tilt_rad"].as_f64().unwrap_or(0.0).to_degrees()
                    )
                };
                let level = if v["fell"] == true { rerun::TextLogLevel::ERROR } else { rerun::TextLogLevel::INFO };
                stream.log("sim/verdict", &rerun::TextLog::new(text).with_level(level)).map_err(rr)?;
            }
            _ => converted = false,
        }
        if converted {
            *report.messages.entry(m.topic.clone()).or_default() += 1;
        }
    }
    stream.flush_blocking().map_err(rr)?;
    Ok(report)
}
