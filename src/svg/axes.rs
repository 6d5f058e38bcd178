//! Metre axes and a scale bar for map drawings (issue 18, "pictures with coordinates"), so
//! a start and a goal can be read off a picture without pixel arithmetic.
//!
//! [`SvgCanvas::map_axes`] frames the plot area, ticks its bottom and left edges outwards
//! at "nice" world coordinates with their labels in metres, titles the axes `x (m)` and
//! `y (m)`, and draws a scale bar below the plot at its right end. It draws in the margins
//! [`MAP_AXES_MARGINS`] describes; callers add them to their own.

use super::chart::tick_label;
use super::{Margins, Stroke, SvgCanvas, nice_ticks, num};
use crate::geom::{Point2, Real};

/// The room the map axes take outside the plot area, px: tick labels and the y title on
/// the left, tick labels, the x title and the scale bar below (none above or right).
pub const MAP_AXES_MARGINS: Margins = Margins { left: 56.0, right: 0.0, top: 0.0, bottom: 40.0 };

/// Length of tick marks, px.
const TICK_PX: Real = 5.0;
/// Tick label size, px.
const LABEL_PX: Real = 10.0;

/// The length of a scale bar for a drawing `span_m` wide: 1, 2 or 5 times a power of ten,
/// the largest such length within a fifth of the span.
///
/// ```
/// use fusion_nav::svg::scale_bar_length;
/// assert_eq!(scale_bar_length(20.0), 2.0);
/// assert_eq!(scale_bar_length(49.0), 5.0);
/// assert_eq!(scale_bar_length(3.0), 0.5);
/// ```
pub fn scale_bar_length(span_m: Real) -> Real {
    if !(span_m.is_finite() && span_m > 0.0) {
        return 1.0;
    }
    let target = span_m / 5.0;
    let power = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0].iter().map(|m| m * power).find(|&l| l <= target * (1.0 + 1e-9)).unwrap_or(power)
}

impl SvgCanvas {
    /// Frames the plot area and draws metre axes along its bottom and left edges (ticks
    /// about every 60 px, at least three, labelled in metres), the axis titles, and a scale bar below the
    /// plot at its right end. Needs [`MAP_AXES_MARGINS`] beyond the plot area.
    ///
    /// ```
    /// use fusion_nav::geom::Point2;
    /// use fusion_nav::svg::{MAP_AXES_MARGINS, Margins, SvgCanvas};
    /// let mut canvas = SvgCanvas::new(Point2::new(0.0, 0.0), Point2::new(20.0, 10.0), 400.0, 10.0);
    /// let m = MAP_AXES_MARGINS;
    /// canvas.set_margins(Margins { left: 10.0 + m.left, right: 10.0, top: 10.0, bottom: 10.0 + m.bottom });
    /// canvas.map_axes();
    /// let svg = canvas.finish();
    /// assert!(svg.contains(">x (m)<") && svg.contains(">y (m)<") && svg.contains(">2 m<"));
    /// ```
    pub fn map_axes(&mut self) {
        let (lo, hi) = (self.world_min, self.world_max);
        let (width, height) = (self.plot_width_px, self.plot_height_px);
        let black = Stroke::solid("#000000", 1.0);
        self.rect(lo, hi, "none", Some(&black));
        let mut ticks = String::new();
        for t in nice_ticks(lo.x, hi.x, ((width / 60.0) as usize).clamp(3, 14)) {
            let (x, y) = self.to_px(Point2::new(t, lo.y));
            ticks.push_str(&format!("M{} {}v{}", num(x), num(y), num(TICK_PX)));
            self.text(x, y + TICK_PX + LABEL_PX + 1.0, &tick_label(t), LABEL_PX, "middle");
        }
        for t in nice_ticks(lo.y, hi.y, ((height / 60.0) as usize).clamp(3, 14)) {
            let (x, y) = self.to_px(Point2::new(lo.x, t));
            ticks.push_str(&format!("M{} {}h{}", num(x), num(y), num(-TICK_PX)));
            self.text(x - TICK_PX - 3.0, y + 0.35 * LABEL_PX, &tick_label(t), LABEL_PX, "end");
        }
        self.raw(&format!(r##"<path d="{ticks}" stroke="#000000" stroke-width="1" fill="none"/>"##));
        let (left, bottom) = (self.margins.left, self.margins.top + height);
        let title_y = bottom + TICK_PX + 2.0 * LABEL_PX + 10.0;
        // A narrow plot has no room for the title between its ends and the scale bar.
        if width >= 240.0 {
            self.text(left + width / 2.0, title_y, "x (m)", 11.0, "middle");
        } else {
            self.text(left, title_y, "x (m)", 11.0, "start");
        }
        let (tx, ty) = (left - MAP_AXES_MARGINS.left + 12.0, self.margins.top + height / 2.0);
        self.raw(&format!(
            r#"<text x="{x}" y="{y}" font-size="11" text-anchor="middle" transform="rotate(-90 {x} {y})">y (m)</text>"#,
            x = num(tx),
            y = num(ty),
        ));
        self.scale_bar(left + width, title_y - 4.0, hi.x - lo.x);
    }

    /// A scale bar ending at pixel `(right_px, y_px)`, its length picked for a drawing
    /// `span_m` wide ([`scale_bar_length`]), labelled to its left.
    fn scale_bar(&mut self, right_px: Real, y_px: Real, span_m: Real) {
        let length_m = scale_bar_length(span_m);
        let length_px = length_m * self.scale_x;
        let x0 = right_px - length_px;
        self.raw(&format!(
            r##"<path d="M{x0} {top}v6h{len}v-6" stroke="#000000" stroke-width="1.5" fill="none"/>"##,
            x0 = num(x0),
            top = num(y_px - 3.0),
            len = num(length_px),
        ));
        self.raw(&format!(
            r##"<rect x="{x0}" y="{y}" width="{half}" height="3" fill="#000000"/>"##,
            x0 = num(x0),
            y = num(y_px),
            half = num(length_px / 2.0),
        ));
        let label = format!("{} m", tick_label(length_m));
        self.text(x0 - 6.0, y_px + 4.0, &label, 11.0, "end");
    }
}
