//! The page, embedded in the binary.

/// The HTML page.
pub const INDEX_HTML: &str = include_str!("../assets/index.html");
/// The page's script.
pub const APP_JS: &str = include_str!("../assets/app.js");
/// The script that draws the simulated cell inside the immersive session.
pub const CELL_JS: &str = include_str!("../assets/cell.js");
