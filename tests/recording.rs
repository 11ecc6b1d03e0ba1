//! Episode recordings and the live view (issue #18): `/scene` and `/tf` decode with the
//! Foxglove SDK's own types and name every link of the URDF; recording changes nothing in
//! the simulation; a WebSocket client of `rollout --live` sees the advertised channels and
//! the scene, and the server exits with the episode.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use foxglove::messages::{FrameTransforms, SceneUpdate};
use naohrl::sim::model::RobotModel;
// The SDK's types are prost messages: decode them as any protobuf reader would.
use prost::Message as _;

use crate::util::TestDir;

/// One second of walking: 50 control steps.
const SHORT: [&str; 2] = ["--set", "task.max_episode_s=1"];

fn urdf_links() -> BTreeSet<String> {
    RobotModel::nao().unwrap().link_names.into_iter().collect()
}

/// The message types a protobuf schema record (a `FileDescriptorSet`) defines.
fn defined_messages(schema: &[u8]) -> BTreeSet<String> {
    let set = prost_types::FileDescriptorSet::decode(schema).unwrap();
    set.file
        .iter()
        .flat_map(|f| {
            f.message_type
                .iter()
                .map(move |m| format!("{}.{}", f.package(), m.name()))
        })
        .collect()
}

#[test]
fn a_recorded_scene_and_tf_decode_with_the_official_schemas_and_name_every_link() {
    let t = TestDir::new();
    let mut args = vec![
        "--json",
        "rollout",
        "--platform",
        "sine-pitch:7@0.25",
        "--record",
        "ep.mcap",
    ];
    args.extend(SHORT);
    let out = t.naohrl(&args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let bytes = std::fs::read(t.join("ep.mcap")).unwrap();
    let links = urdf_links();
    assert_eq!(links.len(), 11, "{links:?}");
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let topic = message.channel.topic.clone();
        *counts.entry(topic.clone()).or_default() += 1;
        let schema = message.channel.schema.as_ref().unwrap();
        match topic.as_str() {
            "/tf" => {
                assert_eq!(schema.name, "foxglove.FrameTransforms");
                assert_eq!(
                    (
                        schema.encoding.as_str(),
                        message.channel.message_encoding.as_str()
                    ),
                    ("protobuf", "protobuf")
                );
                assert!(defined_messages(&schema.data).contains("foxglove.FrameTransforms"));
                let tf = FrameTransforms::decode(&message.data[..]).unwrap();
                let children: BTreeSet<String> = tf
                    .transforms
                    .iter()
                    .map(|t| t.child_frame_id.clone())
                    .collect();
                assert!(children.is_superset(&links), "{children:?}");
                assert!(children.contains("platform"));
                assert!(tf.transforms.iter().all(|t| t.parent_frame_id == "world"));
            }
            "/scene" => {
                assert_eq!(schema.name, "foxglove.SceneUpdate");
                assert_eq!(schema.encoding, "protobuf");
                assert!(defined_messages(&schema.data).contains("foxglove.SceneUpdate"));
                let scene = SceneUpdate::decode(&message.data[..]).unwrap();
                // 11 links, the platform, the CoP, the FSRs of each foot.
                assert_eq!(scene.entities.len(), 15);
                let frames: BTreeSet<String> =
                    scene.entities.iter().map(|e| e.frame_id.clone()).collect();
                assert!(frames.is_superset(&links), "{frames:?}");
                for link in &links {
                    let e = scene
                        .entities
                        .iter()
                        .find(|e| e.id == format!("link/{link}"))
                        .unwrap();
                    let primitives = e.cubes.len() + e.cylinders.len() + e.spheres.len();
                    assert!(primitives > 0, "link {link} draws nothing");
                    assert!(e.frame_locked);
                }
                let platform = scene.entities.iter().find(|e| e.id == "platform").unwrap();
                let size = platform.cubes[0].size.unwrap();
                assert_eq!((size.x, size.y), (2.0, 1.0));
                let cop = scene.entities.iter().find(|e| e.id == "cop").unwrap();
                assert_eq!(cop.spheres.len(), 2);
                assert!(["LFoot", "RFoot"].contains(&cop.frame_id.as_str()));
                for foot in ["LFoot", "RFoot"] {
                    let fsr = scene
                        .entities
                        .iter()
                        .find(|e| e.id == format!("fsr/{foot}"))
                        .unwrap();
                    assert_eq!(fsr.arrows.len(), 4);
                }
            }
            _ => {
                assert_eq!(schema.encoding, "jsonschema");
                serde_json::from_slice::<serde_json::Value>(&message.data).unwrap();
            }
        }
    }
    let topics: Vec<&str> = counts.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        ["/cop", "/fsr", "/joints", "/platform", "/scene", "/tf"]
    );
    // The reset and every control step, on every topic.
    let episode: serde_json::Value =
        serde_json::from_str(out.stdout.lines().next().unwrap()).unwrap();
    let steps = episode["steps"].as_u64().unwrap() as usize;
    assert!(steps >= 40, "{episode}");
    assert!(
        counts.values().all(|&c| c == steps + 1),
        "{counts:?}, {steps} steps"
    );
}

