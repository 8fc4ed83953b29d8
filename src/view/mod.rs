//! `dibl-ecs view`: an interactive preview of a scene's sequence in the browser.
//!
//! Each variant's schedule is preprocessed once (sampling, clustering, BVH, primary rays),
//! exactly as `play` runs it, minus the systems whose role is [`Role::Output`] (nothing is
//! written). A frame is rendered when the page asks for it, through the schedule's per-frame
//! systems (activation, cached visibility, shading) at that frame, tone-mapped by the same
//! function `write_frame` uses ([`srgb8_image`]) and encoded as PNG in memory. Frames can be
//! asked for in any order: a persistent light's visibility mask does not depend on when it
//! was traced (static camera and geometry), and every shader seeds by frame, so frame `t`
//! is the picture `play` writes as `frames/<t>.png`.
//!
//! The server ([`serve`]) binds to 127.0.0.1 only and answers:
//! - `/` (`?t=&variant=&variant2=&exposure=`): the page, showing that state at first;
//! - `/api/scene`: JSON with the name, size, frame count, variants, exposure and tone map;
//! - `/frame?variant=&t=&exposure=`: one frame as `image/png` (`variant` default `default`,
//!   `t` default 0, `exposure` default the scene's `output.exposure`, in stops).
//!
//! Bad requests get a 4xx with a plain-text message: 400 malformed query, 404 unknown
//! path, variant or frame, 403 a foreign `Host` (another site's page reaching this server
//! through DNS rebinding), 405 a method other than GET/HEAD.

use crate::color::srgb8_image;
use crate::resources::Resources;
use crate::scene::{Scene, Scoring};
use crate::schedule::{Role, Schedule};
use crate::systems::build_schedule;
use crate::{Error, Result};
use glam::Vec3;
use hecs::World;
use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

/// The page, one static HTML file with its script; `{{…}}` placeholders are filled per request.
const PAGE: &str = include_str!("page.html");

/// Exposures the server accepts, stops: the range of `output.exposure`.
pub const EXPOSURE_RANGE: std::ops::RangeInclusive<f32> = -64.0..=64.0;

/// Default memory for encoded PNGs kept for repeated requests, bytes.
pub const DEFAULT_CACHE_BYTES: usize = 256 << 20;

/// One variant's renderer: its schedule after the preprocess stage, rendering frames on
/// request through the per-frame stage.
pub struct Renderer {
    schedule: Schedule,
    world: World,
    res: Resources,
    /// The memory estimate of this variant's run, bytes (what keeping it resident costs).
    bytes: u64,
}

impl Renderer {
    /// Preprocess `scene` (its selected schedule) as `play` does, without the systems that
    /// write files. Refused, like `play`, when the memory estimate exceeds the limit and
    /// `run.force` is off.
    pub fn new(mut scene: Scene) -> Result<Renderer> {
        scene.run.frames = 0..scene.frame_count;
        scene.run.scoring = Scoring::None;
        let estimate = crate::budget::Estimate::of(&scene);
        if !scene.run.force {
            crate::budget::check(&scene, &estimate)?;
        }
        let bytes = estimate.total();
        let mut schedule = build_schedule(&scene);
        // Only systems that write files have the Output role; the preview writes nothing.
        for stage in [&mut schedule.preprocess, &mut schedule.per_frame, &mut schedule.finish] {
            stage.retain(|s| s.role() != Role::Output);
        }
        let out_dir = crate::app::default_out_dir(&scene);
        let mut res = Resources::new(Arc::new(scene), out_dir);
        let mut world = World::new();
        schedule.run_preprocess(&mut world, &mut res)?;
        Ok(Renderer { schedule, world, res, bytes })
    }

    /// Frame `t`'s linear RGB image (row-major, the camera's size).
    pub fn render(&mut self, t: u32) -> Result<Vec<Vec3>> {
        if t >= self.res.frame_count {
            return Err(Error::value(&self.res.scene.path, "t", format!("frame {t} is outside 0..{}", self.res.frame_count)));
        }
        self.schedule.run_frame(&mut self.world, &mut self.res, t)?;
        // Per-frame statistics are for run reports; a server running for hours drops them.
        self.res.stats.lights_active.clear();
        self.res.stats.shadow_rays.clear();
        self.res.timings.per_frame.clear();
        Ok(self.res.framebuffer.clone())
    }
}

