//! Trace CSV and plots in the style of the paper's Figure 9 (SVG, no plotting dependency):
//! nominal vs travelled path in XY, EE and hand positions over time, alpha over time.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

use super::sim::{SimRun, TraceRow};
use crate::atomic_file;

/// The trace as CSV.
pub fn trace_csv(run: &SimRun) -> String {
    let mut s = String::from(
        "t,ee_x,ee_y,ee_z,sp_x,sp_y,sp_z,hand_x,hand_y,hand_z,est_x,est_y,est_z,alpha,state,mode,alpha_hat,alpha_sep,off_x,off_y,off_z,alpha_arm,arm_gap,arm_link,q1,q2,q3,q4,q5,q6,q7\n",
    );
    let opt = |s: &mut String, v: Option<nalgebra::Vector3<f64>>| match v {
        Some(v) => {
            let _ = write!(s, ",{:.5},{:.5},{:.5}", v.x, v.y, v.z);
        }
        None => s.push_str(",,,"),
    };
    for r in &run.trace {
        let _ = write!(
            s,
            "{:.3},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5}",
            r.t, r.ee.x, r.ee.y, r.ee.z, r.setpoint.x, r.setpoint.y, r.setpoint.z
        );
        opt(&mut s, r.hand);
        opt(&mut s, r.hand_est);
        let _ = write!(
            s,
            ",{:.5},{},{:?},{:.5},{:.5},{:.5},{:.5},{:.5}",
            r.alpha, r.state, r.mode, r.alpha_hat, r.alpha_sep, r.offset.x, r.offset.y, r.offset.z
        );
        let _ = write!(s, ",{:.5}", r.alpha_arm);
        match r.arm {
            Some((gap, link)) => {
                let _ = write!(s, ",{gap:.5},{}", panda::arm::PANDA_CAPSULES[link].name);
            }
            None => s.push_str(",,"),
        }
        for q in &r.q {
            let _ = write!(s, ",{q:.6}");
        }
        s.push('\n');
    }
    s
}

struct Plot {
    svg: String,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

const W: f64 = 640.0;
const H: f64 = 360.0;
const M: f64 = 48.0;

impl Plot {
    fn new(title: &str, xlabel: &str, ylabel: &str, x: (f64, f64), y: (f64, f64)) -> Self {
        let pad = |(a, b): (f64, f64)| {
            let d = ((b - a) * 0.05).max(1e-6);
            (a - d, b + d)
        };
        let ((x0, x1), (y0, y1)) = (pad(x), pad(y));
        let mut svg = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{}\" y=\"18\" text-anchor=\"middle\" font-size=\"14\">{title}</text>\n<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{xlabel}</text>\n<text x=\"14\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 14 {})\">{ylabel}</text>\n<rect x=\"{M}\" y=\"{M}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"black\"/>\n",
            W / 2.0,
            W / 2.0,
            H - 8.0,
            H / 2.0,
            H / 2.0,
            W - 2.0 * M,
            H - 2.0 * M
        );
        for (v, anchor, px, py) in [
            (x0, "start", M, H - M + 14.0),
            (x1, "end", W - M, H - M + 14.0),
        ] {
            let _ = writeln!(
                svg,
                "<text x=\"{px}\" y=\"{py}\" text-anchor=\"{anchor}\">{v:.2}</text>"
            );
        }
        for (v, py) in [(y0, H - M), (y1, M + 10.0)] {
            let _ = writeln!(
                svg,
                "<text x=\"{}\" y=\"{py}\" text-anchor=\"end\">{v:.2}</text>",
                M - 4.0
            );
        }
        Self {
            svg,
            x0,
            x1,
            y0,
            y1,
        }
    }

    fn px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            M + (x - self.x0) / (self.x1 - self.x0) * (W - 2.0 * M),
            H - M - (y - self.y0) / (self.y1 - self.y0) * (H - 2.0 * M),
        )
    }

    fn line(&mut self, pts: impl Iterator<Item = Option<(f64, f64)>>, colour: &str, dash: bool) {
        let mut d = String::new();
        let mut pen_up = true;
        for p in pts {
            match p {
                Some((x, y)) => {
                    let (a, b) = self.px(x, y);
                    let _ = write!(d, "{}{a:.1},{b:.1} ", if pen_up { "M" } else { "L" });
                    pen_up = false;
                }
                None => pen_up = true,
            }
        }
        let dash = if dash {
            " stroke-dasharray=\"6 4\""
        } else {
            ""
        };
        let _ = writeln!(
            self.svg,
            "<path d=\"{d}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"{dash}/>"
        );
    }

    fn legend(&mut self, items: &[(&str, &str)]) {
        for (i, (name, colour)) in items.iter().enumerate() {
            let y = M + 14.0 + 16.0 * i as f64;
            let x = W - M - 150.0;
            let _ = writeln!(
                self.svg,
                "<line x1=\"{x}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"{colour}\" stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{name}</text>",
                x + 20.0,
                x + 26.0,
                y + 4.0
            );
        }
    }

    fn finish(mut self) -> String {
        self.svg.push_str("</svg>\n");
        self.svg
    }
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    })
}