#[test]
fn recording_changes_nothing_in_the_simulation() {
    let t = TestDir::new();
    let mut plain = vec!["--json", "rollout", "--platform", "sine-pitch:7@0.25"];
    plain.extend(SHORT);
    let mut recorded = plain.clone();
    recorded.extend(["--record", "ep.mcap"]);
    let a = t.naohrl(&plain);
    let b = t.naohrl(&recorded);
    assert_eq!((a.status, b.status), (0, 0), "{}{}", a.stderr, b.stderr);
    assert!(t.join("ep.mcap").is_file());
    assert!(a.stdout.contains("\"summary\":true"), "{}", a.stdout);
    assert_eq!(a.stdout, b.stdout, "the summaries differ");
}

/// Reads the child's stderr on a thread: lines arrive on the channel.
fn stderr_lines(child: &mut std::process::Child) -> mpsc::Receiver<String> {
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines() {
            let Ok(line) = line else { return };
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    rx
}

#[test]
fn a_live_client_gets_the_channels_and_the_scene_and_the_server_exits_with_the_episode() {
    let t = TestDir::new();
    let mut child = Command::new(env!("CARGO_BIN_EXE_naohrl"))
        .args(["--json", "rollout", "--platform", "sine-pitch:7@0.25"])
        .args(["--live", "127.0.0.1:0", "--speed", "5"])
        // Both sinks at once: the file gets the same topics as the client.
        .args(["--record", "live.mcap"])
        .args(SHORT)
        .current_dir(t.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = stderr_lines(&mut child);
    let deadline = Instant::now() + Duration::from_secs(30);
    let addr = loop {
        let line = lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .unwrap_or_else(|_| {
                child.kill().ok();
                panic!("no `live view on ws://` line on stderr")
            });
        if let Some(rest) = line.split("live view on ws://").nth(1) {
            break rest.split_whitespace().next().unwrap().to_string();
        }
    };
    assert!(addr.starts_with("127.0.0.1:"), "{addr}");

    let stream = TcpStream::connect(&addr).unwrap();
    // Bounds every read below: a server that never closes fails the test, not hangs it.
    stream
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let mut request =
        tungstenite::client::IntoClientRequest::into_client_request(format!("ws://{addr}"))
            .unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tungstenite::client(request, stream).unwrap();

    // The advertised channels, then a subscription to /scene.
    let mut channels: BTreeMap<String, u64> = BTreeMap::new();
    while channels.len() < 6 {
        let message = ws.read().unwrap();
        if let tungstenite::Message::Text(text) = message {
            let value: serde_json::Value = serde_json::from_str(&text).unwrap();
            if value["op"] == "advertise" {
                for c in value["channels"].as_array().unwrap() {
                    channels.insert(
                        c["topic"].as_str().unwrap().into(),
                        c["id"].as_u64().unwrap(),
                    );
                }
            }
        }
    }
    let topics: Vec<&str> = channels.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        ["/cop", "/fsr", "/joints", "/platform", "/scene", "/tf"]
    );
    // Subscribe to every channel; subscription id k + 1 for the k-th topic (sorted).
    let subscriptions: Vec<serde_json::Value> = channels
        .values()
        .enumerate()
        .map(|(k, id)| serde_json::json!({"id": k + 1, "channelId": id}))
        .collect();
    let scene_subscription = 1 + topics.iter().position(|t| *t == "/scene").unwrap() as u32;
    let subscribe = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
    ws.send(tungstenite::Message::text(subscribe.to_string()))
        .unwrap();
    let started = Instant::now();
    let mut per_subscription: BTreeMap<u32, usize> = BTreeMap::new();

    // Scene messages until the server closes the connection at the episode's end.
    let (mut scenes, mut times) = (0, 0);
    loop {
        match ws.read() {
            // Time (opcode 2): the simulated time of the step, sent to every client.
            Ok(tungstenite::Message::Binary(data)) if data[0] == 2 => times += 1,
            Ok(tungstenite::Message::Binary(data)) => {
                // Message data: opcode 1, subscription id (u32), log time (u64), payload.
                assert_eq!(data[0], 1);
                let subscription = u32::from_le_bytes(data[1..5].try_into().unwrap());
                *per_subscription.entry(subscription).or_default() += 1;
                if subscription == scene_subscription {
                    let scene = SceneUpdate::decode(&data[13..]).unwrap();
                    assert_eq!(scene.entities.len(), 15);
                    scenes += 1;
                }
            }
            Ok(tungstenite::Message::Close(_)) => {}
            Ok(_) => {}
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => break,
            Err(tungstenite::Error::Io(e))
                if e.kind() != std::io::ErrorKind::WouldBlock
                    && e.kind() != std::io::ErrorKind::TimedOut =>
            {
                break
            }
            Err(tungstenite::Error::Protocol(_)) => break,
            Err(e) => {
                child.kill().ok();
                panic!("reading from the live view: {e}");
            }
        }
    }
    assert!(scenes >= 1, "no /scene message");
    assert!(times >= 1, "no time message");

    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            child.kill().ok();
            panic!("the server did not exit after the episode");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stderr: Vec<String> = lines.try_iter().collect();
    assert!(status.success(), "{status}: {stderr:?}");
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().unwrap(), &mut stdout).unwrap();
    assert!(stdout.contains("\"summary\":true"), "{stdout}");
    let bytes = std::fs::read(t.join("live.mcap")).unwrap();
    let recorded: BTreeSet<String> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    assert_eq!(recorded.len(), 6, "{recorded:?}");
    let total: usize = per_subscription.values().sum();
    eprintln!(
        "live view: {scenes} /scene messages, {times} time messages, {total} messages on {} topics in {:.2} s",
        per_subscription.len(),
        started.elapsed().as_secs_f64()
    );
}

/// The layout shipped in `assets/` shows topics and fields that recordings have.
#[test]
fn the_foxglove_layout_shows_the_scene_and_plots_recorded_fields() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/foxglove-layout.json"
    ))
    .unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let three_d = panels
        .iter()
        .find(|(id, _)| id.starts_with("3D!"))
        .unwrap()
        .1;
    assert_eq!(three_d["topics"]["/scene"]["visible"], true);
    let plotted: BTreeSet<&str> = panels
        .iter()
        .filter(|(id, _)| id.starts_with("Plot!"))
        .flat_map(|(_, p)| p["paths"].as_array().unwrap())
        .map(|p| p["value"].as_str().unwrap())
        .collect();
    for path in ["/cop.error_m", "/platform.pitch_deg"] {
        assert!(plotted.contains(path), "{plotted:?}");
    }
    // Every plotted field is a property of its topic's JSON schema.
    let topics = naohrl::recording::topics::own_topic_fields();
    for path in plotted {
        let (topic, field) = path.split_once('.').unwrap();
        assert!(
            topics
                .iter()
                .any(|(t, fields)| *t == topic && fields.contains(&field)),
            "{path} is not a recorded field"
        );
    }
}