/// A request the server refuses: HTTP status and a message for the user.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refusal {
    /// HTTP status (4xx for the client's mistakes, 500 for a failed render).
    pub status: u16,
    /// Plain-text explanation.
    pub message: String,
}

fn refuse(status: u16, message: impl Into<String>) -> Refusal {
    Refusal { status, message: message.into() }
}

/// Encoded PNGs by (variant index, frame, exposure bits), evicted oldest first beyond a
/// byte budget.
struct PngCache {
    map: HashMap<(usize, u32, u32), Arc<Vec<u8>>>,
    order: VecDeque<(usize, u32, u32)>,
    bytes: usize,
    budget: usize,
}

impl PngCache {
    fn get(&self, k: &(usize, u32, u32)) -> Option<Arc<Vec<u8>>> {
        self.map.get(k).cloned()
    }

    fn put(&mut self, k: (usize, u32, u32), png: Arc<Vec<u8>>) {
        if self.map.contains_key(&k) {
            return;
        }
        self.bytes += png.len();
        self.map.insert(k, png);
        self.order.push_back(k);
        while self.bytes > self.budget {
            let Some(old) = self.order.pop_front() else { break };
            if let Some(v) = self.map.remove(&old) {
                self.bytes -= v.len();
            }
        }
    }
}

/// A scene's preview: one lazily preprocessed [`Renderer`] per variant and a cache of
/// encoded frames.
pub struct Preview {
    scene: Scene,
    /// Variant names: `default`, the scene's variants in file order, then `reference`.
    names: Vec<String>,
    renderers: Vec<Mutex<Option<Renderer>>>,
    cache: Mutex<PngCache>,
    /// The PNG cache's bound, bytes (counted against the memory limit with the variants).
    cache_bytes: usize,
    /// Variant shown first in the left pane.
    first: String,
}

impl Preview {
    /// A preview of `scene`, whose selected variant ([`Scene::variant`]) is preprocessed now
    /// (its errors are the caller's); the others are preprocessed on their first request.
    /// `cache_bytes` bounds the memory of encoded frames kept.
    pub fn new(scene: Scene, cache_bytes: usize) -> Result<Preview> {
        let mut names: Vec<String> = scene.schedules.iter().map(|(n, _)| n.clone()).collect();
        names.push("reference".into());
        let first = scene.variant.clone();
        let renderers: Vec<Mutex<Option<Renderer>>> = names.iter().map(|_| Mutex::new(None)).collect();
        let k = names.iter().position(|n| *n == first).unwrap_or(0);
        *lock(&renderers[k]) = Some(Renderer::new(scene.clone())?);
        let cache = Mutex::new(PngCache { map: HashMap::new(), order: VecDeque::new(), bytes: 0, budget: cache_bytes });
        Ok(Preview { scene, names, renderers, cache, cache_bytes, first })
    }

    /// The variants preprocessed and kept resident now, in menu order.
    pub fn resident(&self) -> Vec<String> {
        (0..self.names.len()).filter(|&k| lock(&self.renderers[k]).is_some()).map(|k| self.names[k].clone()).collect()
    }

    /// The variants a pane can show, in menu order.
    pub fn variants(&self) -> &[String] {
        &self.names
    }

    /// What the page needs to know, as served at `/api/scene`.
    pub fn scene_json(&self) -> serde_json::Value {
        let s = &self.scene;
        serde_json::json!({
            "name": s.name,
            "width": s.camera.width,
            "height": s.camera.height,
            "frames": s.frame_count,
            "variants": self.names,
            "first": self.first,
            "exposure": s.output.exposure,
            "tone_map": format!("{:?}", s.output.tone_map),
        })
    }

