//! `view` end to end: the binary serves a scene on 127.0.0.1, a headless Chromium loads the
//! page at a chosen frame and shows it; frames over HTTP change with the frame and the
//! exposure and equal, pixel for pixel, the PNGs `play` writes; bad requests get a 4xx with a
//! message. The server and the browser are stopped by their pids (a Drop guard), also when
//! an assertion fails.

use crate::common::temp_dir;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Persistent k-means lights (so frames reuse cached visibility masks) and a per-frame
/// variant; 4 frames of 40×30.
const SCENE: &str = r#"Scene(
    name: "tiny-view",
    camera: (eye: (4.0, 3.0, 6.0), target: (0.0, 0.5, 0.0), fov_y: 40.0, width: 40, height: 30),
    geometry: [
        Plane(center: (0.0, 0.0, 0.0), normal: (0.0, 1.0, 0.0), size: 20.0, albedo: (0.5, 0.5, 0.5)),
        Box(min: (-1.0, 0.0, -1.0), max: (1.0, 1.5, 1.0), albedo: (0.7, 0.3, 0.2)),
    ],
    environment: SunSky(width: 64, height: 32, frames: 4, sun_path: [(90.0, 20.0), (200.0, 40.0)]),
    output: (formats: [Png], exposure: -3.0, tone_map: Aces),
    schedule: (seed: 2, sampler: Importance(samples: 32), clusterer: KMeans(k: 16)),
    variants: [(name: "per-frame", schedule: (seed: 2, sampler: Importance(samples: 32), clusterer: PerFrame))],
)"#;

/// A child process killed (with its process group, for a browser's helpers) when dropped.
struct Killed {
    child: Child,
    group: bool,
}

