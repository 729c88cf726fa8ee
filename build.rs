//! Build script of the `sgnav` binary: embeds the dashboard's third-party libraries when
//! they have been bundled, and builds without them when not.
//!
//! `scripts/dashboard_libs.sh` (run by `scripts/test.sh`) does `npm ci` and `npm run build`
//! in `src/api/dashboard/`, which writes `dist/libs.js` (cytoscape.js with the fcose layout,
//! and uPlot, as one ES module) and `dist/libs.css` from the versions pinned in
//! `package-lock.json`. When both exist this script generates `$OUT_DIR/dashboard_libs.rs`
//! with `LIBS = Some((js, css))` over those files; otherwise `LIBS = None`, the server
//! serves `js/vendor-absent.js` in their place (the dashboard falls back to its simple
//! graph drawing and SVG charts) and says so in its log. No network or npm is needed to
//! build either way.

use std::path::{Path, PathBuf};

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    // `dist/` is always there (it holds a committed .gitignore), so this watches for the
    // bundle appearing, changing or going away without rerunning on every build.
    println!("cargo::rerun-if-changed=src/api/dashboard/dist");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let dist = manifest.join("src/api/dashboard/dist");
    let js = dist.join("libs.js");
    let css = dist.join("libs.css");
    let code = if js.is_file() && css.is_file() {
        format!(
            "/// The bundled dashboard libraries (JS module, CSS), from `src/api/dashboard/dist/`.\n\
             pub const LIBS: Option<(&str, &str)> = Some((include_str!({}), include_str!({})));\n",
            literal(&js),
            literal(&css)
        )
    } else {
        println!(
            "cargo::warning=dashboard libraries not bundled (no src/api/dashboard/dist/libs.js): \
             the dashboard uses its fallback drawing; run scripts/dashboard_libs.sh, then rebuild"
        );
        "/// The bundled dashboard libraries: not built (see build.rs).\n\
         pub const LIBS: Option<(&str, &str)> = None;\n"
            .to_string()
    };
    let out =
        PathBuf::from(std::env::var_os("OUT_DIR").unwrap_or_default()).join("dashboard_libs.rs");
    if let Err(e) = std::fs::write(&out, code) {
        println!("cargo::error=cannot write {}: {e}", out.display());
    }
}

/// `path` as a Rust string literal.
fn literal(path: &Path) -> String {
    format!("{:?}", path.display().to_string())
}
