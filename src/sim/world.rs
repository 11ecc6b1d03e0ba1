//! The physics world: the robot as a rapier multibody on a kinematic platform, stepped at
//! the physics rate. Owns the servos (force-based joint motors with torque limits), the
//! platform's motion (its pose set every physics step, so contacts see its velocity), the
//! raw sensor readings (FSRs from the sole contact points, joint encoders) and fall
//! detection. Everything here is noise-free; `sim::sensors` adds the noise.

use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::prelude::*;
use rapier3d_urdf::UrdfMultibodyOptions;

use crate::sim::config::SimConfig;
use crate::sim::cop;
use crate::sim::joints::Foot;
use crate::sim::kinematics::SOLE_HEIGHT_M;
use crate::sim::model::RobotModel;
use crate::sim::{PlatformSpec, SimError};

/// Why the robot is considered fallen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FallReason {
    /// The torso tilted past `sim.fall_tilt_deg` from vertical.
    Tilt,
    /// The torso dropped below `sim.fall_height_m` above the platform.
    Height,
    /// The torso left the platform's footprint.
    OffPlatform,
}

/// A pose in f64: translation and rotation matrix (rows).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose64 {
    pub translation: [f64; 3],
    /// Unit quaternion (x, y, z, w).
    pub quaternion: [f64; 4],
}

fn pose64(p: &Pose) -> Pose64 {
    let q = p.rotation;
    Pose64 {
        translation: [
            p.translation.x as f64,
            p.translation.y as f64,
            p.translation.z as f64,
        ],
        quaternion: [q.x as f64, q.y as f64, q.z as f64, q.w as f64],
    }
}

/// The simulated robot on its platform.
pub struct World {
    phys: PhysicsWorld,
    platform_body: RigidBodyHandle,
    torso_body: RigidBodyHandle,
    foot_bodies: [RigidBodyHandle; 2],
    foot_colliders: [ColliderHandle; 2],
    link_bodies: Vec<RigidBodyHandle>,
    multibody: MultibodyIndex,
    joint_links: [usize; 10],
    joint_effort_nm: [f64; 10],
    spec: PlatformSpec,
    /// The platform's clock at t = 0 (s): its motion is `spec` at `time_s + this`.
    platform_t0_s: f64,
    platform_length_m: f64,
    platform_width_m: f64,
    platform_thickness_m: f64,
    kp: f64,
    kd: f64,
    fall_cos_tilt: f64,
    fall_height_m: f64,
    dt_s: f64,
    time_s: f64,
    steps: u64,
    servos_on: bool,
    /// Last commanded servo targets (rad).
    targets: [f64; 10],
    total_mass_kg: f64,
}

/// Platform surface frame at time t: rotation about the centre of its top face.
/// Positive pitch rises along +x (rotation about y by -pitch); positive roll raises +y.
fn platform_rotation(spec: &PlatformSpec, t_s: f64) -> Rotation {
    let pitch = spec.pitch.angle_rad(t_s) as f32;
    let roll = spec.roll.angle_rad(t_s) as f32;
    Rotation::from_rotation_y(-pitch) * Rotation::from_rotation_x(roll)
}

impl World {
    /// Builds the world at t = 0: the platform at its initial pose and the robot standing
    /// on it in joint pose `q`, the ankles' midpoint `start_x_m` from the rear edge.
    pub fn new(
        model: &RobotModel,
        sim: &SimConfig,
        spec: PlatformSpec,
        start_x_m: f64,
        q: &[f64; 10],
    ) -> Result<World, SimError> {
        Self::new_at_platform_time(model, sim, spec, start_x_m, q, 0.0)
    }

    /// As [`World::new`], with the platform's motion started `platform_t0_s` seconds into
    /// its cycle (a sinusoidal platform at another phase).
    pub fn new_at_platform_time(
        model: &RobotModel,
        sim: &SimConfig,
        spec: PlatformSpec,
        start_x_m: f64,
        q: &[f64; 10],
        platform_t0_s: f64,
    ) -> Result<World, SimError> {
        Self::build(model, sim, spec, start_x_m, q, platform_t0_s, false)
    }

