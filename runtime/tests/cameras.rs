//! `robrl perceive`: perception on recorded cameras. A ROS 2 bag this test writes itself
//! (`sensor_msgs/msg/Image` in CDR: 16UC1 and 32FC1 depth, rgb8 and bgr8 colour) gives the
//! step counts and table readings its frames were drawn with; robrl's own recording of a
//! noisy-camera run gives, step by step, the observations of the live run; a file that is not
//! MCAP, a missing topic, an unsupported encoding and a truncated message are one line each.

use std::collections::BTreeMap;
use std::path::Path;

use rand::SeedableRng;
use robrl_actors::camera::{
    DEPTH_HEIGHT, DEPTH_PIXELS, DEPTH_WIDTH, DepthScene, Illumination, NuisanceConfig,
    PersonInView, RGB_BYTES, RGB_HEIGHT, RGB_WIDTH, SlotContent, TableLayout, TableRenderer,
    render_depth,
};
use robrl_domains::SimulatedDomain;
use robrl_runtime::record::{Recording, Topic};
use robrl_runtime::wire::{EpisodeDone, Observation, ObservationSource, Stream};

mod support;
use support::{assert_success, finish, otd_run, robrl, spawn_up_quiet};

/// The definition `ros2 bag record` stores as the schema of `sensor_msgs/msg/Image`.
const IMAGE_MSG: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
uint8 is_bigendian\nuint32 step\nuint8[] data\n================================================================================\n\
MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";

/// A plain-CDR writer (the test's own, independent of robrl's reader).
struct Cdr {
    out: Vec<u8>,
    little: bool,
}

impl Cdr {
    fn new(little: bool) -> Self {
        Self {
            out: vec![0, u8::from(little), 0, 0],
            little,
        }
    }
    fn u32(&mut self, v: u32) {
        while (self.out.len() - 4) % 4 != 0 {
            self.out.push(0);
        }
        let b = if self.little {
            v.to_le_bytes()
        } else {
            v.to_be_bytes()
        };
        self.out.extend_from_slice(&b);
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }
}

/// An image message as a ROS 2 camera driver publishes it.
struct Image<'a> {
    stamp_ns: u64,
    frame_id: &'a str,
    width: u32,
    height: u32,
    encoding: &'a str,
    big_endian: bool,
    data: Vec<u8>,
}

impl<'a> Image<'a> {
    fn new(
        stamp_ns: u64,
        encoding: &'a str,
        (width, height): (usize, usize),
        big_endian: bool,
        data: Vec<u8>,
    ) -> Self {
        Self {
            stamp_ns,
            frame_id: "camera_link",
            width: width as u32,
            height: height as u32,
            encoding,
            big_endian,
            data,
        }
    }

    /// Its CDR bytes (`little`: the encapsulation's byte order).
    fn cdr(&self, little: bool) -> Vec<u8> {
        let mut w = Cdr::new(little);
        w.u32((self.stamp_ns / 1_000_000_000) as u32);
        w.u32((self.stamp_ns % 1_000_000_000) as u32);
        w.string(self.frame_id);
        w.u32(self.height);
        w.u32(self.width);
        w.string(self.encoding);
        w.out.push(u8::from(self.big_endian));
        w.u32(self.data.len() as u32 / self.height);
        w.u32(self.data.len() as u32);
        w.out.extend_from_slice(&self.data);
        w.out
    }
}

/// A topic's messages: log time and CDR bytes.
type Messages = Vec<(u64, Vec<u8>)>;

/// Changes of the table: when, and the copies on the table per tool.
type Readings = Vec<(u64, Vec<u8>)>;

/// A ROS 2 bag (MCAP, profile ros2) of `topics`, each with its messages.
fn write_bag(path: &Path, topics: &[(&str, Messages)]) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(None)
        .create(file)
        .unwrap();
    let schema = writer
        .add_schema("sensor_msgs/msg/Image", "ros2msg", IMAGE_MSG.as_bytes())
        .unwrap();
    let mut messages = Vec::new();
    for (topic, list) in topics {
        let channel = writer
            .add_channel(schema, topic, "cdr", &BTreeMap::new())
            .unwrap();
        messages.extend(list.iter().map(|(t, bytes)| (*t, channel, bytes)));
    }
    messages.sort_by_key(|(t, channel, _)| (*t, *channel));
    for (sequence, (t, channel_id, bytes)) in messages.into_iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: sequence as u32,
            log_time: t,
            publish_time: t,
        };
        writer.write_to_known_channel(&header, bytes).unwrap();
    }
    writer.finish().unwrap();
}

