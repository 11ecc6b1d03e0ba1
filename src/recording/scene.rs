//! The `/scene` topic: one `foxglove.SceneUpdate` per control step that draws the robot,
//! the platform, the support foot's CoP and the FSR forces, each entity attached to a
//! frame of `/tf` (`frame_locked`), so that the 3D panel moves them with the frames.
//!
//! Entities (15 for the NAO model, see [`SceneModel::entity_count`]):
//! - `link/<name>`, one per URDF link, in the link's frame: its visual geometry (boxes,
//!   cylinders, spheres; a capsule as a cylinder with two spheres; meshes are skipped, the
//!   project ships none). A link without visual geometry (the hip and ankle-pitch links
//!   are joint housings a few centimetres long) is drawn as a small sphere at its origin,
//!   so that every link is visible and named.
//! - `platform`, in the `platform` frame (the box's centre): a box of the platform's size.
//! - `cop`, in the support foot's frame, on the sole plane: the measured CoP (red sphere)
//!   and the desired CoP (green sphere).
//! - `fsr/LFoot`, `fsr/RFoot`, in each foot's frame: one upward arrow per FSR from the
//!   sensor's position on the sole, [`FORCE_SCALE_M_PER_N`] long per newton.
//!
//! The whole scene is sent at every step rather than once: a player that seeks in a
//! recording only sees the messages after the seek point.

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, KeyValuePair, Pose, Quaternion,
    SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use nalgebra::UnitQuaternion;
use rapier3d_urdf::urdf_rs;

use crate::sim::config::SimConfig;
use crate::sim::cop::fsr_positions;
use crate::sim::kinematics::SOLE_HEIGHT_M;
use crate::sim::model::NAO_URDF;
use crate::task::{Foot, StepInfo};

/// Length of an FSR arrow per newton of reading (m/N): the robot's weight (about 50 N) on
/// one sensor draws a 20 cm arrow.
pub const FORCE_SCALE_M_PER_N: f64 = 0.004;
/// Diameter of the CoP spheres (m).
const COP_DIAMETER_M: f64 = 0.015;
/// Diameter of the sphere drawn for a link without visual geometry (m).
const JOINT_MARKER_DIAMETER_M: f64 = 0.03;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("robot model {origin}: {message}")]
    Urdf { origin: String, message: String },
}

/// A primitive of a link's visual geometry, posed in the link frame.
#[derive(Debug, Clone)]
enum Shape {
    Cube {
        pose: Pose,
        size: [f64; 3],
    },
    Cylinder {
        pose: Pose,
        radius: f64,
        length: f64,
    },
    Sphere {
        pose: Pose,
        radius: f64,
    },
}

/// What the scene draws that does not change during an episode: each link's geometry and
/// the platform's size.
#[derive(Debug, Clone)]
pub struct SceneModel {
    /// (link name, shapes), in URDF order.
    links: Vec<(String, Vec<Shape>)>,
    /// Platform length, width, thickness (m).
    platform_size_m: [f64; 3],
}

fn vector(v: [f64; 3]) -> Option<Vector3> {
    Some(Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    })
}

fn pose(position: [f64; 3], q: [f64; 4]) -> Option<Pose> {
    Some(Pose {
        position: vector(position),
        orientation: Some(Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        }),
    })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// A URDF origin (xyz, fixed-axis roll-pitch-yaw) as a pose.
fn urdf_pose(origin: &urdf_rs::Pose) -> Pose {
    let [r, p, y] = *origin.rpy;
    let q = UnitQuaternion::from_euler_angles(r, p, y);
    Pose {
        position: vector(*origin.xyz),
        orientation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

/// The pose `offset_z` along `base`'s z axis.
fn shifted_z(base: &Pose, offset_z: f64) -> Pose {
    let p = base.position.unwrap_or_default();
    let o = base.orientation.unwrap_or(Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    });
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o.w, o.x, o.y, o.z));
    let d = q * nalgebra::Vector3::new(0.0, 0.0, offset_z);
    Pose {
        position: vector([p.x + d.x, p.y + d.y, p.z + d.z]),
        orientation: Some(o),
    }
}

impl SceneModel {
    /// The geometry of the embedded NAO and the platform of `sim`.
    pub fn load(sim: &SimConfig) -> Result<SceneModel, SceneError> {
        Self::from_urdf_str(NAO_URDF, "<embedded assets/nao.urdf>", sim)
    }

