//! The live view (`run --live`, the `live` feature): a WebSocket client
//! written here from RFC 6455 and the Foxglove WebSocket protocol's spec
//! (text ops `serverInfo`, `advertise`, `subscribe`; binary opcode 1,
//! message data: subscription id u32, log time u64 ns, payload, little
//! endian), not from the server's code, connects to it while a mission
//! runs.
#![cfg(feature = "live")]

mod common;

use common::{scene, scene_path, tidemark};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;
use tidemark::localization::SourceKind;
use tidemark::mission::{ControlNoise, Driver, Mission, MissionConfig, Recorder, Report, TOPICS};

/// A WebSocket client on one TCP stream.
struct Client {
    stream: TcpStream,
}

/// One whole message: its opcode (1 text, 2 binary, 8 close) and payload.
struct Message {
    opcode: u8,
    payload: Vec<u8>,
}

impl Client {
    /// Connects with the `foxglove.sdk.v1` subprotocol; the handshake's
    /// key and accept are RFC 6455's own example (§1.3).
    fn connect(port: u16) -> Client {
        let mut stream = TcpStream::connect(("127.0.0.1", port)).expect("the server listens");
        stream
            .set_read_timeout(Some(Duration::from_secs(60)))
            .unwrap();
        write!(
            stream,
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
             Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        )
        .unwrap();
        let mut head = Vec::new();
        let mut byte = [0u8; 1];
        while !head.ends_with(b"\r\n\r\n") {
            stream
                .read_exact(&mut byte)
                .expect("the handshake's answer");
            head.push(byte[0]);
        }
        let head = String::from_utf8(head).unwrap().to_ascii_lowercase();
        assert!(head.starts_with("http/1.1 101"), "{head}");
        assert!(
            head.contains("sec-websocket-accept: s3pplmbitxaq9kygzzhzrbk+xoo="),
            "{head}"
        );
        assert!(
            head.contains("sec-websocket-protocol: foxglove.sdk.v1"),
            "{head}"
        );
        Client { stream }
    }

    fn read_frame(&mut self) -> (bool, u8, Vec<u8>) {
        let mut h = [0u8; 2];
        self.stream.read_exact(&mut h).expect("a frame");
        let fin = h[0] & 0x80 != 0;
        let opcode = h[0] & 0x0f;
        assert_eq!(h[1] & 0x80, 0, "a server's frames are not masked");
        let len = match h[1] & 0x7f {
            126 => {
                let mut b = [0u8; 2];
                self.stream.read_exact(&mut b).unwrap();
                u16::from_be_bytes(b) as usize
            }
            127 => {
                let mut b = [0u8; 8];
                self.stream.read_exact(&mut b).unwrap();
                u64::from_be_bytes(b) as usize
            }
            n => n as usize,
        };
        let mut payload = vec![0u8; len];
        self.stream.read_exact(&mut payload).unwrap();
        (fin, opcode, payload)
    }

    /// The next whole data message (fragments joined; pings answered).
    fn read(&mut self) -> Message {
        let mut message: Option<Message> = None;
        loop {
            let (fin, opcode, payload) = self.read_frame();
            match opcode {
                9 => self.send(10, &payload),
                10 => {}
                0 => message
                    .as_mut()
                    .expect("a continuation follows a first frame")
                    .payload
                    .extend(payload),
                _ => message = Some(Message { opcode, payload }),
            }
            if fin && opcode != 9 && opcode != 10 {
                return message.expect("a message");
            }
        }
    }

    /// Sends a frame, masked as a client's must be.
    fn send(&mut self, opcode: u8, payload: &[u8]) {
        let mask = [0x37u8, 0xfa, 0x21, 0x3d];
        let mut frame = vec![0x80 | opcode];
        match payload.len() {
            n if n < 126 => frame.push(0x80 | n as u8),
            n if n < 65536 => {
                frame.push(0x80 | 126);
                frame.extend((n as u16).to_be_bytes());
            }
            n => {
                frame.push(0x80 | 127);
                frame.extend((n as u64).to_be_bytes());
            }
        }
        frame.extend(mask);
        frame.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
        self.stream.write_all(&frame).unwrap();
    }

