//! The episode's topics on one Foxglove SDK context: the well-known ones with the SDK's
//! own types (`/tf` as `foxglove.FrameTransforms`, `/scene` as `foxglove.SceneUpdate`,
//! protobuf-encoded with the schemas the SDK ships) and naohrl's own as JSON with JSON
//! schemas (`/joints`, `/fsr`, `/cop`, `/platform`). Whatever sinks are on the context (an
//! MCAP file, the live WebSocket server, or both) receive the same messages.
//!
//! Messages are stamped with simulated time (ns since the episode's reset), as MCAP log
//! time and inside each message.

use std::sync::Arc;

use foxglove::messages::{FrameTransform, FrameTransforms, Quaternion, SceneUpdate, Vector3};
use foxglove::{Channel, Context, RawChannel, Schema};
use serde_json::json;

use crate::recording::scene::{time_ns, timestamp, SceneModel};
use crate::recording::RecordingError;
use crate::sim::world::Pose64;
use crate::task::layout::JOINT_NAMES;
use crate::task::{BalanceEnv, StepInfo};

/// A JSON schema of an object with a `timestamp` and the given fields (`numbers` and
/// `strings` are arrays, anything else a JSON type name).
fn object_schema(title: &str, fields: &[(&str, &str)]) -> String {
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

/// A topic of naohrl's own: (topic, schema name, (field, kind) pairs).
type OwnTopic = (
    &'static str,
    &'static str,
    &'static [(&'static str, &'static str)],
);

/// naohrl's own topics.
const OWN_TOPICS: [OwnTopic; 4] = [
    (
        "/joints",
        "naohrl.JointState",
        &[
            ("names", "strings"),
            ("position_rad", "numbers"),
            ("target_rad", "numbers"),
            ("gait_target_rad", "numbers"),
        ],
    ),
    (
        "/fsr",
        "naohrl.FootPressure",
        &[
            ("sensors", "strings"),
            ("left_n", "numbers"),
            ("right_n", "numbers"),
            ("left_total_n", "number"),
            ("right_total_n", "number"),
        ],
    ),
    (
        "/cop",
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
    (
        "/platform",
        "naohrl.Platform",
        &[
            ("pitch_deg", "number"),
            ("roll_deg", "number"),
            ("commanded_pitch_deg", "number"),
            ("commanded_roll_deg", "number"),
            ("distance_m", "number"),
        ],
    ),
];

/// naohrl's own topics and their fields (the layout test checks its plots against them).
pub fn own_topic_fields() -> Vec<(&'static str, Vec<&'static str>)> {
    OWN_TOPICS
        .iter()
        .map(|(topic, _, fields)| (*topic, fields.iter().map(|(f, _)| *f).collect()))
        .collect()
}

/// Every topic of an episode, on its own context (so that recordings made in parallel,
/// or by tests, never share channels or sinks).
pub struct Topics {
    context: Arc<Context>,
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    /// `OWN_TOPICS` order.
    own: [Arc<RawChannel>; 4],
    model: SceneModel,
}

fn transform(parent: &str, child: &str, time_s: f64, p: &Pose64) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(time_s)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(Vector3 {
            x: p.translation[0],
            y: p.translation[1],
            z: p.translation[2],
        }),
        rotation: Some(Quaternion {
            x: p.quaternion[0],
            y: p.quaternion[1],
            z: p.quaternion[2],
            w: p.quaternion[3],
        }),
    }
}

impl Topics {
    /// The channels on a fresh context; sinks added to [`Topics::context`] before or after
    /// see all of them.
    pub fn new(model: SceneModel) -> Result<Topics, RecordingError> {
        let context = Context::new();
        let tf = context.channel_builder("/tf").build::<FrameTransforms>();
        let scene = context.channel_builder("/scene").build::<SceneUpdate>();
        let mut own = Vec::with_capacity(4);
        for (topic, name, fields) in OWN_TOPICS {
            own.push(
                context
                    .channel_builder(topic)
                    .message_encoding("json")
                    .schema(Schema::new(
                        name,
                        "jsonschema",
                        object_schema(name, fields).into_bytes(),
                    ))
                    .build_raw()?,
            );
        }
        Ok(Topics {
            context,
            tf,
            scene,
            own: own.try_into().expect("four topics"),
            model,
        })
    }

    pub fn context(&self) -> &Arc<Context> {
        &self.context
    }

    pub fn scene_model(&self) -> &SceneModel {
        &self.model
    }

    fn put(&self, k: usize, ns: u64, value: serde_json::Value) {
        self.own[k].log_with_meta(
            value.to_string().as_bytes(),
            foxglove::PartialMetadata::with_log_time(ns),
        );
    }

    /// Publishes the environment's state after a step (or the reset) on every topic.
    pub fn publish(&self, env: &BalanceEnv, info: &StepInfo) {
        let t = info.time_s;
        let ns = time_ns(t);
        let world = env.world();
        let mut transforms = vec![transform("world", "platform", t, &world.platform_pose())];
        for (name, pose) in env.model().link_names.iter().zip(world.link_poses()) {
            transforms.push(transform("world", name, t, &pose));
        }
        self.tf.log_with_time(&FrameTransforms { transforms }, ns);
        let fsr = env.fsr_readings();
        self.scene.log_with_time(&self.model.update(info, fsr), ns);

        let stamp = json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000});
        self.put(
            0,
            ns,
            json!({
                "timestamp": stamp,
                "names": JOINT_NAMES,
                "position_rad": world.joint_angles(),
                "target_rad": world.targets(),
                "gait_target_rad": env.gait_targets(),
            }),
        );
        let [left, right] = *fsr;
        self.put(
            1,
            ns,
            json!({
                "timestamp": stamp,
                "sensors": ["front_left", "front_right", "rear_left", "rear_right"],
                "left_n": left,
                "right_n": right,
                "left_total_n": left.iter().sum::<f64>(),
                "right_total_n": right.iter().sum::<f64>(),
            }),
        );
        self.put(
            2,
            ns,
            json!({
                "timestamp": stamp,
                "support_foot": info.support_foot,
                "phase": info.phase,
                "measured_x_m": info.measured_cop_m[0],
                "measured_y_m": info.measured_cop_m[1],
                "desired_x_m": info.desired_cop_m[0],
                "desired_y_m": info.desired_cop_m[1],
                "error_m": info.cop_error_m,
            }),
        );
        let (cp, cr) = world.commanded_platform_angles_rad();
        self.put(
            3,
            ns,
            json!({
                "timestamp": stamp,
                "pitch_deg": info.platform_pitch_rad.to_degrees(),
                "roll_deg": info.platform_roll_rad.to_degrees(),
                "commanded_pitch_deg": cp.to_degrees(),
                "commanded_roll_deg": cr.to_degrees(),
                "distance_m": info.distance_m,
            }),
        );
    }
}
