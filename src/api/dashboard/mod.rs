//! The live web dashboard: a hand-written page (HTML, CSS and ES modules) embedded in the
//! binary, plus the third-party graph and chart libraries when the build bundled them
//! (see `build.rs`). It reads only the public API, so it needs no state of its own here.
//!
//! Routes: `/` (the page), `/assets/{file}` (style sheet and top-level modules),
//! `/assets/session/{file}` (the session view's modules) and `/assets/vendor/{file}`
//! (`libs.js` and `libs.css`: the bundle, or, when it was not built, `vendor-absent.js`
//! and an empty style sheet, so the page falls back to its own drawing).
//!
//! Assets are not fingerprinted, so every response says `no-cache` with a strong `ETag`
//! (an FNV-1a hash of the embedded bytes, computed once at first use): browsers
//! revalidate cheaply with `If-None-Match` and never run a stale module against a newer
//! server.

use crate::api::error::ApiError;
use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use sgnav_codec::fnv1a64;
use std::sync::LazyLock;

mod libs {
    include!(concat!(env!("OUT_DIR"), "/dashboard_libs.rs"));
}

const INDEX_HTML: &str = include_str!("index.html");

/// The page loads nothing from elsewhere; the map arrives as a `blob:` URL. Scripts
/// (ES modules) and style sheets come from this origin only; the libraries style elements
/// through the CSSOM, which a CSP does not restrict.
const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
     img-src 'self' blob: data:; connect-src 'self'; base-uri 'none'; form-action 'none'; \
     frame-ancestors 'none'";

const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";

/// Served in place of the bundle when it was not built.
const VENDOR_ABSENT_JS: &str = include_str!("js/vendor-absent.js");
const VENDOR_ABSENT_CSS: &str =
    "/* The dashboard's libraries were not bundled into this build: nothing to style. */\n";

/// `/assets/{file}`.
const TOP: &[(&str, &str, &str)] = &[
    ("style.css", include_str!("style.css"), CSS),
    ("main.js", include_str!("js/main.js"), JS),
    ("api.js", include_str!("js/api.js"), JS),
    ("dom.js", include_str!("js/dom.js"), JS),
    ("sessions.js", include_str!("js/sessions.js"), JS),
    ("fleet.js", include_str!("js/fleet.js"), JS),
    ("metrics.js", include_str!("js/metrics.js"), JS),
    ("charts.js", include_str!("js/charts.js"), JS),
];

/// `/assets/session/{file}`.
const SESSION: &[(&str, &str, &str)] = &[
    ("view.js", include_str!("js/session/view.js"), JS),
    ("stream.js", include_str!("js/session/stream.js"), JS),
    ("timeline.js", include_str!("js/session/timeline.js"), JS),
    ("decision.js", include_str!("js/session/decision.js"), JS),
    ("map.js", include_str!("js/session/map.js"), JS),
    ("graph.js", include_str!("js/session/graph.js"), JS),
    (
        "graph-simple.js",
        include_str!("js/session/graph-simple.js"),
        JS,
    ),
    (
        "node-details.js",
        include_str!("js/session/node-details.js"),
        JS,
    ),
];

struct Asset {
    body: &'static str,
    content_type: &'static str,
    etag: String,
}

impl Asset {
    fn new(body: &'static str, content_type: &'static str) -> Self {
        Self {
            body,
            content_type,
            etag: format!("\"{:016x}\"", fnv1a64(body.as_bytes())),
        }
    }
}