    fn variant_index(&self, name: &str) -> std::result::Result<usize, Refusal> {
        self.names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| refuse(404, format!("no variant named `{name}`; known: {}", self.names.join(", "))))
    }

    fn check_frame(&self, t: u32) -> std::result::Result<u32, Refusal> {
        if t < self.scene.frame_count {
            Ok(t)
        } else {
            Err(refuse(404, format!("frame {t} is out of range: the scene has frames 0..{}", self.scene.frame_count)))
        }
    }

    /// Frame `t` of `variant` as PNG bytes, tone-mapped with the scene's tone map at
    /// `exposure` stops; rendered on the first request, then served from memory.
    pub fn frame_png(&self, variant: &str, t: u32, exposure: f32) -> std::result::Result<Arc<Vec<u8>>, Refusal> {
        let k = self.variant_index(variant)?;
        let t = self.check_frame(t)?;
        let key = (k, t, exposure.to_bits());
        if let Some(png) = lock(&self.cache).get(&key) {
            return Ok(png);
        }
        let failed = |e: Error| refuse(500, format!("variant `{variant}`, frame {t}: {e}"));
        let pixels = {
            let mut slot = lock(&self.renderers[k]);
            if slot.is_none() {
                eprintln!("view: preprocessing variant `{variant}`");
                let scene = self.scene.clone().with_variant(variant).map_err(failed)?;
                self.make_room(k, &scene);
                *slot = Some(Renderer::new(scene).map_err(failed)?);
            }
            slot.as_mut().map(|r| r.render(t)).unwrap_or_else(|| Ok(Vec::new())).map_err(failed)?
        };
        let (w, h) = (self.scene.camera.width, self.scene.camera.height);
        let rgb = srgb8_image(&pixels, exposure, self.scene.output.tone_map);
        let mut png = Vec::new();
        image::ImageEncoder::write_image(image::codecs::png::PngEncoder::new(&mut png), &rgb, w, h, image::ExtendedColorType::Rgb8)
            .map_err(|e| refuse(500, format!("encoding frame {t}: {e}")))?;
        let png = Arc::new(png);
        lock(&self.cache).put(key, png.clone());
        Ok(png)
    }

    /// Before variant `k` is preprocessed: when it, the variants kept resident and the PNG
    /// cache would together exceed the memory limit, the other resident variants are dropped
    /// (they are preprocessed again when asked for), so the preview stays within the limit
    /// each variant alone is checked against. A variant busy rendering is left alone.
    fn make_room(&self, k: usize, scene: &Scene) {
        let Some(limit) = crate::budget::limit(scene) else { return };
        if scene.run.force {
            return;
        }
        let need = crate::budget::Estimate::of(scene).total() + self.cache_bytes as u64;
        let others: Vec<usize> = (0..self.renderers.len()).filter(|&j| j != k).collect();
        let resident = |j: usize| self.renderers[j].try_lock().ok().and_then(|s| s.as_ref().map(|r| r.bytes)).unwrap_or(0);
        if need + others.iter().map(|&j| resident(j)).sum::<u64>() <= limit {
            return;
        }
        for j in others {
            if let Ok(mut slot) = self.renderers[j].try_lock() {
                if slot.take().is_some() {
                    eprintln!("view: dropped variant `{}` to stay within the memory limit", self.names[j]);
                }
            }
        }
    }

    /// The page for a query's initial state (`t`, `variant`, `variant2`, `exposure`).
    fn page(&self, q: &Query) -> std::result::Result<String, Refusal> {
        q.only(&["t", "variant", "variant2", "exposure"])?;
        let t = self.check_frame(q.frame()?)?;
        let v0 = q.get("variant").unwrap_or(&self.first).to_string();
        self.variant_index(&v0)?;
        // The right pane starts on another variant when there is one, to compare at once.
        let other = self.names.iter().find(|n| **n != v0 && *n != "reference").unwrap_or(&v0).clone();
        let v1 = q.get("variant2").map(str::to_string).unwrap_or(other);
        self.variant_index(&v1)?;
        let exposure = q.exposure(self.scene.output.exposure)?;
        let src = |v: &str| format!("/frame?variant={}&t={t}&exposure={exposure}", percent_encode(v));
        let init = serde_json::json!({ "scene": self.scene_json(), "t": t, "variants": [v0, v1], "exposure": exposure });
        // `<` escaped so no string in the JSON can close the script element.
        let init = init.to_string().replace('<', "\\u003c");
        Ok(PAGE
            .replace("{{TITLE}}", &html_escape(&self.scene.name))
            .replace("{{SRC0}}", &html_escape(&src(&v0)))
            .replace("{{SRC1}}", &html_escape(&src(&v1)))
            .replace("{{INIT}}", &init))
    }

    /// Answer one request: `(status, content type, body)`. `host` is the request's `Host`
    /// header, `port` the server's.
    pub fn respond(&self, method: &str, url: &str, host: Option<&str>, port: u16) -> (u16, &'static str, Arc<Vec<u8>>) {
        match self.route(method, url, host, port) {
            Ok(r) => r,
            Err(r) => (r.status, "text/plain; charset=utf-8", Arc::new((r.message + "\n").into_bytes())),
        }
    }

    fn route(
        &self,
        method: &str,
        url: &str,
        host: Option<&str>,
        port: u16,
    ) -> std::result::Result<(u16, &'static str, Arc<Vec<u8>>), Refusal> {
        if let Some(h) = host {
            if h != format!("127.0.0.1:{port}") && h != format!("localhost:{port}") {
                return Err(refuse(403, format!("Host `{h}` is not this server (127.0.0.1:{port})")));
            }
        }
        if method != "GET" && method != "HEAD" {
            return Err(refuse(405, format!("method {method} is not supported: use GET")));
        }
        let (path, query) = url.split_once('?').unwrap_or((url, ""));
        let q = Query::parse(query)?;
        match path {
            "/" | "/index.html" => Ok((200, "text/html; charset=utf-8", Arc::new(self.page(&q)?.into_bytes()))),
            "/api/scene" => {
                q.only(&[])?;
                Ok((200, "application/json", Arc::new(self.scene_json().to_string().into_bytes())))
            }
            "/frame" => {
                q.only(&["t", "variant", "exposure"])?;
                let png = self.frame_png(q.get("variant").unwrap_or("default"), q.frame()?, q.exposure(self.scene.output.exposure)?)?;
                Ok((200, "image/png", png))
            }
            _ => Err(refuse(404, format!("no page at `{path}`: try /, /api/scene or /frame?variant=default&t=0"))),
        }
    }
}

