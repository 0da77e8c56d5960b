//! `robrl up --live ADDR`: a Foxglove WebSocket client on loopback sees the advertise, subscribes
//! to the depth frames and the actions and receives both while the run goes; the run returns
//! what the same run without the live view does; a bad address is a usage error and an address
//! in use one line and no run.

use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::{Duration, Instant};

use robrl_runtime::record::encode::RawImage;
use robrl_runtime::wire::ActionMsg;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{self, Message, WebSocket};

mod support;
use support::{RUN_LIMIT, assert_success, finish, otd_run, returns, robrl, spawn_up_quiet};

/// A loopback port nothing listens on (as the kernel hands one out).
fn free_port() -> SocketAddr {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
}

/// Connects to the live view at `addr` as Foxglove does, once it listens.
fn connect(addr: SocketAddr, child: &mut std::process::Child) -> WebSocket<TcpStream> {
    let started = Instant::now();
    let stream = loop {
        match TcpStream::connect(addr) {
            Ok(stream) => break stream,
            Err(_) if started.elapsed() < RUN_LIMIT => {
                assert!(child.try_wait().unwrap().is_none(), "robrl up ended early");
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => panic!("the live view never listened on {addr}: {e}"),
        }
    };
    // A stalled server fails the test instead of hanging it.
    stream.set_read_timeout(Some(RUN_LIMIT)).unwrap();
    let mut request = format!("ws://{addr}").into_client_request().unwrap();
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let (ws, response) = tungstenite::client(request, stream).expect("the handshake");
    assert_eq!(
        response.headers()["Sec-WebSocket-Protocol"],
        "foxglove.websocket.v1"
    );
    ws
}

fn text(ws: &mut WebSocket<TcpStream>) -> serde_json::Value {
    match ws.read().expect("a message") {
        Message::Text(text) => serde_json::from_str(text.as_str()).expect("JSON"),
        other => panic!("expected a text message, got {other:?}"),
    }
}

#[test]
fn a_foxglove_client_watches_the_run_and_the_run_returns_what_it_does_unwatched() {
    let dir = tempfile::tempdir().unwrap();
    let (plain, plain_out) = otd_run(dir.path(), "plain", 2, "");
    let output = finish(spawn_up_quiet(&plain, &[]));
    assert_success(&output, "robrl up");
    let want = returns(&plain_out.join("results.json"));

    let (live, live_out) = otd_run(dir.path(), "live", 2, "");
    let addr = free_port();
    let mut child = spawn_up_quiet(&live, &["--live", &addr.to_string()]);
    let mut ws = connect(addr, &mut child);
    let info = text(&mut ws);
    assert_eq!(info["op"], "serverInfo");
    let advertise = text(&mut ws);
    assert_eq!(advertise["op"], "advertise");
    let channel = |topic: &str| {
        let channels = advertise["channels"].as_array().unwrap();
        let c = channels.iter().find(|c| c["topic"] == topic).expect(topic);
        assert_eq!(c["encoding"], "json");
        assert_eq!(c["schemaEncoding"], "jsonschema");
        assert!(c["schema"].as_str().is_some_and(|s| s.starts_with('{')));
        c["id"].as_u64().unwrap()
    };
    let (depth, action) = (channel("/robrl/depth_frame"), channel("/robrl/action"));
    let subscribe = serde_json::json!({"op": "subscribe", "subscriptions": [
        {"id": 10, "channelId": depth}, {"id": 20, "channelId": action}]});
    ws.send(Message::text(subscribe.to_string())).unwrap();

    let (mut image, mut acted) = (None, None);
    while image.is_none() || acted.is_none() {
        let frame = match ws.read().expect("messages while the run goes") {
            Message::Binary(frame) => frame,
            Message::Text(text) => panic!("unexpected {text}"),
            _ => continue,
        };
        assert_eq!(frame[0], 0x01, "messageData");
        let subscription = u32::from_le_bytes(frame[1..5].try_into().unwrap());
        let log_ns = u64::from_le_bytes(frame[5..13].try_into().unwrap());
        assert!(log_ns > 0);
        let payload = &frame[13..];
        match subscription {
            10 => image = Some(serde_json::from_slice::<RawImage>(payload).expect("RawImage")),
            20 => acted = Some(serde_json::from_slice::<ActionMsg>(payload).expect("ActionMsg")),
            other => panic!("subscription {other} was never made"),
        }
    }
    let image = image.unwrap();
    assert_eq!(image.encoding, "16UC1");
    let pixels = image.pixels().expect("the frame's pixels");
    assert_eq!(pixels.len(), (image.width * image.height * 2) as usize);
    assert!(!acted.unwrap().root.is_empty());
    // The client goes; the run goes on without it.
    drop(ws);

    let output = finish(child);
    assert_success(&output, "robrl up --live");
    assert_eq!(returns(&live_out.join("results.json")), want);
    let stderr = String::from_utf8_lossy(&output.stderr);
    let closed = stderr
        .lines()
        .find(|l| l.contains("live view closed"))
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(closed.contains("clients=1"), "{closed}");
}

#[test]
fn a_bad_address_is_a_usage_error_and_one_in_use_is_one_line_and_no_run() {
    let dir = tempfile::tempdir().unwrap();
    let (path, out) = otd_run(dir.path(), "nowhere", 1, "");
    let output = robrl()
        .args(["up", "--quiet", "--config"])
        .arg(&path)
        .args(["--live", "localhost:port"])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr
            .lines()
            .next()
            .is_some_and(|l| l.contains("invalid value 'localhost:port' for '--live")),
        "{stderr}"
    );

    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let output = finish(spawn_up_quiet(&path, &["--live", &addr.to_string()]));
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    let errors: Vec<&str> = stderr.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    assert!(
        errors[0].contains(&format!("live view: cannot listen on {addr}: ")),
        "{stderr}"
    );
    assert!(!out.join("results.json").exists());
}