    /// As [`World::new_at_platform_time`], but the robot is placed with its left sole (not
    /// its torso) aligned to the platform: for a pose `q` whose soles are not parallel to
    /// the torso (the slope-following gait, `gait.slope_follow_per_rad`).
    pub fn new_on_soles(
        model: &RobotModel,
        sim: &SimConfig,
        spec: PlatformSpec,
        start_x_m: f64,
        q: &[f64; 10],
        platform_t0_s: f64,
    ) -> Result<World, SimError> {
        Self::build(model, sim, spec, start_x_m, q, platform_t0_s, true)
    }

    fn build(
        model: &RobotModel,
        sim: &SimConfig,
        spec: PlatformSpec,
        start_x_m: f64,
        q: &[f64; 10],
        platform_t0_s: f64,
        on_soles: bool,
    ) -> Result<World, SimError> {
        let mut phys = PhysicsWorld::new();
        phys.gravity = Vector::new(0.0, 0.0, -9.81);
        let params = &mut phys.integration_parameters;
        params.dt = sim.physics_dt_s() as f32;
        params.num_solver_iterations = sim.solver_iterations;
        params.num_internal_pgs_iterations = sim.pgs_iterations;
        // No stabilization pass: friction is not applied there, and with it the feet creep.
        params.num_internal_stabilization_iterations = 0;

        let rotation = platform_rotation(&spec, platform_t0_s);
        let half_h = (sim.platform_thickness_m / 2.0) as f32;
        let platform_pose = Pose::from_parts(rotation * Vector::new(0.0, 0.0, -half_h), rotation);
        let platform_body = phys.bodies.insert(
            RigidBodyBuilder::kinematic_position_based()
                .pose(platform_pose)
                .can_sleep(false),
        );
        phys.colliders.insert_with_parent(
            ColliderBuilder::cuboid(
                (sim.platform_length_m / 2.0) as f32,
                (sim.platform_width_m / 2.0) as f32,
                half_h,
            )
            .friction(sim.friction as f32),
            platform_body,
            &mut phys.bodies,
        );

        let mut urdf = model.urdf.clone();
        for link in &mut urdf.links {
            for c in &mut link.colliders {
                c.collider.set_friction(sim.friction as f32);
            }
        }
        let handles = urdf.insert_using_multibody_joints(
            &mut phys.bodies,
            &mut phys.colliders,
            &mut phys.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let torso_body = handles.links[model.torso_link].body;
        let foot_bodies = model.foot_links.map(|i| handles.links[i].body);
        let foot_colliders = model
            .foot_links
            .map(|i| handles.links[i].colliders[0].handle);
        let link_bodies: Vec<RigidBodyHandle> = handles.links.iter().map(|l| l.body).collect();
        let multibody = phys
            .multibody_joints
            .rigid_body_link(torso_body)
            .ok_or_else(|| SimError::Urdf {
                origin: "model".into(),
                message: "the torso is not part of the multibody".into(),
            })?
            .multibody;
        let mut joint_links = [0usize; 10];
        for k in 0..10 {
            let child = handles.joints[model.joint_index[k]].link2;
            joint_links[k] = phys
                .multibody_joints
                .rigid_body_link(child)
                .expect("every leg link is in the multibody")
                .id;
        }
        let mut world = World {
            phys,
            platform_body,
            torso_body,
            foot_bodies,
            foot_colliders,
            link_bodies,
            multibody,
            joint_links,
            joint_effort_nm: std::array::from_fn(|k| model.joints[k].effort_nm),
            spec,
            platform_length_m: sim.platform_length_m,
            platform_width_m: sim.platform_width_m,
            platform_thickness_m: sim.platform_thickness_m,
            kp: sim.servo_kp,
            kd: sim.servo_kd,
            fall_cos_tilt: sim.fall_tilt_deg.to_radians().cos(),
            fall_height_m: sim.fall_height_m,
            dt_s: sim.physics_dt_s(),
            time_s: 0.0,
            platform_t0_s,
            steps: 0,
            servos_on: true,
            targets: *q,
            total_mass_kg: model.total_mass_kg,
        };
        world.place_robot(q, start_x_m, sim.armature, on_soles);
        world.apply_servo_targets();
        Ok(world)
    }

    /// Sets the joint coordinates to `q`, then moves the whole robot so that both soles
    /// rest on the platform (sole midpoint at `start_x_m` from the rear edge). `on_soles`:
    /// the left sole is turned parallel to the platform (else the torso is).
    fn place_robot(&mut self, q: &[f64; 10], start_x_m: f64, armature: f64, on_soles: bool) {
        let bodies = &mut self.phys.bodies;
        let mb = self
            .phys
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .expect("multibody exists");
        for k in 0..10 {
            let link = mb.link_mut(self.joint_links[k]).expect("link exists");
            link.joint.apply_displacement(&[q[k] as f32]);
        }
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, true);
        // Torso pose relative to the midpoint of the two sole points.
        let sole_point = |h: RigidBodyHandle| {
            bodies[h]
                .position()
                .transform_point(Vector::new(0.0, 0.0, -SOLE_HEIGHT_M as f32))
        };
        let mid = 0.5 * (sole_point(self.foot_bodies[0]) + sole_point(self.foot_bodies[1]));
        let torso = *bodies[self.torso_body].position();
        let rotation = platform_rotation(&self.spec, self.platform_t0_s);
        let turn = if on_soles {
            rotation * bodies[self.foot_bodies[0]].rotation().inverse()
        } else {
            rotation
        };
        let local = Vector::new(
            (start_x_m - self.platform_length_m / 2.0) as f32,
            0.0,
            0.0005,
        );
        let surface_point = rotation * local;
        let new_torso = Pose::from_parts(
            surface_point + turn * (torso.translation - mid),
            turn * torso.rotation,
        );
        bodies[self.torso_body].set_position(new_torso, true);
        mb.forward_kinematics(bodies, true);
        mb.update_rigid_bodies(bodies, true);
        // Armature on the ten joint DoFs (the free root's six come first).
        let ndofs = mb.ndofs();
        let arm = mb.armature_mut();
        for i in ndofs.saturating_sub(10)..ndofs {
            arm[i] = armature as f32;
        }
        for h in &self.link_bodies {
            self.phys.bodies[*h].recompute_mass_properties_from_colliders(&self.phys.colliders);
        }
    }