/// A poisoned lock (a render that panicked) still holds usable data: the next render
/// starts its frame afresh.
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A parsed query string: percent-decoded `key=value` pairs, each key at most once.
struct Query(Vec<(String, String)>);

impl Query {
    fn parse(q: &str) -> std::result::Result<Query, Refusal> {
        let mut pairs: Vec<(String, String)> = Vec::new();
        for part in q.split('&').filter(|p| !p.is_empty()) {
            let (k, v) = part.split_once('=').ok_or_else(|| refuse(400, format!("malformed query: `{part}` is not key=value")))?;
            let (k, v) = (percent_decode(k)?, percent_decode(v)?);
            if pairs.iter().any(|(p, _)| *p == k) {
                return Err(refuse(400, format!("malformed query: `{k}` is given twice")));
            }
            pairs.push((k, v));
        }
        Ok(Query(pairs))
    }

    fn get(&self, k: &str) -> Option<&str> {
        self.0.iter().find(|(p, _)| p == k).map(|(_, v)| v.as_str())
    }

    fn only(&self, known: &[&str]) -> std::result::Result<(), Refusal> {
        match self.0.iter().find(|(k, _)| !known.contains(&k.as_str())) {
            Some((k, _)) if known.is_empty() => Err(refuse(400, format!("unknown query parameter `{k}`: this path takes none"))),
            Some((k, _)) => Err(refuse(400, format!("unknown query parameter `{k}`; known: {}", known.join(", ")))),
            None => Ok(()),
        }
    }

    fn frame(&self) -> std::result::Result<u32, Refusal> {
        match self.get("t") {
            None => Ok(0),
            Some(v) => v.parse().map_err(|_| refuse(400, format!("malformed query: t=`{v}` is not a frame number (0, 1, …)"))),
        }
    }

    fn exposure(&self, default: f32) -> std::result::Result<f32, Refusal> {
        let Some(v) = self.get("exposure") else { return Ok(default) };
        match v.parse::<f32>() {
            Ok(e) if EXPOSURE_RANGE.contains(&e) => Ok(e),
            _ => Err(refuse(
                400,
                format!(
                    "malformed query: exposure=`{v}` is not a number of stops in {}..={}",
                    EXPOSURE_RANGE.start(),
                    EXPOSURE_RANGE.end()
                ),
            )),
        }
    }
}