    fn send_json(&mut self, value: &serde_json::Value) {
        self.send(1, value.to_string().as_bytes());
    }
}

fn manual_hover(limit: f64) -> Mission {
    let mut config = MissionConfig::new(SourceKind::Projected, ControlNoise::realistic(), 3);
    config.driver = Driver::Manual;
    config.time_limit = Some(limit);
    Mission::new(&scene("hover_fusion.ron"), None, &config).unwrap()
}

fn strip(r: &Report) -> String {
    let mut r = r.clone();
    r.timing = Default::default();
    r.to_json()
}

fn localhost() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

#[test]
fn the_live_view_advertises_the_channels_delivers_their_messages_and_takes_no_orders() {
    let mut mission = manual_hover(600.0);
    let mut recorder = Recorder::live(localhost(), None, &mission, 1).unwrap();
    let port = recorder.live_port().expect("a live view has a port");
    let mut client = Client::connect(port);

    // serverInfo first: no capability by which a client could act on the
    // mission (publishing, parameters, services, assets).
    let info: serde_json::Value = serde_json::from_slice(&client.read().payload).expect("JSON");
    assert_eq!(info["op"], "serverInfo");
    assert_eq!(info["name"], "tidemark");
    assert_eq!(info["capabilities"], serde_json::json!([]), "{info}");

    // Every topic advertised, with its schema.
    let mut channels: BTreeMap<String, (u64, String)> = BTreeMap::new();
    while channels.len() < TOPICS.len() {
        let m = client.read();
        assert_eq!(m.opcode, 1);
        let op: serde_json::Value = serde_json::from_slice(&m.payload).unwrap();
        if op["op"] == "advertise" {
            for c in op["channels"].as_array().unwrap() {
                channels.insert(
                    c["topic"].as_str().unwrap().to_string(),
                    (
                        c["id"].as_u64().unwrap(),
                        c["schemaName"].as_str().unwrap().into(),
                    ),
                );
            }
        }
    }
    let topics: Vec<&str> = channels.keys().map(String::as_str).collect();
    let mut expected = TOPICS.to_vec();
    expected.sort();
    assert_eq!(topics, expected);
    assert_eq!(channels["/tf"].1, "foxglove.FrameTransforms");
    assert_eq!(channels["/mission"].1, "tidemark.Tick");

    // A second client trying to publish is not listened to: it advertises
    // a channel of its own and sends on it (the server may well drop it).
    let mut intruder = Client::connect(port);
    let _info = intruder.read();
    intruder.send_json(&serde_json::json!({
        "op": "advertise",
        "channels": [{"id": 7, "topic": "/cmd", "encoding": "json", "schemaName": "cmd"}],
    }));
    let mut publish = vec![1u8];
    publish.extend(7u32.to_le_bytes());
    publish.extend(br#"{"wrench":[100,0,0,0,0,0]}"#);
    intruder.send(2, &publish);

    client.send_json(&serde_json::json!({
        "op": "subscribe",
        "subscriptions": [
            {"id": 1, "channelId": channels["/mission"].0},
            {"id": 2, "channelId": channels["/tf"].0},
        ],
    }));
    let reader = std::thread::spawn(move || {
        let mut got: BTreeMap<u32, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
        while got.get(&1).map_or(0, Vec::len) < 200 || !got.contains_key(&2) {
            let m = client.read();
            assert_ne!(m.opcode, 8, "the server closed the connection");
            if m.opcode != 2 {
                continue;
            }
            assert_eq!(m.payload[0], 1, "message data");
            let id = u32::from_le_bytes(m.payload[1..5].try_into().unwrap());
            let time = u64::from_le_bytes(m.payload[5..13].try_into().unwrap());
            got.entry(id)
                .or_default()
                .push((time, m.payload[13..].to_vec()));
        }
        got
    });
    while !mission.finished() {
        mission.step_with(&mut [&mut recorder]).unwrap();
    }
    let got = reader.join().expect("the client read its messages");
    let served = recorder.finish().unwrap();
    assert!(served.messages > 0 && served.bytes == 0);

    // /mission's messages are the ticks, stamped with their simulated time,
    // in order.
    let ticks = &got[&1];
    let mut last = 0.0;
    for (stamp, payload) in ticks {
        let tick: serde_json::Value = serde_json::from_slice(payload).unwrap();
        let t = tick["time"].as_f64().unwrap();
        assert!(
            (t * 1e9 - *stamp as f64).abs() < 1.0,
            "{t} s against {stamp} ns"
        );
        assert!(t >= last);
        last = t;
        assert!(tick["phase"].is_string() && tick["markers_in_view"].is_u64());
    }
    assert!(!got[&2][0].1.is_empty());

    // What the client sent changed nothing: the same mission without a
    // live view reports the same.
    let mut quiet = manual_hover(600.0);
    assert_eq!(strip(&quiet.run().unwrap()), strip(&mission.report()));
}

#[test]
fn a_client_that_stops_reading_or_vanishes_does_not_hold_up_the_mission() {
    let mut mission = manual_hover(1200.0);
    let mut recorder = Recorder::live(localhost(), None, &mission, 1).unwrap();
    let port = recorder.live_port().unwrap();
    // One client subscribes to everything and never reads again; another
    // subscribes and goes away mid-run.
    let mut stalled = Client::connect(port);
    let mut leaving = Client::connect(port);
    let mut ids = Vec::new();
    for c in [&mut stalled, &mut leaving] {
        let _info = c.read();
        let mut seen = Vec::new();
        while seen.len() < TOPICS.len() {
            let op: serde_json::Value = serde_json::from_slice(&c.read().payload).unwrap();
            if op["op"] == "advertise" {
                for ch in op["channels"].as_array().unwrap() {
                    seen.push(ch["id"].as_u64().unwrap());
                }
            }
        }
        let subscriptions: Vec<_> = seen
            .iter()
            .enumerate()
            .map(|(k, id)| serde_json::json!({"id": k, "channelId": id}))
            .collect();
        c.send_json(&serde_json::json!({"op": "subscribe", "subscriptions": subscriptions}));
        ids = seen;
    }
    assert_eq!(ids.len(), TOPICS.len());
    let mut left = Some(leaving);
    while !mission.finished() {
        mission.step_with(&mut [&mut recorder]).unwrap();
        if mission.time() > 300.0 {
            // Gone without a close frame.
            left.take();
        }
    }
    // 1200 simulated seconds of messages (about 97 000) went out past a
    // client whose backlog holds 4096: the mission ran to its end.
    let served = recorder.finish().unwrap();
    assert!(served.messages > 90_000, "{served:?}");
    assert!((mission.time() - 1200.0).abs() < 0.1);
    drop(stalled);
}

#[test]
fn run_live_serves_while_the_mission_runs_and_refuses_a_bad_address() {
    let out = tidemark(&[
        "run",
        &scene_path("hover_fusion.ron"),
        "--localization",
        "projected",
        "--live",
        "127.0.0.1:0",
        "--speed",
        "0",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("live view on ws://127.0.0.1:"), "{stderr}");
    assert!(
        stdout.contains("served") && stdout.contains("messages live"),
        "{stdout}"
    );

    let out = tidemark(&[
        "run",
        &scene_path("hover_fusion.ron"),
        "--localization",
        "projected",
        "--live",
        "nowhere",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--live = nowhere: must be an address"),
        "{stderr}"
    );
}
