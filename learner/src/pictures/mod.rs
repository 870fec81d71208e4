//! The pictures people look at: playbacks of one rollout ([`playback`]) and the report's
//! line charts ([`charts`]). Both draw with plotters on bitmaps, with an embedded font
//! (DejaVu Sans, assets/DejaVuSans.LICENSE) so that no system font is needed.

pub mod charts;
pub mod playback;

use plotters::style::{FontStyle, RGBColor};
use std::sync::Once;

/// The family name text is drawn with.
pub const FONT: &str = "sans-serif";

/// Registers the embedded font, once per process, before anything draws text.
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/DejaVuSans.ttf");
        if plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_err() {
            unreachable!("the embedded font is a valid TrueType file");
        }
    });
}

/// Distinct colours, for labels and for the methods of a chart.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