/// 30 frames per second from 1.7e9 s on.
fn depth_time(i: usize) -> u64 {
    1_700_000_000_000_000_000 + i as u64 * 33_333_333
}

/// 10 frames per second, 5 ms after the depth stream starts.
fn table_time(i: usize) -> u64 {
    1_700_000_000_005_000_000 + i as u64 * 100_000_000
}

/// The depth stream: clear and near spans (a human walking up to the robot and away); returns
/// the frames in millimetres and the time of each approach's first near frame.
fn depth_stream() -> (Vec<Vec<u16>>, Vec<u64>) {
    let spans = [(4, false), (3, true), (5, false), (2, true), (3, false)];
    let spans = spans.iter().chain(&[(3, true), (4, false)]);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let noise = NuisanceConfig::clean().depth;
    let (mut frames, mut approaches) = (Vec::new(), Vec::new());
    for &(n, near) in spans {
        for k in 0..n {
            if near && k == 0 {
                approaches.push(depth_time(frames.len()));
            }
            let scene = DepthScene {
                person: near.then_some(PersonInView {
                    center_x: 80.0,
                    depth_mm: 500,
                }),
                ..DepthScene::EMPTY
            };
            let mut mm = vec![0u16; DEPTH_PIXELS];
            render_depth(&scene, &noise, &mut rng, &mut mm).unwrap();
            frames.push(mm);
        }
    }
    (frames, approaches)
}

/// The table stream: `copies on the table per tool` held for some frames each; returns the
/// frames (rgb8) and, per change, the time of the frame that confirms it (the third alike).
fn table_stream(layout: TableLayout) -> (Vec<Vec<u8>>, Readings) {
    let contents: [(&[u8], usize); 3] = [(&[1, 1, 1], 4), (&[0, 1, 1], 3), (&[0, 1, 0], 5)];
    let mut renderer = TableRenderer::new(layout);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let noise = NuisanceConfig::clean().rgb;
    let (mut frames, mut readings) = (Vec::new(), Vec::new());
    for (on_table, n) in contents {
        let mut scene = layout.full_table();
        for (slot, content) in scene.slots.iter_mut().enumerate().take(layout.n_slots()) {
            if on_table[usize::from(layout.tool_of_slot(slot))] == 0 {
                *content = SlotContent::Empty;
            }
        }
        readings.push((table_time(frames.len() + 2), on_table.to_vec()));
        for _ in 0..n {
            let mut rgb = vec![0u8; RGB_BYTES];
            renderer
                .render(&scene, &Illumination::default(), &noise, &mut rng, &mut rgb)
                .unwrap();
            frames.push(rgb);
        }
    }
    (frames, readings)
}

