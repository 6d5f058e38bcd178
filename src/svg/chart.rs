//! Line charts of time series (speed, heading against time) and the "nice" ticks their
//! axes and the map axes share.

use super::{LegendEntry, LegendSymbol, Margins, Stroke, SvgCanvas, escape, num};
use crate::geom::{Point2, Real};

/// "Nice" tick positions (steps of 1, 2 or 5 times a power of ten) covering `min..max`,
/// about `target` of them.
pub fn nice_ticks(min: Real, max: Real, target: usize) -> Vec<Real> {
    if !(min.is_finite() && max.is_finite()) || max <= min {
        return vec![min];
    }
    let raw = (max - min) / target.max(1) as Real;
    let power = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * power).find(|&s| s >= raw).unwrap_or(10.0 * power);
    let first = (min / step).ceil() as i64;
    let last = (max / step).floor() as i64;
    (first..=last).map(|k| k as Real * step).collect()
}

/// One series of a line chart.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Line style.
    pub stroke: Stroke,
    /// `(x, y)` points in data units, in drawing order.
    pub points: Vec<(Real, Real)>,
}

/// A line chart of time series (e.g. speed and heading against time).
#[derive(Clone, Debug, PartialEq)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// x axis label, with units.
    pub x_label: String,
    /// y axis label, with units.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
}

impl LineChart {
    /// Renders the chart with a plot area of `plot_width_px` x `plot_height_px`.
    ///
    /// ```
    /// use fusion_nav::svg::{LineChart, Series, Stroke};
    /// let chart = LineChart {
    ///     title: "speed".into(),
    ///     x_label: "t (s)".into(),
    ///     y_label: "v (m/s)".into(),
    ///     series: vec![Series {
    ///         name: "v".into(),
    ///         stroke: Stroke::solid("#1f77b4", 1.5),
    ///         points: vec![(0.0, 0.0), (1.0, 0.5), (2.0, 0.8)],
    ///     }],
    /// };
    /// assert!(chart.render(500.0, 200.0).contains("<polyline"));
    /// ```
    pub fn render(&self, plot_width_px: Real, plot_height_px: Real) -> String {
        let finite = |v: &Real| v.is_finite();
        let xs: Vec<Real> =
            self.series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).filter(finite).collect();
        let ys: Vec<Real> =
            self.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).filter(finite).collect();
        let range = |v: &[Real]| {
            let lo = v.iter().copied().fold(Real::INFINITY, Real::min);
            let hi = v.iter().copied().fold(Real::NEG_INFINITY, Real::max);
            if !lo.is_finite() {
                (0.0, 1.0)
            } else if hi - lo < 1e-12 {
                (lo - 0.5, hi + 0.5)
            } else {
                (lo, hi)
            }
        };
        let (x0, x1) = range(&xs);
        let (mut y0, mut y1) = range(&ys);
        let pad = 0.05 * (y1 - y0);
        y0 -= pad;
        y1 += pad;
        let margins = Margins { left: 60.0, right: 20.0, top: 30.0, bottom: 64.0 };
        let mut canvas = SvgCanvas::with_plot_size(
            Point2::new(x0, y0),
            Point2::new(x1, y1),
            plot_width_px,
            plot_height_px,
            margins,
        );
        let axis = Stroke::solid("#000000", 1.0);
        let light = Stroke::solid("#e6e6e6", 1.0);
        for t in nice_ticks(y0, y1, 5) {
            canvas.polyline(&[Point2::new(x0, t), Point2::new(x1, t)], &light);
            let (px, py) = canvas.to_px(Point2::new(x0, t));
            canvas.text(px - 6.0, py + 4.0, &tick_label(t), 11.0, "end");
        }
        for t in nice_ticks(x0, x1, 8) {
            let (px, py) = canvas.to_px(Point2::new(t, y0));
            canvas.polyline(&[Point2::new(t, y0), Point2::new(t, y1)], &light);
            canvas.text(px, py + 16.0, &tick_label(t), 11.0, "middle");
        }
        canvas.rect(Point2::new(x0, y0), Point2::new(x1, y1), "none", Some(&axis));
        for s in &self.series {
            let pts: Vec<Point2> = s
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|p| Point2::new(p.0, p.1))
                .collect();
            canvas.polyline(&pts, &s.stroke);
        }
        let (left, top) = (margins.left, margins.top);
        canvas.text(left + plot_width_px / 2.0, top - 10.0, &self.title, 14.0, "middle");
        canvas.text(left + plot_width_px / 2.0, top + plot_height_px + 34.0, &self.x_label, 12.0, "middle");
        let (lx, ly) = (16.0, top + plot_height_px / 2.0);
        canvas.raw(&format!(
            r#"<text x="{}" y="{}" font-size="12" text-anchor="middle" transform="rotate(-90 {} {})">{}</text>"#,
            num(lx),
            num(ly),
            num(lx),
            num(ly),
            escape(&self.y_label)
        ));
        let entries: Vec<LegendEntry> = self
            .series
            .iter()
            .map(|s| LegendEntry { symbol: LegendSymbol::Line(s.stroke.clone()), label: s.name.clone() })
            .collect();
        canvas.legend(left, top + plot_height_px + 40.0, plot_width_px, &entries);
        canvas.finish()
    }
}

/// A short tick label: integers without decimals, others with up to three.
pub(super) fn tick_label(v: Real) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}