struct Assets {
    index: Asset,
    top: Vec<(&'static str, Asset)>,
    session: Vec<(&'static str, Asset)>,
    vendor: Vec<(&'static str, Asset)>,
}

static ASSETS: LazyLock<Assets> = LazyLock::new(|| {
    let table = |t: &[(&'static str, &'static str, &'static str)]| {
        t.iter()
            .map(|(name, body, ct)| (*name, Asset::new(body, ct)))
            .collect()
    };
    let (js, css) = libs::LIBS.unwrap_or((VENDOR_ABSENT_JS, VENDOR_ABSENT_CSS));
    Assets {
        index: Asset::new(INDEX_HTML, "text/html; charset=utf-8"),
        top: table(TOP),
        session: table(SESSION),
        vendor: vec![
            ("libs.js", Asset::new(js, JS)),
            ("libs.css", Asset::new(css, CSS)),
        ],
    }
});

/// Whether the graph and chart libraries are in this binary, and their size in bytes.
pub fn libraries_bundled() -> Option<usize> {
    libs::LIBS.map(|(js, css)| js.len() + css.len())
}

/// Logs once at start-up which graph drawing the dashboard will use.
pub fn log_libraries() {
    match libraries_bundled() {
        Some(bytes) => tracing::info!(
            bytes,
            "dashboard: graph and chart libraries bundled (cytoscape.js + fcose, uPlot)"
        ),
        None => tracing::warn!(
            "dashboard: graph and chart libraries not bundled into this build; the page uses \
             its simple graph drawing and SVG charts (run scripts/dashboard_libs.sh, then rebuild)"
        ),
    }
}

fn matches_etag(request: &HeaderMap, etag: &str) -> bool {
    request
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(|t| t.trim().trim_start_matches("W/"))
        .any(|t| t == etag || t == "*")
}

fn serve(asset: &Asset, request: &HeaderMap) -> Response {
    let mut headers = HeaderMap::new();
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    if let Ok(v) = HeaderValue::from_str(&asset.etag) {
        headers.insert(header::ETAG, v);
    }
    if matches_etag(request, &asset.etag) {
        return (StatusCode::NOT_MODIFIED, headers).into_response();
    }
    headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(asset.content_type),
    );
    (headers, asset.body).into_response()
}

fn serve_from(
    table: &[(&'static str, Asset)],
    prefix: &str,
    file: &str,
    request: &HeaderMap,
) -> Response {
    match table.iter().find(|(name, _)| *name == file) {
        Some((_, asset)) => serve(asset, request),
        None => ApiError::RouteNotFound(format!("{prefix}{file}")).into_response(),
    }
}

/// `GET /`: the dashboard page.
pub(super) async fn index(request: HeaderMap) -> Response {
    let mut resp = serve(&ASSETS.index, &request);
    resp.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    resp.headers_mut().insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    resp
}

/// `GET /assets/{file}`.
pub(super) async fn asset(Path(file): Path<String>, request: HeaderMap) -> Response {
    serve_from(&ASSETS.top, "/assets/", &file, &request)
}

/// `GET /assets/session/{file}`.
pub(super) async fn session_asset(Path(file): Path<String>, request: HeaderMap) -> Response {
    serve_from(&ASSETS.session, "/assets/session/", &file, &request)
}

/// `GET /assets/vendor/{file}`.
pub(super) async fn vendor_asset(Path(file): Path<String>, request: HeaderMap) -> Response {
    serve_from(&ASSETS.vendor, "/assets/vendor/", &file, &request)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn etag_matching_accepts_lists_weak_tags_and_star() {
        let tag = "\"00000000000000ab\"";
        let mut h = HeaderMap::new();
        assert!(!matches_etag(&h, tag));
        h.insert(
            header::IF_NONE_MATCH,
            HeaderValue::from_static("\"x\", W/\"00000000000000ab\""),
        );
        assert!(matches_etag(&h, tag));
        h.insert(header::IF_NONE_MATCH, HeaderValue::from_static("*"));
        assert!(matches_etag(&h, tag));
        h.insert(header::IF_NONE_MATCH, HeaderValue::from_static("\"other\""));
        assert!(!matches_etag(&h, tag));
    }

    /// Every module a served module imports is served too, under the path it imports.
    #[test]
    fn every_import_resolves_to_a_served_asset() {
        let served = |path: &str| -> bool {
            let (table, file) = if let Some(f) = path.strip_prefix("/assets/session/") {
                (&ASSETS.session, f)
            } else if let Some(f) = path.strip_prefix("/assets/vendor/") {
                (&ASSETS.vendor, f)
            } else if let Some(f) = path.strip_prefix("/assets/") {
                (&ASSETS.top, f)
            } else {
                return false;
            };
            table.iter().any(|(n, _)| *n == file)
        };
        assert!(INDEX_HTML.contains("<script type=\"module\" src=\"/assets/main.js\">"));
        assert!(served("/assets/style.css") && served("/assets/vendor/libs.css"));
        for (base, table) in [
            ("/assets/", &ASSETS.top),
            ("/assets/session/", &ASSETS.session),
        ] {
            for (name, asset) in table.iter() {
                for line in asset.body.lines() {
                    let line = line.trim();
                    let Some(rest) = line
                        .split(" from '")
                        .nth(1)
                        .or_else(|| line.strip_prefix("import '"))
                    else {
                        continue;
                    };
                    let Some(spec) = rest.split('\'').next() else {
                        continue;
                    };
                    let path = if let Some(rel) = spec.strip_prefix("./") {
                        format!("{base}{rel}")
                    } else if let Some(rel) = spec.strip_prefix("../") {
                        format!("/assets/{rel}")
                    } else {
                        spec.to_string()
                    };
                    assert!(
                        served(&path),
                        "{base}{name} imports {spec}, which is not served"
                    );
                }
            }
        }
    }

    #[test]
    fn modules_stay_small_and_hashes_differ() {
        for (name, asset) in ASSETS.top.iter().chain(ASSETS.session.iter()) {
            assert!(
                asset.body.lines().count() <= 600,
                "{name} is over 600 lines"
            );
        }
        let mut tags: Vec<&str> = ASSETS
            .top
            .iter()
            .chain(ASSETS.session.iter())
            .map(|(_, a)| a.etag.as_str())
            .collect();
        let n = tags.len();
        tags.sort_unstable();
        tags.dedup();
        assert_eq!(tags.len(), n);
    }
}
