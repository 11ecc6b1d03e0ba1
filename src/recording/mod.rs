//! Episode recordings as MCAP with JSON-encoded messages and JSON schemas, so that Foxglove
//! and the standard MCAP readers open them.
//!
//! Topics (one message each per control step):
//! - `/tf` (`foxglove.FrameTransforms`): `world` → `platform` and `world` → every link.
//! - `/joints` (`naohrl.JointState`): measured angles, servo targets and the gait's own
//!   targets (rad), `JOINT_NAMES` order.
//! - `/fsr` (`naohrl.FootPressure`): the eight FSR readings (N) as the sensors report
//!   them (with noise).
//! - `/cop` (`naohrl.CenterOfPressure`): measured and desired CoP in the support foot's
//!   frame (m), the error, support foot and phase.
//! - `/platform` (`naohrl.Platform`): measured and commanded pitch and roll (deg).
//!
//! Timestamps are simulated time (ns since the episode start).

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use serde_json::json;

use crate::task::layout::JOINT_NAMES;
use crate::task::{BalanceEnv, StepInfo};

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error(transparent)]
    Write(#[from] crate::artifact::ArtifactError),
}

const FRAME_TRANSFORMS_SCHEMA: &str = r#"{
  "title": "foxglove.FrameTransforms",
  "description": "An array of FrameTransform messages",
  "type": "object",
  "properties": {
    "transforms": {
      "type": "array",
      "items": {
        "title": "foxglove.FrameTransform",
        "type": "object",
        "properties": {
          "timestamp": {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
          "parent_frame_id": {"type": "string"},
          "child_frame_id": {"type": "string"},
          "translation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
          "rotation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}}
        }
      }
    }
  }
}"#;

fn array_schema(title: &str, fields: &[(&str, &str)]) -> String {
    let mut props = serde_json::Map::new();
    props.insert(
        "timestamp".into(),
        json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}),
    );
    for (name, kind) in fields {
        let value = match *kind {
            "numbers" => json!({"type": "array", "items": {"type": "number"}}),
            "strings" => json!({"type": "array", "items": {"type": "string"}}),
            other => json!({ "type": other }),
        };
        props.insert(name.to_string(), value);
    }
    json!({"title": title, "type": "object", "properties": props}).to_string()
}

/// Writes one episode into memory; `finish` stores it atomically.
pub struct EpisodeRecorder {
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    channels: [u16; 5],
    sequence: u32,
}