    pub fn from_urdf_str(
        text: &str,
        origin: &str,
        sim: &SimConfig,
    ) -> Result<SceneModel, SceneError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| SceneError::Urdf {
            origin: origin.to_string(),
            message: format!("not a valid URDF: {e}"),
        })?;
        let links = robot
            .links
            .iter()
            .map(|link| {
                let mut shapes = Vec::new();
                for visual in &link.visual {
                    let pose = urdf_pose(&visual.origin);
                    match &visual.geometry {
                        urdf_rs::Geometry::Box { size } => {
                            shapes.push(Shape::Cube { pose, size: **size })
                        }
                        urdf_rs::Geometry::Cylinder { radius, length } => {
                            shapes.push(Shape::Cylinder {
                                pose,
                                radius: *radius,
                                length: *length,
                            })
                        }
                        urdf_rs::Geometry::Sphere { radius } => shapes.push(Shape::Sphere {
                            pose,
                            radius: *radius,
                        }),
                        urdf_rs::Geometry::Capsule { radius, length } => {
                            for end in [-0.5, 0.5] {
                                shapes.push(Shape::Sphere {
                                    pose: shifted_z(&pose, end * length),
                                    radius: *radius,
                                });
                            }
                            shapes.push(Shape::Cylinder {
                                pose,
                                radius: *radius,
                                length: *length,
                            });
                        }
                        urdf_rs::Geometry::Mesh { .. } => {}
                    }
                }
                if shapes.is_empty() {
                    shapes.push(Shape::Sphere {
                        pose: Pose {
                            position: vector([0.0; 3]),
                            orientation: Some(Quaternion {
                                x: 0.0,
                                y: 0.0,
                                z: 0.0,
                                w: 1.0,
                            }),
                        },
                        radius: JOINT_MARKER_DIAMETER_M / 2.0,
                    });
                }
                (link.name.clone(), shapes)
            })
            .collect();
        Ok(SceneModel {
            links,
            platform_size_m: [
                sim.platform_length_m,
                sim.platform_width_m,
                sim.platform_thickness_m,
            ],
        })
    }

    /// Link names, in URDF order.
    pub fn link_names(&self) -> impl Iterator<Item = &str> {
        self.links.iter().map(|(name, _)| name.as_str())
    }

    /// Entities per `/scene` message: the links, the platform, the CoP, two feet's FSRs.
    pub fn entity_count(&self) -> usize {
        self.links.len() + 4
    }

    /// The scene at one step: `fsr_n` are the readings as the sensors report them (N;
    /// left, right; negative noise is drawn as zero).
    pub fn update(&self, info: &StepInfo, fsr_n: &[[f64; 4]; 2]) -> SceneUpdate {
        let stamp = timestamp(info.time_s);
        let entity = |id: String, frame: &str| SceneEntity {
            timestamp: Some(stamp),
            frame_id: frame.to_string(),
            id,
            frame_locked: true,
            ..Default::default()
        };
        let mut entities = Vec::with_capacity(self.entity_count());
        let body = color(0.75, 0.78, 0.85, 1.0);
        for (name, shapes) in &self.links {
            let mut e = entity(format!("link/{name}"), name);
            for shape in shapes {
                match shape {
                    Shape::Cube { pose, size } => e.cubes.push(CubePrimitive {
                        pose: Some(*pose),
                        size: vector(*size),
                        color: body,
                    }),
                    Shape::Cylinder {
                        pose,
                        radius,
                        length,
                    } => e.cylinders.push(CylinderPrimitive {
                        pose: Some(*pose),
                        size: vector([2.0 * radius, 2.0 * radius, *length]),
                        bottom_scale: 1.0,
                        top_scale: 1.0,
                        color: body,
                    }),
                    Shape::Sphere { pose, radius } => e.spheres.push(SpherePrimitive {
                        pose: Some(*pose),
                        size: vector([2.0 * radius; 3]),
                        color: color(0.45, 0.48, 0.55, 1.0),
                    }),
                }
            }
            entities.push(e);
        }
        let mut platform = entity("platform".into(), "platform");
        platform.cubes.push(CubePrimitive {
            pose: pose([0.0; 3], [0.0, 0.0, 0.0, 1.0]),
            size: vector(self.platform_size_m),
            color: color(0.55, 0.42, 0.30, 1.0),
        });
        entities.push(platform);

        let sole_z = -SOLE_HEIGHT_M;
        let support = foot_frame(info.support_foot);
        let mut cop = entity("cop".into(), support);
        let sphere = |xy: [f64; 2], c: Option<Color>| SpherePrimitive {
            // Slightly above the sole so that the spheres are not hidden in the platform.
            pose: pose(
                [xy[0], xy[1], sole_z + COP_DIAMETER_M / 2.0],
                [0.0, 0.0, 0.0, 1.0],
            ),
            size: vector([COP_DIAMETER_M; 3]),
            color: c,
        };
        cop.spheres
            .push(sphere(info.measured_cop_m, color(0.9, 0.1, 0.1, 1.0)));
        cop.spheres
            .push(sphere(info.desired_cop_m, color(0.1, 0.8, 0.2, 1.0)));
        cop.metadata.push(KeyValuePair {
            key: "error_m".into(),
            value: format!("{:.4}", info.cop_error_m),
        });
        entities.push(cop);

        // Identity orientation points an arrow along +x; a quarter turn about y points it
        // up the foot's z axis.
        let up = [
            0.0,
            -std::f64::consts::FRAC_1_SQRT_2,
            0.0,
            std::f64::consts::FRAC_1_SQRT_2,
        ];
        for (f, foot) in [Foot::Left, Foot::Right].into_iter().enumerate() {
            let frame = foot_frame(foot);
            let mut e = entity(format!("fsr/{frame}"), frame);
            for (position, &reading) in fsr_positions(foot).iter().zip(&fsr_n[f]) {
                let length = FORCE_SCALE_M_PER_N * reading.max(0.0);
                let head = length.min(0.02);
                e.arrows.push(ArrowPrimitive {
                    pose: pose([position[0], position[1], sole_z], up),
                    shaft_length: length - head,
                    shaft_diameter: 0.006,
                    head_length: head,
                    head_diameter: 0.012,
                    color: color(1.0, 0.65, 0.0, 1.0),
                });
            }
            entities.push(e);
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }
}

/// The frame (link) of a foot.
pub fn foot_frame(foot: Foot) -> &'static str {
    match foot {
        Foot::Left => "LFoot",
        Foot::Right => "RFoot",
    }
}

/// Simulated time (s since reset) as a Foxglove timestamp.
pub fn timestamp(time_s: f64) -> Timestamp {
    let ns = time_ns(time_s);
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// Simulated time (s) in whole nanoseconds, the MCAP log time.
pub fn time_ns(time_s: f64) -> u64 {
    (time_s.max(0.0) * 1e9).round() as u64
}
