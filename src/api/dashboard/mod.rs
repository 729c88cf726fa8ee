//! The live web dashboard: a hand-written page (HTML, CSS, vanilla JS) embedded in the
//! binary. It reads only the public API, so it needs no state of its own here.
//!
//! Assets are not fingerprinted, so every response says `no-cache` with a strong `ETag`
//! (a hash of the embedded bytes, computed at compile time): browsers revalidate cheaply
//! with `If-None-Match` and never run a stale script against a newer server.

use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

const INDEX_HTML: &str = include_str!("index.html");
const APP_JS: &str = include_str!("app.js");
const STYLE_CSS: &str = include_str!("style.css");

/// The page loads nothing from elsewhere; the map arrives as a `blob:` URL.
const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; \
     connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

use sgnav_codec::fnv1a64;

struct Asset {
    body: &'static str,
    content_type: &'static str,
    hash: u64,
}

const INDEX: Asset = Asset {
    body: INDEX_HTML,
    content_type: "text/html; charset=utf-8",
    hash: fnv1a64(INDEX_HTML.as_bytes()),
};
const APP: Asset = Asset {
    body: APP_JS,
    content_type: "text/javascript; charset=utf-8",
    hash: fnv1a64(APP_JS.as_bytes()),
};
const STYLE: Asset = Asset {
    body: STYLE_CSS,
    content_type: "text/css; charset=utf-8",
    hash: fnv1a64(STYLE_CSS.as_bytes()),
};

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
    let etag = format!("\"{:016x}\"", asset.hash);
    let mut headers = HeaderMap::new();
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    if let Ok(v) = HeaderValue::from_str(&etag) {
        headers.insert(header::ETAG, v);
    }
    if matches_etag(request, &etag) {
        return (StatusCode::NOT_MODIFIED, headers).into_response();
    }
    headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(asset.content_type),
    );
    (headers, asset.body).into_response()
}

/// `GET /`: the dashboard page.
pub(super) async fn index(request: HeaderMap) -> Response {
    let mut resp = serve(&INDEX, &request);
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

/// `GET /assets/app.js`.
pub(super) async fn app_js(request: HeaderMap) -> Response {
    serve(&APP, &request)
}

/// `GET /assets/style.css`.
pub(super) async fn style_css(request: HeaderMap) -> Response {
    serve(&STYLE, &request)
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

    #[test]
    fn page_references_the_embedded_assets() {
        assert!(INDEX_HTML.contains("/assets/app.js"));
        assert!(INDEX_HTML.contains("/assets/style.css"));
        assert_ne!(APP.hash, STYLE.hash);
    }
}
