//! The page and its scripts, embedded in the binary at build time (nothing is fetched from the
//! internet when the page runs). three.js is vendored unmodified; see `assets/vendor/README.md`
//! for its version and licence.

/// The HTML page.
pub const INDEX_HTML: &str = include_str!("../assets/index.html");
/// The page's script.
pub const VIEW_JS: &str = include_str!("../assets/view.js");
/// three.js 0.187.0, `build/three.module.js`.
pub const THREE_MODULE_JS: &str = include_str!("../assets/vendor/three.module.js");
/// three.js 0.187.0, `build/three.core.js`.
pub const THREE_CORE_JS: &str = include_str!("../assets/vendor/three.core.js");
/// three.js 0.187.0, `examples/jsm/controls/OrbitControls.js`.
pub const ORBIT_CONTROLS_JS: &str = include_str!("../assets/vendor/OrbitControls.js");
/// The three.js version the assets hold.
pub const THREE_VERSION: &str = "0.187.0";
