//! Episode recordings and the live view. An episode's topics ([`topics`]) are logged
//! through the Foxglove SDK on a context of their own; an [`EpisodeRecorder`] puts an MCAP
//! writer on that context, [`live::LiveView`] a Foxglove WebSocket server, so a file and
//! the live view carry the same messages.
//!
//! Topics (one message each per control step, and one after the reset):
//! - `/tf` (`foxglove.FrameTransforms`, protobuf): `world` → `platform` and `world` →
//!   every link.
//! - `/scene` (`foxglove.SceneUpdate`, protobuf): the robot's visual geometry in the link
//!   frames, the platform, the support foot's measured and desired CoP, the FSR forces
//!   ([`scene`]).
//! - `/joints` (`naohrl.JointState`, JSON): measured angles, servo targets and the gait's
//!   own targets (rad), `JOINT_NAMES` order.
//! - `/fsr` (`naohrl.FootPressure`, JSON): the eight FSR readings (N) as the sensors
//!   report them (with noise).
//! - `/cop` (`naohrl.CenterOfPressure`, JSON): measured and desired CoP in the support
//!   foot's frame (m), the error, support foot and phase.
//! - `/platform` (`naohrl.Platform`, JSON): measured and commanded pitch and roll (deg).
//!
//! Timestamps are simulated time (ns since the episode start). Publishing only reads the
//! environment: a recorded episode is the same as an unrecorded one.

pub mod live;
pub mod scene;
pub mod topics;

use std::io::Cursor;
use std::path::Path;

use foxglove::{McapWriteOptions, McapWriterHandle};

pub use scene::{SceneError, SceneModel};
pub use topics::Topics;

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("Foxglove SDK: {0}")]
    Foxglove(#[from] foxglove::FoxgloveError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Write(#[from] crate::artifact::ArtifactError),
}

/// Writes one episode's topics into memory; `finish` stores the file atomically.
pub struct EpisodeRecorder {
    writer: McapWriterHandle<Cursor<Vec<u8>>>,
}

impl EpisodeRecorder {
    /// Starts recording every topic of `topics`.
    pub fn new(topics: &Topics) -> Result<EpisodeRecorder, RecordingError> {
        let writer = topics
            .context()
            .mcap_writer_with_options(McapWriteOptions::new().profile(""))
            .create(Cursor::new(Vec::new()))?;
        Ok(EpisodeRecorder { writer })
    }

    /// Finishes the file and writes it to `path` atomically.
    pub fn finish(self, path: &Path) -> Result<(), RecordingError> {
        let bytes = self.writer.close()?.into_inner();
        crate::artifact::write_atomic(path, |w| std::io::Write::write_all(w, &bytes))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use foxglove::messages::{FrameTransforms, SceneUpdate};
    use foxglove::Decode;

    use super::*;
    use crate::env::Env;
    use crate::sim::config::{GaitConfig, SimConfig};
    use crate::task::config::TaskConfig;
    use crate::task::BalanceEnv;

    #[test]
    fn a_recording_reads_back_with_its_schemas() {
        let sim = SimConfig::default();
        let mut env = BalanceEnv::new(
            &sim,
            &GaitConfig::default(),
            &TaskConfig::default(),
            "sine-pitch:7@0.25".parse().unwrap(),
        )
        .unwrap();
        env.reset(3);
        let topics = Topics::new(SceneModel::load(&sim).unwrap()).unwrap();
        let rec = EpisodeRecorder::new(&topics).unwrap();
        topics.publish(&env, &env.info().clone());
        for _ in 0..5 {
            let step = env.step(&[0.0; 10]).unwrap();
            topics.publish(&env, &step.info);
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ep.mcap");
        rec.finish(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            let schema = message.channel.schema.as_ref().unwrap();
            match message.channel.topic.as_str() {
                "/tf" => {
                    assert_eq!(schema.name, "foxglove.FrameTransforms");
                    assert_eq!(message.channel.message_encoding, "protobuf");
                    let tf = FrameTransforms::decode(&message.data[..]).unwrap();
                    // platform + 11 links
                    assert_eq!(tf.transforms.len(), 12);
                    let q = tf.transforms[1].rotation.unwrap();
                    let norm = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
                    assert!((norm - 1.0).abs() < 1e-4);
                }
                "/scene" => {
                    assert_eq!(schema.name, "foxglove.SceneUpdate");
                    let scene = SceneUpdate::decode(&message.data[..]).unwrap();
                    assert_eq!(scene.entities.len(), topics.scene_model().entity_count());
                }
                _ => {
                    assert_eq!(schema.encoding, "jsonschema");
                    assert_eq!(message.channel.message_encoding, "json");
                    let value: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
                    if message.channel.topic == "/fsr" {
                        assert_eq!(value["left_n"].as_array().unwrap().len(), 4);
                    }
                }
            }
            *counts.entry(message.channel.topic.clone()).or_default() += 1;
        }
        assert_eq!(counts.len(), 6, "{counts:?}");
        assert!(counts.values().all(|&c| c == 6), "{counts:?}");
    }

    /// The scene's geometry sits where the physics has it: at the reset on a flat
    /// platform, each foot's sole box (visual origin composed with the link's pose from
    /// `/tf`) rests on the platform's top face (z = 0).
    #[test]
    fn the_feet_of_the_scene_rest_on_the_platform() {
        use nalgebra::{Quaternion, UnitQuaternion, Vector3};
        let sim = SimConfig::default();
        let mut env = BalanceEnv::new(
            &sim,
            &GaitConfig::default(),
            &TaskConfig::default(),
            "flat".parse().unwrap(),
        )
        .unwrap();
        env.reset(1);
        let model = SceneModel::load(&sim).unwrap();
        let scene = model.update(env.info(), env.fsr_readings());
        let poses: BTreeMap<&str, crate::sim::world::Pose64> = env
            .model()
            .link_names
            .iter()
            .map(String::as_str)
            .zip(env.world().link_poses())
            .collect();
        for foot in ["LFoot", "RFoot"] {
            let entity = scene
                .entities
                .iter()
                .find(|e| e.id == format!("link/{foot}"))
                .unwrap();
            assert_eq!(entity.frame_id, foot);
            let cube = entity.cubes[0];
            let link = poses[foot];
            let q = UnitQuaternion::from_quaternion(Quaternion::new(
                link.quaternion[3],
                link.quaternion[0],
                link.quaternion[1],
                link.quaternion[2],
            ));
            let p = cube.pose.unwrap().position.unwrap();
            let centre = Vector3::from(link.translation) + q * Vector3::new(p.x, p.y, p.z);
            let half_height = cube.size.unwrap().z / 2.0;
            let bottom = centre.z - half_height;
            assert!(bottom.abs() < 0.002, "{foot} sole at z = {bottom} m");
        }
    }
}