    fn apply_servo_targets(&mut self) {
        let mb = self
            .phys
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .expect("multibody exists");
        let (kp, kd) = if self.servos_on {
            (self.kp as f32, self.kd as f32)
        } else {
            (0.0, 0.0)
        };
        for k in 0..10 {
            let data = &mut mb.link_mut(self.joint_links[k]).expect("link").joint.data;
            data.set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
            data.set_motor(JointAxis::AngX, self.targets[k] as f32, 0.0, kp, kd);
            data.set_motor_max_force(
                JointAxis::AngX,
                if self.servos_on {
                    self.joint_effort_nm[k] as f32
                } else {
                    0.0
                },
            );
        }
    }

    /// Switches the servos on or off (off: the joints go limp).
    pub fn set_servos(&mut self, on: bool) {
        self.servos_on = on;
        self.apply_servo_targets();
    }

    /// One physics step toward the servo targets `targets` (rad).
    pub fn step(&mut self, targets: &[f64; 10]) {
        if *targets != self.targets {
            self.targets = *targets;
            self.apply_servo_targets();
        }
        let t_next = self.time_s + self.dt_s;
        let rotation = platform_rotation(&self.spec, t_next + self.platform_t0_s);
        let half_h = (self.platform_thickness_m / 2.0) as f32;
        self.phys.bodies[self.platform_body].set_next_kinematic_position(Pose::from_parts(
            rotation * Vector::new(0.0, 0.0, -half_h),
            rotation,
        ));
        self.phys.step();
        self.steps += 1;
        self.time_s = self.steps as f64 * self.dt_s;
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn platform_spec(&self) -> PlatformSpec {
        self.spec
    }

    /// Platform (pitch, roll) at the current time (rad), from its body pose.
    pub fn platform_angles_rad(&self) -> (f64, f64) {
        let r = self.phys.bodies[self.platform_body].rotation();
        let x_axis = *r * Vector::X;
        let y_axis = *r * Vector::Y;
        let pitch = (x_axis.z as f64).asin();
        let roll = (y_axis.z as f64 / (1.0 - (x_axis.z as f64).powi(2)).sqrt().max(1e-12)).asin();
        (pitch, roll)
    }

    /// Commanded platform (pitch, roll) at the current time (rad).
    pub fn commanded_platform_angles_rad(&self) -> (f64, f64) {
        (
            self.spec.pitch.angle_rad(self.time_s + self.platform_t0_s),
            self.spec.roll.angle_rad(self.time_s + self.platform_t0_s),
        )
    }

    /// Joint angles (rad), `JOINT_NAMES` order, noise-free.
    pub fn joint_angles(&self) -> [f64; 10] {
        let mb = self
            .phys
            .multibody_joints
            .get_multibody(self.multibody)
            .expect("multibody");
        std::array::from_fn(|k| {
            mb.link(self.joint_links[k]).expect("link").joint.coords()[3] as f64
        })
    }

    /// Joint velocities (rad/s).
    pub fn joint_velocities(&self) -> [f64; 10] {
        let mb = self
            .phys
            .multibody_joints
            .get_multibody(self.multibody)
            .expect("multibody");
        std::array::from_fn(|k| {
            let link = mb.link(self.joint_links[k]).expect("link");
            mb.joint_velocity(link)[0] as f64
        })
    }

    /// Estimated servo torques (N·m): the motor law, clamped (rapier does not report them).
    pub fn servo_torques(&self) -> [f64; 10] {
        let q = self.joint_angles();
        let v = self.joint_velocities();
        std::array::from_fn(|k| {
            if !self.servos_on {
                return 0.0;
            }
            let e = self.joint_effort_nm[k];
            (self.kp * (self.targets[k] - q[k]) - self.kd * v[k]).clamp(-e, e)
        })
    }

    pub fn targets(&self) -> &[f64; 10] {
        &self.targets
    }

    /// Noise-free FSR readings (N) of the left and right foot from the last step's contact
    /// points: each point's normal impulse / dt, split over the four sensors.
    pub fn fsr_readings(&self) -> [[f64; 4]; 2] {
        let mut out = [[0.0; 4]; 2];
        for (f, foot) in [Foot::Left, Foot::Right].into_iter().enumerate() {
            let handle = self.foot_colliders[f];
            let collider = &self.phys.colliders[handle];
            let to_body = collider
                .position_wrt_parent()
                .copied()
                .unwrap_or(Pose::IDENTITY);
            for pair in self.phys.narrow_phase.contact_pairs_with(handle) {
                let foot_is_first = pair.collider1 == handle;
                for manifold in pair.solver_manifolds() {
                    for point in &manifold.points {
                        let impulse = point.data.impulse as f64;
                        if impulse <= 0.0 {
                            continue;
                        }
                        let local = if foot_is_first {
                            point.local_p1
                        } else {
                            point.local_p2
                        };
                        let p = to_body.transform_point(local);
                        cop::split_force(
                            foot,
                            [p.x as f64, p.y as f64],
                            impulse / self.dt_s,
                            &mut out[f],
                        );
                    }
                }
            }
        }
        out
    }

    /// Pose of a foot's ankle frame (world).
    pub fn foot_pose(&self, foot: Foot) -> Pose64 {
        pose64(self.phys.bodies[self.foot_bodies[foot_index(foot)]].position())
    }

    pub fn torso_pose(&self) -> Pose64 {
        pose64(self.phys.bodies[self.torso_body].position())
    }

    /// World poses of every link, in model link order.
    pub fn link_poses(&self) -> Vec<Pose64> {
        self.link_bodies
            .iter()
            .map(|h| pose64(self.phys.bodies[*h].position()))
            .collect()
    }

    /// The torso's heading in the platform frame (rad): the angle of its forward (x) axis,
    /// projected on the platform's surface, from the platform's x axis; positive turns
    /// left (toward +y). What the inertial unit's yaw gives over a walk.
    pub fn torso_heading_rad(&self) -> f64 {
        let platform = self.phys.bodies[self.platform_body].rotation();
        let torso = self.phys.bodies[self.torso_body].rotation();
        let forward = platform.inverse() * (torso * Vector::new(1.0, 0.0, 0.0));
        (forward.y as f64).atan2(forward.x as f64)
    }

    pub fn platform_pose(&self) -> Pose64 {
        pose64(self.phys.bodies[self.platform_body].position())
    }

    /// A point (world) in the platform's surface frame (origin at the top face's centre).
    fn to_platform(&self, p: Vector) -> Vector {
        let r = self.phys.bodies[self.platform_body].rotation();
        r.inverse() * p
    }

    /// Position of a foot's ankle in the platform frame (m).
    pub fn foot_in_platform(&self, foot: Foot) -> [f64; 3] {
        let p = self.phys.bodies[self.foot_bodies[foot_index(foot)]].translation();
        let v = self.to_platform(p);
        [v.x as f64, v.y as f64, v.z as f64]
    }

    /// Distance of the ankles' midpoint from the platform's rear edge (m).
    pub fn position_along_platform_m(&self) -> f64 {
        let l = self.foot_in_platform(Foot::Left);
        let r = self.foot_in_platform(Foot::Right);
        0.5 * (l[0] + r[0]) + self.platform_length_m / 2.0
    }

    /// The frontmost toe along the platform, from its rear edge (m).
    pub fn front_toe_along_platform_m(&self) -> f64 {
        let l = self.foot_in_platform(Foot::Left)[0];
        let r = self.foot_in_platform(Foot::Right)[0];
        l.max(r) + 0.105 + self.platform_length_m / 2.0
    }

    pub fn platform_length_m(&self) -> f64 {
        self.platform_length_m
    }

    /// Offset (dx, dy) of `other`'s ankle in `reference`'s ankle frame (m).
    pub fn foot_offset(&self, reference: Foot, other: Foot) -> [f64; 2] {
        let a = self.phys.bodies[self.foot_bodies[foot_index(reference)]].position();
        let b = self.phys.bodies[self.foot_bodies[foot_index(other)]].translation();
        let v = a.inverse_transform_point(b);
        [v.x as f64, v.y as f64]
    }

    /// Some reason if the robot has fallen.
    pub fn fall(&self) -> Option<FallReason> {
        let torso = self.phys.bodies[self.torso_body].position();
        let up = torso.rotation * Vector::Z;
        if (up.z as f64) < self.fall_cos_tilt {
            return Some(FallReason::Tilt);
        }
        let p = self.to_platform(torso.translation);
        if (p.z as f64) < self.fall_height_m {
            return Some(FallReason::Height);
        }
        if (p.x as f64).abs() > self.platform_length_m / 2.0
            || (p.y as f64).abs() > self.platform_width_m / 2.0
        {
            return Some(FallReason::OffPlatform);
        }
        None
    }

    /// Total robot mass (kg).
    pub fn total_mass_kg(&self) -> f64 {
        self.total_mass_kg
    }

    /// Whether every body pose is finite (rapier quarantines bodies that blow up).
    pub fn is_finite(&self) -> bool {
        self.link_bodies.iter().all(|h| {
            let p = self.phys.bodies[*h].position();
            p.translation.is_finite() && p.rotation.is_finite()
        }) && self.phys.quarantine().is_empty()
    }

    /// The platform normal force share: sum of all FSR readings (N).
    pub fn total_normal_force_n(&self) -> f64 {
        self.fsr_readings().iter().flatten().sum()
    }
}

pub fn foot_index(foot: Foot) -> usize {
    match foot {
        Foot::Left => 0,
        Foot::Right => 1,
    }
}