impl Drop for Killed {
    fn drop(&mut self) {
        if self.group {
            // The group id is the pid of the child we started (`process_group(0)`).
            let _ = Command::new("kill").args(["-KILL", "--", &format!("-{}", self.child.id())]).status();
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Wait for a child to exit, at most `limit`.
fn wait_for(k: &mut Killed, limit: Duration, what: &str) {
    let t0 = Instant::now();
    loop {
        if let Some(status) = k.child.try_wait().unwrap() {
            assert!(status.success(), "{what} exited with {status}");
            return;
        }
        assert!(t0.elapsed() < limit, "{what} did not finish within {limit:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `DIBL_CHROMIUM`, else `chromium` on PATH.
fn chromium() -> PathBuf {
    if let Some(p) = std::env::var_os("DIBL_CHROMIUM") {
        return PathBuf::from(p);
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path).map(|d| d.join("chromium")).find(|p| p.is_file()).unwrap_or_else(|| {
        panic!("the view test needs Chromium: install it (Debian: `apt-get install chromium`; tests/run.sh does) or set DIBL_CHROMIUM to its path")
    })
}

/// A GET over a plain socket: (status, content type, body).
fn get(addr: SocketAddr, path: &str, host: &str) -> (u16, String, Vec<u8>) {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(10)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    write!(s, "GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n").unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let end = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("a response with headers");
    let head = String::from_utf8_lossy(&raw[..end]).into_owned();
    let status = head.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or_else(|| panic!("status line of {head}"));
    let ctype = head
        .lines()
        .find_map(|l| l.split_once(':').filter(|(k, _)| k.eq_ignore_ascii_case("content-type")).map(|(_, v)| v.trim().to_string()))
        .unwrap_or_default();
    (status, ctype, raw[end + 4..].to_vec())
}

fn rgb(png: &[u8]) -> image::RgbImage {
    image::load_from_memory_with_format(png, image::ImageFormat::Png).expect("a PNG").to_rgb8()
}

/// This machine's non-loopback IPv4 address, if it has a route out (a UDP "connect" sends
/// nothing).
fn outside_address() -> Option<std::net::IpAddr> {
    let s = std::net::UdpSocket::bind("0.0.0.0:0").ok()?;
    s.connect("192.0.2.1:9").ok()?;
    let ip = s.local_addr().ok()?.ip();
    (!ip.is_loopback() && !ip.is_unspecified()).then_some(ip)
}

fn play(scene: &Path, variant: &str, out: &Path) {
    let r = Command::new(env!("CARGO_BIN_EXE_dibl-ecs"))
        .args(["play", scene.to_str().unwrap(), "--variant", variant, "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(r.status.success(), "play --variant {variant}: {}", String::from_utf8_lossy(&r.stderr));
}

#[test]
fn view_serves_frames_play_writes_to_a_headless_browser() {
    let browser = chromium();
    let dir = temp_dir("view");
    let scene = dir.join("tiny-view.ron");
    std::fs::write(&scene, SCENE).unwrap();

    let mut server = Killed {
        child: Command::new(env!("CARGO_BIN_EXE_dibl-ecs"))
            .args(["view", scene.to_str().unwrap(), "--port", "0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        group: false,
    };
    let mut line = String::new();
    BufReader::new(server.child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    if line.is_empty() {
        let mut err = String::new();
        server.child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
        panic!("view printed no URL: {err}");
    }
    let url = line.trim().strip_prefix("view: ").unwrap_or_else(|| panic!("unexpected first line {line:?}")).to_string();
    let addr: SocketAddr = url.trim_start_matches("http://").trim_end_matches('/').parse().unwrap();
    let host = addr.to_string();

    // (5) Loopback only: the printed address, and no answer on the machine's other address.
    assert!(addr.ip().is_loopback(), "bound to {addr}");
    if let Some(ip) = outside_address() {
        assert!(
            TcpStream::connect_timeout(&SocketAddr::new(ip, addr.port()), Duration::from_secs(2)).is_err(),
            "the server answers on {ip}, not only on loopback"
        );
    }

    // The scene's description.
    let (status, ctype, body) = get(addr, "/api/scene", &host);
    assert_eq!((status, ctype.as_str()), (200, "application/json"));
    let info: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(info["frames"], 4);
    assert_eq!((info["width"].as_u64(), info["height"].as_u64()), (Some(40), Some(30)));
    assert_eq!(info["exposure"], -3.0);
    assert_eq!(info["variants"], serde_json::json!(["default", "per-frame", "reference"]));

    // (3) Every frame of both variants, asked for out of order, equals play's PNG pixel for
    // pixel; frame 2 also with the scene's exposure given explicitly.
    for variant in ["default", "per-frame"] {
        let out = dir.join(format!("play-{variant}"));
        play(&scene, variant, &out);
        for t in [3, 0, 2, 1] {
            let (status, ctype, png) = get(addr, &format!("/frame?variant={variant}&t={t}"), &host);
            assert_eq!((status, ctype.as_str()), (200, "image/png"), "{}", String::from_utf8_lossy(&png));
            let played = image::open(out.join(format!("frames/{t:04}.png"))).unwrap().to_rgb8();
            assert!(rgb(&png) == played, "view's frame {t} of `{variant}` differs from play's frames/{t:04}.png");
        }
        let (_, _, png) = get(addr, &format!("/frame?variant={variant}&t=2&exposure=-3"), &host);
        let played = image::open(out.join("frames/0002.png")).unwrap().to_rgb8();
        assert!(rgb(&png) == played, "frame 2 of `{variant}` at exposure -3 differs from play's");
    }

    // (2) The picture changes with the frame, and with the exposure.
    let frame = |q: &str| rgb(&get(addr, &format!("/frame?{q}"), &host).2);
    let f0 = frame("t=0");
    let f2 = frame("t=2");
    assert!(f0 != f2, "frames 0 and 2 are the same picture");
    let bright = frame("t=2&exposure=-1");
    let sum = |im: &image::RgbImage| im.as_raw().iter().map(|&b| b as u64).sum::<u64>();
    assert!(sum(&bright) > sum(&f2), "2 stops more exposure is not brighter");

    // (4) Bad requests: a 4xx with a message saying what is wrong; the server keeps serving.
    for (path, code, says) in [
        ("/frame?variant=nope&t=0", 404, "no variant named `nope`"),
        ("/frame?t=4", 404, "frame 4 is out of range"),
        ("/frame?t=-1", 400, "not a frame number"),
        ("/frame?t=1&t=2", 400, "given twice"),
        ("/frame?exposure=bright", 400, "exposure"),
        ("/frame?speed=2", 400, "unknown query parameter `speed`"),
        ("/frame?variant=%zz", 400, "percent escape"),
        ("/?t=99", 404, "out of range"),
        ("/nothing-here", 404, "no page at `/nothing-here`"),
    ] {
        let (status, ctype, body) = get(addr, path, &host);
        let text = String::from_utf8_lossy(&body);
        assert_eq!(status, code, "{path}: {text}");
        assert!(ctype.starts_with("text/plain") && text.contains(says), "{path}: {ctype} {text:?} lacks {says:?}");
    }
    let (status, _, _) = get(addr, "/frame?t=0", "attacker.example:80");
    assert_eq!(status, 403, "a foreign Host header is served");
    assert!(server.child.try_wait().unwrap().is_none(), "the server stopped after bad requests");

    // (1) The page in a real browser, at frame 2: the script ran (body marked ready), and
    // both panes show a decoded 40×30 frame 2 of their variant.
    let page = format!("{url}?t=2&variant=default&variant2=per-frame");
    let profile = dir.join("chromium-profile");
    let headless = |extra: &[&str], stdout: Stdio| {
        let mut c = Command::new(&browser);
        c.args(["--headless=new", "--disable-gpu", "--no-sandbox", "--no-first-run", "--virtual-time-budget=10000"])
            .arg(format!("--user-data-dir={}", profile.display()))
            .args(extra)
            .arg(&page)
            .stdout(stdout)
            .stderr(Stdio::null())
            .process_group(0);
        Killed { child: c.spawn().unwrap_or_else(|e| panic!("starting {}: {e}", browser.display())), group: true }
    };
    let mut dom = headless(&["--dump-dom"], Stdio::piped());
    let mut html = String::new();
    dom.child.stdout.take().unwrap().read_to_string(&mut html).unwrap();
    wait_for(&mut dom, Duration::from_secs(60), "chromium --dump-dom");
    drop(dom);
    assert!(html.contains(r#"data-ready="t=2""#), "the page's script did not finish: {html}");
    for (id, variant) in [("img0", "default"), ("img1", "per-frame")] {
        let tag =
            html.split(&format!(r#"id="{id}""#)).nth(1).and_then(|s| s.split('>').next()).unwrap_or_else(|| panic!("no {id} in {html}"));
        for attr in [r#"data-shown="40x30""#.to_string(), r#"data-t="2""#.into(), format!(r#"data-variant="{variant}""#)] {
            assert!(tag.contains(&attr), "{id} lacks {attr}: {tag}");
        }
    }
    // The screenshot shows the frame: its colours (drawn at integer scale without
    // smoothing) are on the screen.
    let shot = dir.join("shot.png");
    let mut sc = headless(&["--window-size=900,500", &format!("--screenshot={}", shot.display())], Stdio::null());
    wait_for(&mut sc, Duration::from_secs(60), "chromium --screenshot");
    drop(sc);
    let screen = image::open(&shot).unwrap().to_rgb8();
    let on_screen: std::collections::HashSet<[u8; 3]> = screen.pixels().map(|p| p.0).collect();
    let colours: std::collections::HashSet<[u8; 3]> = f2.pixels().map(|p| p.0).collect();
    let shown = colours.iter().filter(|c| on_screen.contains(*c)).count();
    assert!(shown * 10 >= colours.len() * 9, "{shown} of frame 2's {} colours are on the screenshot", colours.len());
    drop(server);
}

#[test]
fn view_drops_other_variants_to_stay_within_the_memory_limit() {
    // Each variant alone fits the limit; two resident at once would not: asking for the
    // second drops the first, which comes back when asked for again.
    use dibl_ecs::budget::Estimate;
    use dibl_ecs::view::Preview;
    let dir = temp_dir("view-memory");
    let scene = crate::common::scene_in(SCENE, &dir);
    let one = ["default", "per-frame"].iter().map(|v| Estimate::of(&scene.clone().with_variant(v).unwrap()).total()).max().unwrap();
    let limited = SCENE.replace(
        "schedule: (seed: 2, sampler: Importance(samples: 32), clusterer: KMeans",
        &format!("input: (max_memory: Some({})), schedule: (seed: 2, sampler: Importance(samples: 32), clusterer: KMeans", one * 3 / 2),
    );
    assert_ne!(limited, SCENE);
    let p = Preview::new(crate::common::scene_in(&limited, &dir), 0).unwrap();
    assert_eq!(p.resident(), ["default"]);
    let a = p.frame_png("default", 1, -3.0).unwrap();
    p.frame_png("per-frame", 1, -3.0).unwrap();
    assert_eq!(p.resident(), ["per-frame"], "the first variant stayed resident beside the second");
    // Preprocessed again, it renders the same frame.
    assert_eq!(p.frame_png("default", 1, -3.0).unwrap(), a);
    // With room for both, both stay.
    let roomy = Preview::new(
        crate::common::scene_in(
            SCENE.replace("clusterer: KMeans(k: 16))", "clusterer: KMeans(k: 16)), input: (max_memory: Some(8000000000))").as_str(),
            &dir,
        ),
        0,
    );
    let roomy = roomy.unwrap();
    roomy.frame_png("per-frame", 0, -3.0).unwrap();
    assert_eq!(roomy.resident(), ["default", "per-frame"]);
}