/// The three plots (XY path, positions over time, alpha over time).
pub fn plots(run: &SimRun) -> [(String, String); 3] {
    let tr: &[TraceRow] = &run.trace;
    // XY: nominal path (dashed), travelled EE, hand.
    let xs = range(
        run.nominal_path
            .iter()
            .map(|p| p.x)
            .chain(tr.iter().map(|r| r.ee.x)),
    );
    let ys = range(
        run.nominal_path
            .iter()
            .map(|p| p.y)
            .chain(tr.iter().map(|r| r.ee.y)),
    );
    let mut xy = Plot::new("Path in the XY plane", "x (m)", "y (m)", xs, ys);
    xy.line(
        run.nominal_path.iter().map(|p| Some((p.x, p.y))),
        "#555",
        true,
    );
    xy.line(tr.iter().map(|r| Some((r.ee.x, r.ee.y))), "#1f77b4", false);
    xy.line(
        tr.iter().map(|r| {
            r.hand
                .filter(|h| h.x >= xs.0 && h.x <= xs.1 && h.y >= ys.0 && h.y <= ys.1)
                .map(|h| (h.x, h.y))
        }),
        "#d62728",
        false,
    );
    xy.legend(&[
        ("nominal", "#555"),
        ("EE (measured)", "#1f77b4"),
        ("hand (true)", "#d62728"),
    ]);
    // Positions over time.
    let t_range = (0.0, tr.last().map_or(1.0, |r| r.t));
    let all = range(
        tr.iter().flat_map(|r| [r.ee.x, r.ee.y, r.ee.z]).chain(
            tr.iter()
                .filter_map(|r| r.hand)
                .flat_map(|h| [h.x, h.y, h.z])
                .filter(|v| v.abs() < 2.0),
        ),
    );
    let mut pos = Plot::new(
        "EE and hand positions",
        "t (s)",
        "position (m)",
        t_range,
        all,
    );
    for (axis, colour) in [(0usize, "#1f77b4"), (1, "#2ca02c"), (2, "#9467bd")] {
        pos.line(tr.iter().map(|r| Some((r.t, r.ee[axis]))), colour, false);
        pos.line(
            tr.iter().map(|r| r.hand.map(|h| (r.t, h[axis]))),
            colour,
            true,
        );
    }
    pos.legend(&[
        ("x (EE solid, hand dashed)", "#1f77b4"),
        ("y", "#2ca02c"),
        ("z", "#9467bd"),
    ]);
    // Alpha.
    let mut al = Plot::new("Speed scale alpha", "t (s)", "alpha", t_range, (0.0, 1.0));
    al.line(tr.iter().map(|r| Some((r.t, r.alpha))), "#ff7f0e", false);
    [
        ("path_xy.svg".into(), xy.finish()),
        ("positions.svg".into(), pos.finish()),
        ("alpha.svg".into(), al.finish()),
    ]
}

/// A scatter plot: `(x, y, highlighted)` points; highlighted ones are drawn large and red and
/// joined in x order.
pub fn scatter(title: &str, xlabel: &str, ylabel: &str, pts: &[(f64, f64, bool)]) -> String {
    let xs = range(pts.iter().map(|p| p.0));
    let ys = range(pts.iter().map(|p| p.1));
    let mut p = Plot::new(title, xlabel, ylabel, xs, ys);
    let mut front: Vec<(f64, f64)> = pts.iter().filter(|q| q.2).map(|q| (q.0, q.1)).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    p.line(front.iter().map(|&q| Some(q)), "#d62728", true);
    for &(x, y, hi) in pts {
        let (a, b) = p.px(x, y);
        let (r, c) = if hi {
            (5.0, "#d62728")
        } else {
            (3.0, "#1f77b4")
        };
        let _ = writeln!(
            p.svg,
            "<circle cx=\"{a:.1}\" cy=\"{b:.1}\" r=\"{r}\" fill=\"{c}\"/>"
        );
    }
    p.legend(&[("Pareto front", "#d62728"), ("grid point", "#1f77b4")]);
    p.finish()
}

/// Write `trace.csv` and the plots into `dir`.
pub fn write(run: &SimRun, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    atomic_file::write(&dir.join("trace.csv"), trace_csv(run).as_bytes())?;
    for (name, svg) in plots(run) {
        atomic_file::write(&dir.join(name), svg.as_bytes())?;
    }
    Ok(())
}