fn seconds(ns: u64) -> String {
    format!("{}.{:09} s", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// The bag of the first test: depth as 16UC1 (little-endian CDR) and 32FC1 (big-endian CDR
/// and pixels), colour as rgb8 and bgr8; returns what the frames were drawn with.
fn write_camera_bag(path: &Path) -> (Vec<u64>, Readings) {
    let ws = robrl_domains::Otd::new(&[0, 2, 1])
        .unwrap()
        .workspace()
        .clone();
    let layout = TableLayout::new(ws.n_tools, usize::from(ws.copies)).unwrap();
    let (depth, approaches) = depth_stream();
    let (table, readings) = table_stream(layout);
    let depth_msgs = |encoding: &str, little: bool| -> Messages {
        depth
            .iter()
            .enumerate()
            .map(|(i, mm)| {
                let data: Vec<u8> = match encoding {
                    "16UC1" => mm.iter().flat_map(|d| d.to_le_bytes()).collect(),
                    _ => mm
                        .iter()
                        .flat_map(|&d| {
                            let m = if d == 0 {
                                f32::NAN
                            } else {
                                f32::from(d) / 1000.0
                            };
                            m.to_be_bytes()
                        })
                        .collect(),
                };
                let size = (DEPTH_WIDTH, DEPTH_HEIGHT);
                let msg = Image::new(depth_time(i), encoding, size, !little, data);
                // Received 2 ms after capture.
                (depth_time(i) + 2_000_000, msg.cdr(little))
            })
            .collect()
    };
    let table_msgs = |encoding: &str| -> Messages {
        table
            .iter()
            .enumerate()
            .map(|(i, rgb)| {
                let mut data = rgb.clone();
                if encoding == "bgr8" {
                    data.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
                }
                let msg = Image::new(
                    table_time(i),
                    encoding,
                    (RGB_WIDTH, RGB_HEIGHT),
                    false,
                    data,
                );
                (table_time(i) + 3_000_000, msg.cdr(true))
            })
            .collect()
    };
    write_bag(
        path,
        &[
            ("/camera/depth/image_rect_raw", depth_msgs("16UC1", true)),
            ("/camera/depth/image_metres", depth_msgs("32FC1", false)),
            ("/head_camera/rgb/image_raw", table_msgs("rgb8")),
            ("/head_camera/bgr/image_raw", table_msgs("bgr8")),
        ],
    );
    (approaches, readings)
}

fn perceive(file: &Path, args: &[&str]) -> std::process::Output {
    robrl()
        .arg("perceive")
        .arg(file)
        .args(args)
        .output()
        .expect("robrl perceive runs")
}

#[test]
fn a_ros2_bag_gives_the_counts_and_table_readings_its_frames_were_drawn_with() {
    let dir = tempfile::tempdir().unwrap();
    let (config, _) = otd_run(dir.path(), "bag", 2, "");
    let bag = dir.path().join("robot.mcap");
    let (approaches, readings) = write_camera_bag(&bag);
    assert_eq!(approaches.len(), 3);
    let mut want = Vec::new();
    for (k, at) in approaches.iter().enumerate() {
        want.push(format!(
            "approach of human 0 at {}: w_step {}",
            seconds(*at),
            k + 1
        ));
    }
    want.push("w_step of human 0: 3".to_owned());
    for (at, on_table) in &readings {
        want.push(format!(
            "table at {}: on the table {on_table:?}",
            seconds(*at)
        ));
    }
    for (depth, rgb) in [
        ("/camera/depth/image_rect_raw", "/head_camera/rgb/image_raw"),
        ("/camera/depth/image_metres", "/head_camera/bgr/image_raw"),
    ] {
        let output = perceive(
            &bag,
            &[
                "--depth-topic",
                depth,
                "--rgb-topic",
                rgb,
                "--config",
                config.to_str().unwrap(),
            ],
        );
        assert_success(&output, "robrl perceive");
        let stdout = String::from_utf8_lossy(&output.stdout);
        let got: Vec<&str> = stdout
            .lines()
            .filter(|l| {
                l.starts_with("approach") || l.starts_with("w_step") || l.starts_with("table at")
            })
            .collect();
        assert_eq!(got, want, "{depth} and {rgb}:\n{stdout}");
        assert!(
            stdout.contains(&format!(
                "depth {depth}: 24 frame(s), 24 trusted, 0 garbage"
            )),
            "{stdout}"
        );
        assert!(
            stdout.contains(&format!("table {rgb}: 12 frame(s), 12 read, 0 rejected")),
            "{stdout}"
        );
    }
}

#[test]
fn a_noisy_camera_recording_is_perceived_as_the_live_run_perceived_it() {
    let dir = tempfile::tempdir().unwrap();
    let (config, _) = otd_run(dir.path(), "noisy", 2, "\n[world]\ncameras = \"noisy\"\n");
    let file = dir.path().join("noisy.mcap");
    let output = finish(spawn_up_quiet(
        &config,
        &["--record", file.to_str().unwrap()],
    ));
    assert_success(&output, "robrl up --record");
    let recording = Recording::open(&file).unwrap();
    let observed: BTreeMap<(u32, u32), Observation> = recording
        .decode::<Observation>(Topic::Stream(Stream::Observation))
        .unwrap()
        .into_iter()
        .map(|(_, o)| ((o.episode, o.step), o))
        .collect();
    let done: Vec<(u64, EpisodeDone)> = recording
        .decode(Topic::Stream(Stream::EpisodeDone))
        .unwrap();
    let steps: u32 = done.iter().map(|(_, d)| d.steps).sum();
    // Both episodes, and perhaps the first step of the next before the run stopped.
    assert!(observed.len() >= steps as usize && steps > 0);
    assert!(
        observed
            .values()
            .all(|o| o.source == ObservationSource::Perception),
        "the live run's observations are perception's"
    );

    let output = perceive(&file, &[]);
    assert_success(&output, "robrl perceive");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains(&format!(
            "perceived {} step(s) from the recorded frames: every observation equals the recording's",
            observed.len()
        )),
        "{stdout}"
    );
    // A recorded observation that perception on the frames does not give is named: exit 1.
    let mut bytes = std::fs::read(&file).unwrap();
    let needle = b"\"obs\":[";
    let at = bytes
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("an observation's JSON")
        + needle.len();
    bytes[at] = if bytes[at] == b'0' { b'1' } else { b'0' };
    let tampered = dir.path().join("tampered.mcap");
    std::fs::write(&tampered, bytes).unwrap();
    let output = perceive(&tampered, &[]);
    assert_eq!(output.status.code(), Some(1));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.starts_with("differs at episode 0 step 0: recorded observation ["),
        "{stdout}"
    );
}

