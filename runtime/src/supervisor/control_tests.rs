use std::sync::atomic::AtomicU32;

use super::*;
use crate::supervisor::status::{RunInfo, StatusModel};
use crate::wire::Actor;

fn handler(stops: Arc<AtomicU32>, out: &Path) -> Handler {
    let run = RunInfo {
        out: out.to_path_buf(),
        domain: "otd".into(),
        seed: 1,
        episodes: Some(3),
    };
    Handler {
        status: SharedStatus::new(
            StatusModel::new(run, &[Actor::World, Actor::Learner], 2),
            Instant::now(),
        ),
        out: out.to_path_buf(),
        stop: Box::new(move || {
            stops.fetch_add(1, Ordering::Relaxed);
        }),
    }
}

/// The raw reply to `bytes` sent as they are.
fn raw(socket: &Path, bytes: &[u8]) -> serde_json::Value {
    let mut stream = UnixStream::connect(socket).expect("connects");
    stream.write_all(bytes).expect("sent");
    stream
        .shutdown(std::net::Shutdown::Write)
        .expect("shut down");
    let mut reply = String::new();
    stream.read_to_string(&mut reply).expect("a reply");
    serde_json::from_str(&reply).expect("a JSON reply")
}

#[test]
fn status_and_stop_are_answered_and_bad_requests_get_an_error_reply() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let socket = dir.path().join("run").join("control.sock");
    let stops = Arc::new(AtomicU32::new(0));
    let server =
        ControlServer::start(&socket, handler(Arc::clone(&stops), dir.path())).expect("listens");
    let mode = std::fs::metadata(&socket)
        .expect("there")
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o660);
    let dir_mode = std::fs::metadata(socket.parent().expect("a parent"))
        .expect("there")
        .permissions()
        .mode();
    assert_eq!(
        dir_mode & 0o777,
        0o700,
        "a missing runtime directory is private"
    );

    let Reply::Status { status, .. } =
        request(dir.path(), &socket, Request::Status).expect("answered")
    else {
        panic!("not a status reply");
    };
    assert_eq!(status.run.seed, 1);
    assert_eq!(status.episodes_done, 2);
    assert_eq!(status.actors.len(), 2);
    assert_eq!(
        status.snapshot_records, None,
        "no snapshot in the directory"
    );

    for bad in [
        &b"garbage\n"[..],
        b"{\"cmd\":\"reboot\"}\n",
        b"\xff\xfe\n",
        b"",
    ] {
        let reply = raw(&socket, bad);
        assert_eq!(reply["ok"], false, "{bad:?}: {reply}");
        assert!(reply["error"].as_str().is_some_and(|e| !e.is_empty()));
    }
    let oversized = vec![b' '; MAX_REQUEST * 4];
    let reply = raw(&socket, &oversized);
    assert!(
        reply["error"]
            .as_str()
            .is_some_and(|e| e.contains("longer than 4096")),
        "{reply}"
    );
    // A client that sends nothing and keeps the connection open is cut off after the timeout;
    // the server goes on.
    let silent = UnixStream::connect(&socket).expect("connects");
    let mut reply = String::new();
    (&silent)
        .read_to_string(&mut reply)
        .expect("closed by the server");
    assert!(reply.contains("no whole request"), "{reply}");
    assert!(matches!(
        request(dir.path(), &socket, Request::Status),
        Ok(Reply::Status { .. })
    ));

    let Reply::Stopping { pid, .. } =
        request(dir.path(), &socket, Request::Stop).expect("answered")
    else {
        panic!("not a stop reply");
    };
    assert_eq!(pid, std::process::id());
    assert_eq!(stops.load(Ordering::Relaxed), 1);
    drop(server);
    assert!(!socket.exists(), "removed at exit");
    assert!(matches!(
        request(dir.path(), &socket, Request::Status),
        Err(ControlError::NotRunning { .. })
    ));
}

#[test]
fn a_stale_socket_is_replaced_and_a_live_one_refused() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let socket = dir.path().join("control.sock");
    // A listener that is gone leaves its socket file behind, as a killed supervisor does.
    drop(UnixListener::bind(&socket).expect("bound"));
    assert!(socket.exists());
    let stops = Arc::new(AtomicU32::new(0));
    let live = ControlServer::start(&socket, handler(Arc::clone(&stops), dir.path()))
        .expect("the stale socket is replaced");
    let second = ControlServer::start(&socket, handler(stops, dir.path()));
    assert!(
        matches!(second, Err(ControlError::Busy { .. })),
        "a live supervisor's socket is not taken"
    );
    assert!(socket.exists(), "the live one's socket is left alone");
    drop(live);
    assert!(!socket.exists());
}

#[test]
fn nothing_listening_names_the_output_directory_and_the_socket() {
    let error = request(
        Path::new("/srv/out"),
        Path::new("/nonexistent/control.sock"),
        Request::Status,
    )
    .expect_err("nothing listens");
    assert_eq!(
        error.to_string(),
        "no robrl up running for /srv/out (no socket at /nonexistent/control.sock)"
    );
}

#[test]
fn an_existing_runtime_directory_keeps_its_mode() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let run = dir.path().join("run");
    std::fs::create_dir(&run).expect("made");
    std::fs::set_permissions(&run, std::fs::Permissions::from_mode(0o750)).expect("chmod");
    let server = ControlServer::start(
        &run.join("c.sock"),
        handler(Arc::new(AtomicU32::new(0)), dir.path()),
    )
    .expect("listens");
    let mode = std::fs::metadata(&run).expect("there").permissions().mode();
    assert_eq!(mode & 0o777, 0o750);
    drop(server);
}

#[test]
fn a_runtime_directory_too_long_for_a_socket_falls_back_to_the_per_uid_one() {
    use crate::rundir::{Origin, RuntimeDir};
    let out = Path::new("/var/lib/robrl/out");
    let short = RuntimeDir {
        path: "/run/robrl".into(),
        origin: Origin::Systemd,
    };
    assert_eq!(socket_in(&short, 7, out), short.control_socket(out));
    let long = RuntimeDir {
        path: PathBuf::from("/run/user/1000").join("x".repeat(80)),
        origin: Origin::Session,
    };
    assert_eq!(
        socket_in(&long, 7, out),
        RuntimeDir::fallback(7).control_socket(out)
    );
}

#[test]
fn a_runtime_directory_that_is_a_link_is_refused() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let real = dir.path().join("real");
    std::fs::create_dir(&real).expect("made");
    let link = dir.path().join("link");
    std::os::unix::fs::symlink(&real, &link).expect("linked");
    let started = ControlServer::start(
        &link.join("c.sock"),
        handler(Arc::new(AtomicU32::new(0)), dir.path()),
    );
    assert!(matches!(started, Err(ControlError::Io { .. })));
}
