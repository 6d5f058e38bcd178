//! SVG drawing for reports: occupancy maps, searched cells, paths, markers, legends and
//! simple line charts of time series.
//!
//! Pure string building, no I/O. A [`SvgCanvas`] maps a rectangle of world coordinates
//! (x right, y up) onto a pixel plot area (y down) inside margins; every drawing call
//! takes world coordinates except [`SvgCanvas::text`], which takes pixels so that
//! captions and legends can sit in the margins. Cells of large grids are drawn as merged
//! horizontal runs, so a 512 x 512 map stays a few hundred kilobytes.
//!
//! ```
//! use fusion_nav::geom::Point2;
//! use fusion_nav::svg::{Stroke, SvgCanvas};
//! let mut canvas = SvgCanvas::new(Point2::new(0.0, 0.0), Point2::new(10.0, 5.0), 400.0, 20.0);
//! canvas.polyline(&[Point2::new(1.0, 1.0), Point2::new(9.0, 4.0)], &Stroke::solid("#d62728", 2.0));
//! let svg = canvas.finish();
//! assert!(svg.starts_with("<svg") && svg.contains("<polyline"));
//! ```

use std::fmt::Write as _;

use crate::geom::{Point2, Real};
use crate::map::{CellState, OccupancyGrid};

mod axes;
mod chart;

pub use axes::{MAP_AXES_MARGINS, scale_bar_length};
pub use chart::{LineChart, Series, nice_ticks};

/// Formats a coordinate with at most two decimals, trailing zeros dropped.
fn num(v: Real) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".to_string() } else { s.to_string() }
}

/// Escapes text for SVG content and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

/// Pixel margins around the plot area.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    /// Left, px.
    pub left: Real,
    /// Right, px.
    pub right: Real,
    /// Top, px.
    pub top: Real,
    /// Bottom, px.
    pub bottom: Real,
}

impl Margins {
    /// The same margin on every side, px.
    pub fn uniform(px: Real) -> Self {
        Self { left: px, right: px, top: px, bottom: px }
    }
}

/// How a line is drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct Stroke {
    /// Any SVG colour.
    pub color: String,
    /// Width, px.
    pub width_px: Real,
    /// SVG `stroke-dasharray`, e.g. `"6 4"`; `None` for a solid line.
    pub dash: Option<String>,
    /// Opacity, 0..1.
    pub opacity: Real,
}

impl Stroke {
    /// A solid line.
    pub fn solid(color: &str, width_px: Real) -> Self {
        Self { color: color.to_string(), width_px, dash: None, opacity: 1.0 }
    }

    /// A dashed line, `dash` as in SVG's `stroke-dasharray`.
    pub fn dashed(color: &str, width_px: Real, dash: &str) -> Self {
        Self { color: color.to_string(), width_px, dash: Some(dash.to_string()), opacity: 1.0 }
    }

