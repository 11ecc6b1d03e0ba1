//! The robot model: `assets/nao.urdf` (embedded), parsed once and checked for the ten
//! controlled joints, the torso and the two feet with their sole colliders. Each world is
//! built from a clone of the parsed model.

use std::path::Path;

use rapier3d_urdf::{UrdfLoaderOptions, UrdfRobot};

use crate::sim::joints::JOINT_NAMES;
use crate::sim::SimError;

/// The embedded NAO model.
pub const NAO_URDF: &str = include_str!("../../assets/nao.urdf");

/// One controlled joint, as read from the URDF.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSpec {
    pub name: String,
    pub lower_rad: f64,
    pub upper_rad: f64,
    pub effort_nm: f64,
}

/// The parsed robot: rapier blueprints plus what the world needs to find its parts.
#[derive(Clone)]
pub struct RobotModel {
    pub(crate) urdf: UrdfRobot,
    /// Controlled joints in `JOINT_NAMES` order.
    pub joints: [JointSpec; 10],
    /// Index into `urdf.joints` of each controlled joint.
    pub(crate) joint_index: [usize; 10],
    /// Index into `urdf.links` of the torso, the left foot and the right foot.
    pub(crate) torso_link: usize,
    pub(crate) foot_links: [usize; 2],
    /// Link names, in `urdf.links` order (for recordings).
    pub link_names: Vec<String>,
    /// Total mass from the URDF inertials (kg).
    pub total_mass_kg: f64,
}

impl std::fmt::Debug for RobotModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotModel")
            .field("joints", &self.joints)
            .field("links", &self.link_names)
            .field("total_mass_kg", &self.total_mass_kg)
            .finish()
    }
}

impl RobotModel {
    /// The embedded NAO model.
    pub fn nao() -> Result<RobotModel, SimError> {
        Self::from_urdf_str(NAO_URDF, "<embedded assets/nao.urdf>")
    }

    pub fn from_urdf_str(text: &str, origin: &str) -> Result<RobotModel, SimError> {
        let fail = |message: String| SimError::Urdf {
            origin: origin.to_string(),
            message,
        };
        let options = UrdfLoaderOptions {
            create_colliders_from_collision_shapes: true,
            create_colliders_from_visual_shapes: false,
            apply_imported_mass_props: true,
            make_roots_fixed: false,
            squeeze_empty_fixed_links: false,
            rigid_body_blueprint: rapier3d::prelude::RigidBodyBuilder::dynamic().can_sleep(false),
            ..Default::default()
        };
        let robot = rapier3d_urdf::urdf_rs::read_from_string(text)
            .map_err(|e| fail(format!("not a valid URDF: {e}")))?;
        // The loader indexes links by name without checking: check first.
        for j in &robot.joints {
            for end in [&j.parent.link, &j.child.link] {
                if !robot.links.iter().any(|l| &l.name == end) {
                    return Err(fail(format!(
                        "joint {:?} names an unknown link {end:?}",
                        j.name
                    )));
                }
            }
        }
        let urdf = UrdfRobot::from_robot(&robot, options, Path::new("."));
        let link_name = |i: usize| robot.links[urdf.links[i].urdf_link_index].name.clone();
        let link_names: Vec<String> = (0..urdf.links.len()).map(link_name).collect();
        let find_link = |name: &str| {
            link_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| fail(format!("no link named {name:?}")))
        };
        let torso_link = find_link("torso")?;
        let foot_links = [find_link("LFoot")?, find_link("RFoot")?];
        for &f in &foot_links {
            if urdf.links[f].colliders.is_empty() {
                return Err(fail(format!(
                    "link {:?} has no collision shape (the sole)",
                    link_names[f]
                )));
            }
        }
        let mut joint_index = [0usize; 10];
        let mut joints: Vec<JointSpec> = Vec::with_capacity(10);
        for (k, name) in JOINT_NAMES.iter().enumerate() {
            let i = urdf
                .joints
                .iter()
                .position(|j| robot.joints[j.urdf_joint_index].name == *name)
                .ok_or_else(|| fail(format!("no joint named {name:?}")))?;
            let j = &robot.joints[urdf.joints[i].urdf_joint_index];
            if !matches!(j.joint_type, rapier3d_urdf::urdf_rs::JointType::Revolute) {
                return Err(fail(format!("joint {name:?} must be revolute")));
            }
            let (lower, upper, effort) = (j.limit.lower, j.limit.upper, j.limit.effort);
            if !(lower.is_finite() && upper.is_finite() && lower < upper && effort > 0.0) {
                return Err(fail(format!(
                    "joint {name:?} needs finite limits lower < upper and a positive effort"
                )));
            }
            joint_index[k] = i;
            joints.push(JointSpec {
                name: name.to_string(),
                lower_rad: lower,
                upper_rad: upper,
                effort_nm: effort,
            });
        }
        let total_mass_kg: f64 = robot.links.iter().map(|l| l.inertial.mass.value).sum();
        if total_mass_kg.is_nan() || total_mass_kg <= 0.0 {
            return Err(fail("the links have no mass".into()));
        }
        Ok(RobotModel {
            urdf,
            joints: joints.try_into().expect("ten joints"),
            joint_index,
            torso_link,
            foot_links,
            link_names,
            total_mass_kg,
        })
    }

    /// Clamps targets to the joint limits.
    pub fn clamp_to_limits(&self, q: &mut [f64; 10]) {
        for (v, j) in q.iter_mut().zip(&self.joints) {
            *v = v.clamp(j.lower_rad, j.upper_rad);
        }
    }
}
