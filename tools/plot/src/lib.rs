//! The project's one font loader and figure error: every PNG tipguard draws (trials,
//! training and tuning reports, the evaluation's figures, the latency benchmark's) registers
//! its text font here. A crate of its own so a figure needs plotters, not the simulator.

#![forbid(unsafe_code)]
use std::path::PathBuf;
use std::sync::OnceLock;

use plotters::style::FontStyle;

/// Fonts tried, in order, after `$TIPGUARD_FONT` (a path to a TrueType file).
pub const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Why a trial could not be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// No usable TrueType font was found (plotters draws text with a font from a file).
    #[error("no TrueType font found: set TIPGUARD_FONT to a .ttf file (tried {tried:?})")]
    NoFont {
        /// Paths tried.
        tried: Vec<PathBuf>,
    },
    /// Drawing or encoding the PNG failed.
    #[error("cannot draw {}: {message}", path.display())]
    Draw {
        /// The PNG file.
        path: PathBuf,
        /// plotters' description.
        message: String,
    },
}

/// Loads and registers the `sans-serif` font for plotters once per process (the answer is
/// cached); every PNG of the project calls it before drawing text.
pub fn ensure_font() -> Result<(), PlotError> {
    static FONT: OnceLock<Result<(), Vec<PathBuf>>> = OnceLock::new();
    FONT.get_or_init(|| {
        let mut tried: Vec<PathBuf> = std::env::var_os("TIPGUARD_FONT")
            .map(PathBuf::from)
            .into_iter()
            .collect();
        tried.extend(FONT_PATHS.iter().map(PathBuf::from));
        for p in &tried {
            if let Ok(bytes) = std::fs::read(p) {
                // plotters keeps fonts for the life of the process: leaking the one font
                // read is that lifetime, made explicit.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(tried)
    })
    .clone()
    .map_err(|tried| PlotError::NoFont { tried })
}