fn stamp(time_s: f64) -> serde_json::Value {
    let ns = (time_s * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn transform(
    time_s: f64,
    parent: &str,
    child: &str,
    p: &crate::sim::world::Pose64,
) -> serde_json::Value {
    json!({
        "timestamp": stamp(time_s),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": {"x": p.translation[0], "y": p.translation[1], "z": p.translation[2]},
        "rotation": {"x": p.quaternion[0], "y": p.quaternion[1], "z": p.quaternion[2], "w": p.quaternion[3]},
    })
}

impl EpisodeRecorder {
    pub fn new() -> Result<EpisodeRecorder, RecordingError> {
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .library("naohrl")
            .create(Cursor::new(Vec::new()))?;
        let schemas = [
            (
                "foxglove.FrameTransforms",
                FRAME_TRANSFORMS_SCHEMA.to_string(),
                "/tf",
            ),
            (
                "naohrl.JointState",
                array_schema(
                    "naohrl.JointState",
                    &[
                        ("names", "strings"),
                        ("position_rad", "numbers"),
                        ("target_rad", "numbers"),
                        ("gait_target_rad", "numbers"),
                    ],
                ),
                "/joints",
            ),
            (
                "naohrl.FootPressure",
                array_schema(
                    "naohrl.FootPressure",
                    &[
                        ("sensors", "strings"),
                        ("left_n", "numbers"),
                        ("right_n", "numbers"),
                        ("left_total_n", "number"),
                        ("right_total_n", "number"),
                    ],
                ),
                "/fsr",
            ),
            (
                "naohrl.CenterOfPressure",
                array_schema(
                    "naohrl.CenterOfPressure",
                    &[
                        ("support_foot", "string"),
                        ("phase", "string"),
                        ("measured_x_m", "number"),
                        ("measured_y_m", "number"),
                        ("desired_x_m", "number"),
                        ("desired_y_m", "number"),
                        ("error_m", "number"),
                    ],
                ),
                "/cop",
            ),
            (
                "naohrl.Platform",
                array_schema(
                    "naohrl.Platform",
                    &[
                        ("pitch_deg", "number"),
                        ("roll_deg", "number"),
                        ("commanded_pitch_deg", "number"),
                        ("commanded_roll_deg", "number"),
                        ("distance_m", "number"),
                    ],
                ),
                "/platform",
            ),
        ];
        let mut channels = [0u16; 5];
        for (i, (name, schema, topic)) in schemas.iter().enumerate() {
            let schema_id = writer.add_schema(name, "jsonschema", schema.as_bytes())?;
            channels[i] = writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        }
        Ok(EpisodeRecorder {
            writer,
            channels,
            sequence: 0,
        })
    }

    fn put(
        &mut self,
        channel: usize,
        time_s: f64,
        value: &serde_json::Value,
    ) -> Result<(), RecordingError> {
        let ns = (time_s * 1e9).round() as u64;
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: self.channels[channel],
                sequence: self.sequence,
                log_time: ns,
                publish_time: ns,
            },
            value.to_string().as_bytes(),
        )?;
        self.sequence += 1;
        Ok(())
    }

    /// Records the environment's state after a step (or reset).
    pub fn record(&mut self, env: &BalanceEnv, info: &StepInfo) -> Result<(), RecordingError> {
        let t = info.time_s;
        let world = env.world();
        let mut transforms = vec![transform(t, "world", "platform", &world.platform_pose())];
        for (name, pose) in env.model().link_names.iter().zip(world.link_poses()) {
            transforms.push(transform(t, "world", name, &pose));
        }
        self.put(0, t, &json!({ "transforms": transforms }))?;
        self.put(
            1,
            t,
            &json!({
                "timestamp": stamp(t),
                "names": JOINT_NAMES,
                "position_rad": world.joint_angles(),
                "target_rad": world.targets(),
                "gait_target_rad": env.gait_targets(),
            }),
        )?;
        let [left, right] = *env.fsr_readings();
        self.put(
            2,
            t,
            &json!({
                "timestamp": stamp(t),
                "sensors": ["front_left", "front_right", "rear_left", "rear_right"],
                "left_n": left,
                "right_n": right,
                "left_total_n": left.iter().sum::<f64>(),
                "right_total_n": right.iter().sum::<f64>(),
            }),
        )?;
        self.put(
            3,
            t,
            &json!({
                "timestamp": stamp(t),
                "support_foot": info.support_foot,
                "phase": info.phase,
                "measured_x_m": info.measured_cop_m[0],
                "measured_y_m": info.measured_cop_m[1],
                "desired_x_m": info.desired_cop_m[0],
                "desired_y_m": info.desired_cop_m[1],
                "error_m": info.cop_error_m,
            }),
        )?;
        let (cp, cr) = world.commanded_platform_angles_rad();
        self.put(
            4,
            t,
            &json!({
                "timestamp": stamp(t),
                "pitch_deg": info.platform_pitch_rad.to_degrees(),
                "roll_deg": info.platform_roll_rad.to_degrees(),
                "commanded_pitch_deg": cp.to_degrees(),
                "commanded_roll_deg": cr.to_degrees(),
                "distance_m": info.distance_m,
            }),
        )?;
        Ok(())
    }

    /// Finishes the file and writes it to `path` atomically.
    pub fn finish(mut self, path: &Path) -> Result<(), RecordingError> {
        self.writer.finish()?;
        let bytes = self.writer.into_inner().into_inner();
        crate::artifact::write_atomic(path, |w| std::io::Write::write_all(w, &bytes))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::Env;
    use crate::sim::config::{GaitConfig, SimConfig};
    use crate::task::config::TaskConfig;

    #[test]
    fn a_recording_reads_back_with_its_schemas_and_valid_json() {
        let mut env = BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &TaskConfig::default(),
            "sine-pitch:7@0.25".parse().unwrap(),
        )
        .unwrap();
        env.reset(3);
        let mut rec = EpisodeRecorder::new().unwrap();
        rec.record(&env, &env.info().clone()).unwrap();
        for _ in 0..5 {
            let step = env.step(&[0.0; 10]).unwrap();
            rec.record(&env, &step.info).unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ep.mcap");
        rec.finish(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            let schema = message.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(message.channel.message_encoding, "json");
            let value: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
            if message.channel.topic == "/tf" {
                assert_eq!(schema.name, "foxglove.FrameTransforms");
                let transforms = value["transforms"].as_array().unwrap();
                // platform + 11 links
                assert_eq!(transforms.len(), 12);
                let q = &transforms[1]["rotation"];
                let norm: f64 = ["x", "y", "z", "w"]
                    .iter()
                    .map(|k| q[k].as_f64().unwrap().powi(2))
                    .sum();
                assert!((norm - 1.0).abs() < 1e-4);
            }
            if message.channel.topic == "/fsr" {
                assert_eq!(value["left_n"].as_array().unwrap().len(), 4);
            }
            *counts.entry(message.channel.topic.clone()).or_default() += 1;
        }
        assert_eq!(counts.len(), 5, "{counts:?}");
        assert!(counts.values().all(|&c| c == 6), "{counts:?}");
    }
}