/// The last line of a failing `robrl perceive`, checked to be its only line on stderr.
fn one_line_error(output: &std::process::Output) -> String {
    assert!(!output.status.success(), "it fails");
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    stderr
}

#[test]
fn bad_input_is_one_line_naming_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let topics = |depth: &'static str| ["--depth-topic", depth, "--rgb-topic", "/rgb"];
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"not a bag at all").unwrap();
    let line = one_line_error(&perceive(&junk, &topics("/depth")));
    assert!(line.contains("junk.mcap: not an MCAP recording"), "{line}");

    let size = (DEPTH_WIDTH, DEPTH_HEIGHT);
    let frame = |encoding, data| Image::new(2_500_000_000, encoding, size, false, data);
    let good = frame("16UC1", vec![0x10; DEPTH_PIXELS * 2]).cdr(true);
    let yuv = frame("yuv422", vec![0x10; DEPTH_PIXELS * 2]).cdr(true);
    let cut = good[..good.len() - 100].to_vec();
    let rgb = Image::new(
        1,
        "rgb8",
        (RGB_WIDTH, RGB_HEIGHT),
        false,
        vec![0; RGB_BYTES],
    )
    .cdr(true);
    let bag = dir.path().join("bad.mcap");
    write_bag(
        &bag,
        &[
            ("/depth", vec![(1, good.clone())]),
            ("/rgb", vec![(1, rgb)]),
            ("/depth_yuv", vec![(1, good.clone()), (2, yuv)]),
            ("/depth_cut", vec![(1, good), (2, cut)]),
        ],
    );
    let line = one_line_error(&perceive(&bag, &topics("/camera/depth")));
    assert!(
        line.contains(
            "bad.mcap: no topic /camera/depth (the file has: /depth, /rgb, /depth_yuv, /depth_cut)"
        ),
        "{line}"
    );
    let line = one_line_error(&perceive(&bag, &topics("/depth_yuv")));
    assert!(
        line.contains(
            "/depth_yuv frame 1 (stamp 2.500000000 s): unsupported encoding \"yuv422\" for the depth camera"
        ),
        "{line}"
    );
    let line = one_line_error(&perceive(&bag, &topics("/depth_cut")));
    assert!(
        line.contains("/depth_cut frame 1: truncated CDR message: data needs 38400 bytes"),
        "{line}"
    );
    let line = one_line_error(&perceive(
        &bag,
        &[&topics("/depth")[..], &["--facing", "1"]].concat(),
    ));
    assert!(
        line.contains("the depth camera cannot face human 1: the workspace has 1"),
        "{line}"
    );
    // A bag is not a robrl recording: without topics there are no steps to perceive.
    let line = one_line_error(&perceive(&bag, &[]));
    assert!(line.contains("no run config in the recording"), "{line}");
}