    fn attributes(&self) -> String {
        let mut s = format!(r#"stroke="{}" stroke-width="{}""#, escape(&self.color), num(self.width_px));
        if let Some(dash) = &self.dash {
            let _ = write!(s, r#" stroke-dasharray="{}""#, escape(dash));
        }
        if self.opacity < 1.0 {
            let _ = write!(s, r#" stroke-opacity="{}""#, num(self.opacity));
        }
        s
    }
}

/// Colours of an occupancy map.
#[derive(Clone, Debug, PartialEq)]
pub struct MapStyle {
    /// Free cells (also the background).
    pub free: String,
    /// Occupied cells.
    pub occupied: String,
    /// Unknown cells.
    pub unknown: String,
    /// Thin cell grid lines (drawn only when a cell is at least 10 px wide); `None` for none.
    pub grid_lines: Option<String>,
}

impl Default for MapStyle {
    fn default() -> Self {
        Self {
            free: "#ffffff".into(),
            occupied: "#000000".into(),
            unknown: "#9e9e9e".into(),
            grid_lines: Some("#e0e0e0".into()),
        }
    }
}

/// What a legend entry shows beside its label.
#[derive(Clone, Debug, PartialEq)]
pub enum LegendSymbol {
    /// A short line.
    Line(Stroke),
    /// A filled square.
    Swatch {
        /// Fill colour.
        fill: String,
        /// Outline colour.
        outline: String,
    },
    /// A filled circle.
    Dot {
        /// Fill colour.
        fill: String,
    },
}

/// One legend entry.
#[derive(Clone, Debug, PartialEq)]
pub struct LegendEntry {
    /// The symbol.
    pub symbol: LegendSymbol,
    /// The label.
    pub label: String,
}

/// An SVG document with a world -> pixel transform.
#[derive(Clone, Debug)]
pub struct SvgCanvas {
    world_min: Point2,
    world_max: Point2,
    scale_x: Real,
    scale_y: Real,
    margins: Margins,
    plot_width_px: Real,
    plot_height_px: Real,
    body: String,
}

impl SvgCanvas {
    /// A canvas showing the world rectangle `world_min..world_max` at one scale for both
    /// axes (maps), `plot_width_px` wide, with `margin_px` on every side.
    pub fn new(world_min: Point2, world_max: Point2, plot_width_px: Real, margin_px: Real) -> Self {
        let span_x = (world_max.x - world_min.x).max(1e-9);
        let span_y = (world_max.y - world_min.y).max(1e-9);
        let scale = plot_width_px / span_x;
        Self::with_scales(world_min, world_max, scale, scale, Margins::uniform(margin_px))
            .sized(span_x, span_y)
    }

    /// A canvas with its own scale per axis (charts): the world rectangle fills
    /// `plot_width_px` x `plot_height_px` inside `margins`.
    pub fn with_plot_size(
        world_min: Point2,
        world_max: Point2,
        plot_width_px: Real,
        plot_height_px: Real,
        margins: Margins,
    ) -> Self {
        let span_x = (world_max.x - world_min.x).max(1e-12);
        let span_y = (world_max.y - world_min.y).max(1e-12);
        Self::with_scales(world_min, world_max, plot_width_px / span_x, plot_height_px / span_y, margins)
            .sized(span_x, span_y)
    }

    fn with_scales(
        world_min: Point2,
        world_max: Point2,
        scale_x: Real,
        scale_y: Real,
        margins: Margins,
    ) -> Self {
        Self {
            world_min,
            world_max,
            scale_x,
            scale_y,
            margins,
            plot_width_px: 0.0,
            plot_height_px: 0.0,
            body: String::new(),
        }
    }

    fn sized(mut self, span_x: Real, span_y: Real) -> Self {
        self.plot_width_px = span_x * self.scale_x;
        self.plot_height_px = span_y * self.scale_y;
        self
    }

    /// Replaces the margins (e.g. to make room for a caption below), px.
    pub fn set_margins(&mut self, margins: Margins) {
        self.margins = margins;
    }

    /// The margins, px.
    pub fn margins(&self) -> Margins {
        self.margins
    }

    /// Width of the plot area, px.
    pub fn plot_width_px(&self) -> Real {
        self.plot_width_px
    }

    /// Height of the plot area, px.
    pub fn plot_height_px(&self) -> Real {
        self.plot_height_px
    }

    /// Width of the whole document, px.
    pub fn width_px(&self) -> Real {
        self.margins.left + self.plot_width_px + self.margins.right
    }

    /// Height of the whole document, px.
    pub fn height_px(&self) -> Real {
        self.margins.top + self.plot_height_px + self.margins.bottom
    }

    /// Pixels per world unit along x.
    pub fn scale_x(&self) -> Real {
        self.scale_x
    }

    /// The pixel position of a world point (y flipped).
    pub fn to_px(&self, p: Point2) -> (Real, Real) {
        (
            self.margins.left + (p.x - self.world_min.x) * self.scale_x,
            self.margins.top + (self.world_max.y - p.y) * self.scale_y,
        )
    }

    /// Appends raw SVG markup (escape any text yourself with [`escape`]).
    pub fn raw(&mut self, markup: &str) {
        self.body.push_str(markup);
        self.body.push('\n');
    }

    /// A world-aligned rectangle.
    pub fn rect(&mut self, min: Point2, max: Point2, fill: &str, stroke: Option<&Stroke>) {
        let (x0, y0) = self.to_px(Point2::new(min.x, max.y));
        let (x1, y1) = self.to_px(Point2::new(max.x, min.y));
        let stroke = stroke.map_or_else(|| r#"stroke="none""#.to_string(), Stroke::attributes);
        let _ = writeln!(
            self.body,
            r#"<rect x="{}" y="{}" width="{}" height="{}" fill="{}" {stroke}/>"#,
            num(x0),
            num(y0),
            num(x1 - x0),
            num(y1 - y0),
            escape(fill)
        );
    }

    /// Draws an occupancy grid: free background, occupied and unknown cells as merged
    /// horizontal runs, optional grid lines, and a thin border.
    pub fn grid(&mut self, grid: &OccupancyGrid, style: &MapStyle) {
        let (min, max) = grid.bounds();
        self.rect(min, max, &style.free, None);
        let w = grid.width();
        let cells = grid.cells();
        for (state, fill) in [(CellState::Occupied, &style.occupied), (CellState::Unknown, &style.unknown)] {
            let mask: Vec<bool> = cells.iter().map(|&c| c == state).collect();
            self.runs(grid, &mask, fill, 1.0);
        }
        let res = grid.resolution_m();
        if let Some(color) = &style.grid_lines
            && res * self.scale_x >= 10.0
        {
            let mut d = String::new();
            for x in 1..w {
                let (px, py0) = self.to_px(Point2::new(min.x + x as Real * res, max.y));
                let (_, py1) = self.to_px(Point2::new(min.x, min.y));
                let _ = write!(d, "M{} {}V{}", num(px), num(py0), num(py1));
            }
            for y in 1..grid.height() {
                let (px0, py) = self.to_px(Point2::new(min.x, min.y + y as Real * res));
                let (px1, _) = self.to_px(Point2::new(max.x, min.y));
                let _ = write!(d, "M{} {}H{}", num(px0), num(py), num(px1));
            }
            let _ = writeln!(
                self.body,
                r#"<path d="{d}" stroke="{}" stroke-width="0.5" fill="none" shape-rendering="crispEdges"/>"#,
                escape(color)
            );
        }
        self.rect(min, max, "none", Some(&Stroke::solid("#000000", 1.0)));
    }

    /// Shades the cells of `grid` whose flat indices are listed (e.g. the cells a search
    /// opened), merged into horizontal runs.
    pub fn cells(&mut self, grid: &OccupancyGrid, indices: &[usize], fill: &str, opacity: Real) {
        let mut mask = vec![false; grid.len()];
        for &i in indices {
            if let Some(m) = mask.get_mut(i) {
                *m = true;
            }
        }
        self.runs(grid, &mask, fill, opacity);
    }

    /// One `<path>` of rectangles, one per horizontal run of `mask`.
    fn runs(&mut self, grid: &OccupancyGrid, mask: &[bool], fill: &str, opacity: Real) {
        let (w, res, origin) = (grid.width(), grid.resolution_m(), grid.origin());
        let mut d = String::new();
        for y in 0..grid.height() {
            let row = &mask[y * w..(y + 1) * w];
            let mut x = 0;
            while x < w {
                if !row[x] {
                    x += 1;
                    continue;
                }
                let start = x;
                while x < w && row[x] {
                    x += 1;
                }
                let (x0, y0) =
                    self.to_px(Point2::new(origin.x + start as Real * res, origin.y + (y + 1) as Real * res));
                let (x1, y1) =
                    self.to_px(Point2::new(origin.x + x as Real * res, origin.y + y as Real * res));
                let _ = write!(d, "M{} {}H{}V{}H{}Z", num(x0), num(y0), num(x1), num(y1), num(x0));
            }
        }
        if d.is_empty() {
            return;
        }
        let opacity =
            if opacity < 1.0 { format!(r#" fill-opacity="{}""#, num(opacity)) } else { String::new() };
        let _ = writeln!(
            self.body,
            r#"<path d="{d}" fill="{}"{opacity} stroke="none" shape-rendering="crispEdges"/>"#,
            escape(fill)
        );
    }

    /// A polyline through world points; points within a quarter pixel of the previous
    /// drawn point are skipped (the last point is always drawn).
    pub fn polyline(&mut self, points: &[Point2], stroke: &Stroke) {
        if points.is_empty() {
            return;
        }
        // Points closer than a quarter pixel to the last one drawn add nothing visible.
        let mut pts = String::new();
        let mut last: Option<(Real, Real)> = None;
        for (k, &p) in points.iter().enumerate() {
            let (x, y) = self.to_px(p);
            let is_last = k + 1 == points.len();
            if let Some((lx, ly)) = last
                && !is_last
                && (x - lx).hypot(y - ly) < 0.25
            {
                continue;
            }
            last = Some((x, y));
            let _ = write!(pts, "{},{} ", num(x), num(y));
        }
        let _ = writeln!(
            self.body,
            r#"<polyline points="{}" fill="none" {} stroke-linejoin="round" stroke-linecap="round"/>"#,
            pts.trim_end(),
            stroke.attributes()
        );
    }

    /// Small dots at world points (e.g. a path's vertices), `radius_px` each.
    pub fn dots(&mut self, points: &[Point2], radius_px: Real, fill: &str) {
        for &p in points {
            self.circle(p, radius_px, fill, None);
        }
    }

    /// A circle at a world point with a pixel radius.
    pub fn circle(&mut self, center: Point2, radius_px: Real, fill: &str, stroke: Option<&Stroke>) {
        let (x, y) = self.to_px(center);
        let stroke = stroke.map_or_else(String::new, |s| format!(" {}", s.attributes()));
        let _ = writeln!(
            self.body,
            r#"<circle cx="{}" cy="{}" r="{}" fill="{}"{stroke}/>"#,
            num(x),
            num(y),
            num(radius_px),
            escape(fill)
        );
    }

    /// A circle at a world point with a radius in world units (e.g. a robot's footprint).
    pub fn disc(&mut self, center: Point2, radius: Real, fill: &str, stroke: Option<&Stroke>) {
        self.circle(center, radius * self.scale_x, fill, stroke);
    }

    /// Text at a pixel position; `anchor` is SVG's `text-anchor` (`start`, `middle`, `end`).
    pub fn text(&mut self, x_px: Real, y_px: Real, text: &str, size_px: Real, anchor: &str) {
        let _ = writeln!(
            self.body,
            r#"<text x="{}" y="{}" font-size="{}" text-anchor="{}">{}</text>"#,
            num(x_px),
            num(y_px),
            num(size_px),
            escape(anchor),
            escape(text)
        );
    }

    /// Text at a world position.
    pub fn text_at(&mut self, p: Point2, text: &str, size_px: Real, anchor: &str) {
        let (x, y) = self.to_px(p);
        self.text(x, y, text, size_px, anchor);
    }

    /// A legend of entries laid out left to right from a pixel position, wrapping at
    /// `max_width_px`; returns the pixel height it used.
    pub fn legend(&mut self, x_px: Real, y_px: Real, max_width_px: Real, entries: &[LegendEntry]) -> Real {
        const ROW: Real = 18.0;
        const FONT: Real = 12.0;
        let (mut x, mut y) = (x_px, y_px);
        for entry in entries {
            let width = 28.0 + 6.5 * entry.label.chars().count() as Real + 16.0;
            if x > x_px && x + width > x_px + max_width_px {
                x = x_px;
                y += ROW;
            }
            let mid = y + ROW / 2.0;
            match &entry.symbol {
                LegendSymbol::Line(stroke) => {
                    let _ = writeln!(
                        self.body,
                        r#"<line x1="{}" y1="{}" x2="{}" y2="{}" {}/>"#,
                        num(x),
                        num(mid),
                        num(x + 22.0),
                        num(mid),
                        stroke.attributes()
                    );
                }
                LegendSymbol::Swatch { fill, outline } => {
                    let _ = writeln!(
                        self.body,
                        r#"<rect x="{}" y="{}" width="16" height="12" fill="{}" stroke="{}"/>"#,
                        num(x + 3.0),
                        num(mid - 6.0),
                        escape(fill),
                        escape(outline)
                    );
                }
                LegendSymbol::Dot { fill } => {
                    let _ = writeln!(
                        self.body,
                        r##"<circle cx="{}" cy="{}" r="5" fill="{}" stroke="#000000"/>"##,
                        num(x + 11.0),
                        num(mid),
                        escape(fill)
                    );
                }
            }
            self.text(x + 28.0, mid + FONT * 0.35, &entry.label, FONT, "start");
            x += width;
        }
        y + ROW - y_px
    }

    /// The finished document.
    pub fn finish(self) -> String {
        format!(
            concat!(
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" "#,
                r#"font-family="Helvetica, Arial, sans-serif">"#,
                "\n",
                r##"<rect width="100%" height="100%" fill="#ffffff"/>"##,
                "\n{body}</svg>\n"
            ),
            w = num(self.width_px().ceil()),
            h = num(self.height_px().ceil()),
            body = self.body
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_to_pixel_flips_y() {
        let canvas = SvgCanvas::new(Point2::new(0.0, 0.0), Point2::new(10.0, 5.0), 100.0, 10.0);
        assert_eq!(canvas.to_px(Point2::new(0.0, 5.0)), (10.0, 10.0));
        assert_eq!(canvas.to_px(Point2::new(10.0, 0.0)), (110.0, 60.0));
        assert!((canvas.height_px() - 70.0).abs() < 1e-9);
    }

    #[test]
    fn runs_merge_cells_of_a_row() {
        let grid = OccupancyGrid::from_ascii(&["####..##", "........"], 1.0);
        let mut canvas = SvgCanvas::new(Point2::new(0.0, 0.0), Point2::new(8.0, 2.0), 80.0, 0.0);
        canvas.grid(&grid, &MapStyle { grid_lines: None, ..MapStyle::default() });
        let svg = canvas.finish();
        // Two runs on the top row: x 0..4 and 6..8, top row at pixel y 0..10.
        assert!(svg.contains("M0 0H40V10H0Z"), "{svg}");
        assert!(svg.contains("M60 0H80V10H60Z"), "{svg}");
    }

    #[test]
    fn text_is_escaped() {
        let mut canvas = SvgCanvas::new(Point2::new(0.0, 0.0), Point2::new(1.0, 1.0), 10.0, 0.0);
        canvas.text(0.0, 0.0, "a < b & c", 10.0, "start");
        assert!(canvas.finish().contains("a &lt; b &amp; c"));
    }

    #[test]
    fn ticks_are_nice() {
        assert_eq!(nice_ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = nice_ticks(-0.13, 0.92, 5);
        assert_eq!(t.len(), 2, "{t:?}");
        assert!(t[0].abs() < 1e-12 && (t[1] - 0.5).abs() < 1e-12, "{t:?}");
    }
}