fn percent_decode(s: &str) -> std::result::Result<String, Refusal> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'%' => {
                // Two hex digits exactly (`from_str_radix` alone would take `%+1`).
                let hex = b
                    .get(i + 1..i + 3)
                    .filter(|h| h.iter().all(u8::is_ascii_hexdigit))
                    .and_then(|h| std::str::from_utf8(h).ok())
                    .and_then(|h| u8::from_str_radix(h, 16).ok());
                out.push(hex.ok_or_else(|| refuse(400, format!("malformed query: bad percent escape in `{s}`")))?);
                i += 3;
            }
            b'+' => {
                out.push(b' ');
                i += 1;
            }
            c => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).map_err(|_| refuse(400, format!("malformed query: `{s}` is not UTF-8")))
}

fn percent_encode(s: &str) -> String {
    s.bytes()
        .map(|c| match c {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' | b'@' => (c as char).to_string(),
            _ => format!("%{c:02X}"),
        })
        .collect()
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('"', "&quot;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Threads answering requests: a slow render (a variant's first request preprocesses it)
/// does not hold up the page or another variant.
const WORKERS: usize = 4;

/// Serve `preview` on 127.0.0.1:`port` (0 picks a free port) until the process is killed;
/// `ready` gets the bound address once the server accepts connections.
pub fn serve(preview: Arc<Preview>, port: u16, ready: impl FnOnce(SocketAddr)) -> Result<()> {
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    let server =
        tiny_http::Server::http(addr).map_err(|e| Error::System { system: "view", message: format!("cannot listen on {addr}: {e}") })?;
    let bound = server
        .server_addr()
        .to_ip()
        .ok_or_else(|| Error::System { system: "view", message: "the server is not on an IP socket".into() })?;
    ready(bound);
    let server = Arc::new(server);
    let workers: Vec<_> = (0..WORKERS)
        .map(|_| {
            let (server, preview) = (server.clone(), preview.clone());
            std::thread::spawn(move || {
                for req in server.incoming_requests() {
                    answer(&preview, req, bound.port());
                }
            })
        })
        .collect();
    for w in workers {
        let _ = w.join();
    }
    Ok(())
}

fn answer(preview: &Preview, req: tiny_http::Request, port: u16) {
    let host = req.headers().iter().find(|h| h.field.equiv("Host")).map(|h| h.value.as_str().to_string());
    let method = req.method().as_str().to_string();
    let url = req.url().to_string();
    // A panic in a render answers 500 instead of taking the worker thread down.
    let (status, ctype, body) =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| preview.respond(&method, &url, host.as_deref(), port)))
            .unwrap_or_else(|_| (500, "text/plain; charset=utf-8", Arc::new(b"the renderer failed (see the server's stderr)\n".to_vec())));
    let headers = [("Content-Type", ctype), ("Cache-Control", "no-cache"), ("X-Content-Type-Options", "nosniff")];
    let mut resp = tiny_http::Response::from_data(body.as_slice()).with_status_code(status);
    for (k, v) in headers {
        if let Ok(h) = tiny_http::Header::from_bytes(k.as_bytes(), v.as_bytes()) {
            resp.add_header(h);
        }
    }
    // The client may have gone (a scrub replaced the request): nothing to do about it.
    let _ = req.respond(resp);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queries_parse_strictly() {
        let q = Query::parse("t=3&variant=is%4016&exposure=-2.5").unwrap();
        assert_eq!(q.get("variant"), Some("is@16"));
        assert_eq!(q.frame().unwrap(), 3);
        assert_eq!(q.exposure(0.0).unwrap(), -2.5);
        for bad in ["t", "t=1&t=2", "variant=%zz", "variant=%ff"] {
            assert_eq!(Query::parse(bad).map(|_| ()).unwrap_err().status, 400, "{bad}");
        }
        for bad in ["t=-1", "t=x", "exposure=nan", "exposure=1e9"] {
            let q = Query::parse(bad).unwrap();
            assert!(q.frame().is_err() || q.exposure(0.0).is_err(), "{bad}");
        }
        assert_eq!(percent_decode(&percent_encode("a b&c<\"é")).unwrap(), "a b&c<\"é");
    }
}
