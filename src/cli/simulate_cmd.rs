//! `stance simulate`: one 200 ms forward simulation from a heel-strike state under given
//! controls, written as OpenSim `.mot`/`.sto`, CSV and PNG plots.
//!
//! Frames and signs of the outputs:
//! - coordinates: the model's own (see `stance check`), angles in degrees, translations in m;
//! - ground reaction force: the force of the ground on the model, N, in the model's world
//!   frame (x to the subject's right in the neutral posture, y forward, z up; floor z = 0).
//!   Centre of pressure in m on the floor (0 while Fz <= 10 N); torque is the vertical free
//!   moment about the centre of pressure, N m (+ counter-clockwise seen from above);
//! - knee loads: the external load on tibia, talus and foot reduced to the knee centre, in
//!   tibia axes (the model's `knee_load` frame): +y anterior drawer force, +y varus moment,
//!   +z internal rotation moment (right leg).

use crate::cli::check::load;
use crate::cli::output::write_atomic;
use crate::cli::simfiles::{read_controls, read_heelstrike, HeelStrike};
use plotters::coord::Shift;
use plotters::prelude::*;
use stance_model::{AxisKind, Model};
use stance_runtime::contact::centre_of_pressure;
use stance_runtime::simulate::{RunConfig, SimulationError, Simulator, Trajectory};
use stance_runtime::{Dynamics, GenericDynamics, Stats};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The bundled reference model.
pub fn default_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("model/mclean2003.yaml")
}

/// The bundled sidestep controls (a plausible default chosen by stance, not measured).
pub fn default_controls() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sidestep/controls.yaml")
}

/// The bundled sidestep heel-strike state (a plausible default chosen by stance, not measured).
pub fn default_initial() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sidestep/heelstrike.yaml")
}

/// A finished run with the outputs derived from it.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub traj: Trajectory,
    /// Per sample: centre of pressure on the floor (world, m), zero while Fz <= 10 N.
    pub cop: Vec<[f64; 3]>,
    /// Per sample: vertical free moment about the centre of pressure, N m.
    pub free_moment: Vec<f64>,
    /// Per sample: height of the lowest contact point, m (negative: below the floor).
    pub lowest_contact_z: Vec<f64>,
    /// `generated` or `generic`.
    pub engine: &'static str,
    /// Wall-clock time of the integration, s.
    pub seconds: f64,
}

impl Outcome {
    pub fn stats(&self) -> Stats {
        self.traj.stats
    }
}

/// Simulates with any dynamics and derives centre of pressure and penetration.
pub fn simulate_with<D: Dynamics>(
    dynamics: &D,
    model: &Model,
    heel: &HeelStrike,
    cfg: &RunConfig,
    engine: &'static str,
) -> Result<Outcome, SimulationError> {
    let mut sim = Simulator::new(model, dynamics);
    let mut traj = Trajectory::default();
    let start = Instant::now();
    sim.run(cfg, &heel.q, &heel.u, &mut traj)?;
    let seconds = start.elapsed().as_secs_f64();
    let nq = model.nq();
    let nc = model.contact_points.len();
    let all: Vec<usize> = (0..nc).collect();
    let mut ws = dynamics.workspace();
    let (mut pos, mut vel) = (vec![0.0; 3 * nc], vec![0.0; 3 * nc]);
    let mut out = Outcome {
        cop: Vec::with_capacity(traj.len()),
        free_moment: Vec::with_capacity(traj.len()),
        lowest_contact_z: Vec::with_capacity(traj.len()),
        traj,
        engine,
        seconds,
    };
    for k in 0..out.traj.len() {
        let q = &out.traj.q[nq * k..nq * (k + 1)];
        let u = &out.traj.u[nq * k..nq * (k + 1)];
        dynamics.contact_points(&mut ws, q, u, &mut pos, &mut vel);
        out.lowest_contact_z
            .push(pos.chunks(3).map(|p| p[2]).fold(f64::INFINITY, f64::min));
        let forces = &out.traj.contact_force[3 * nc * k..3 * nc * (k + 1)];
        match centre_of_pressure(&pos, forces, &all) {
            Some(c) if c.force[2] > 10.0 => {
                out.cop.push(c.point);
                out.free_moment.push(c.free_moment);
            }
            _ => {
                out.cop.push([0.0; 3]);
                out.free_moment.push(0.0);
            }
        }
    }
    Ok(out)
}

struct Run<'a> {
    model: &'a Model,
    heel: &'a HeelStrike,
    cfg: &'a RunConfig,
}

impl stance_generated::Visitor for Run<'_> {
    type Output = Result<Outcome, SimulationError>;
    fn visit<D: Dynamics>(self, d: &D) -> Self::Output {
        simulate_with(d, self.model, self.heel, self.cfg, "generated")
    }
}

/// Simulates with the generated code of the model (with this model's numbers), or with
/// the generic dynamics when no code was generated for a model of that name or that code
/// does not fit the file's tree (see [`engine_note`]).
pub fn simulate(
    model: &Model,
    heel: &HeelStrike,
    cfg: &RunConfig,
) -> Result<Outcome, SimulationError> {
    match stance_generated::visit_param(model, Run { model, heel, cfg }) {
        Some(Ok(r)) => r,
        _ => simulate_with(
            &GenericDynamics::new(model.clone()),
            model,
            heel,
            cfg,
            "generic",
        ),
    }
}

/// Model, heel-strike state and run configuration read from their files.
pub fn load_inputs(
    model: &Path,
    controls: &Path,
    initial: &Path,
) -> Result<(Model, HeelStrike, RunConfig), String> {
    let model = load(model)?;
    let heel = read_heelstrike(initial, &model)?;
    let cfg = read_controls(controls, &model)?.run_config(&model);
    Ok((model, heel, cfg))
}

/// Body weight of the model, N.
pub fn body_weight(model: &Model) -> f64 {
    model.segments.iter().map(|s| s.mass).sum::<f64>() * model.gravity.norm()
}

/// Index and value of the largest entry of `v`.
fn peak(v: impl Iterator<Item = f64>) -> (usize, f64) {
    v.enumerate().fold(
        (0, f64::NEG_INFINITY),
        |b, (i, x)| if x > b.1 { (i, x) } else { b },
    )
}

fn column<'a>(flat: &'a [f64], width: usize, j: usize) -> impl Iterator<Item = f64> + 'a {
    flat.chunks(width).map(move |r| r[j])
}

/// A coordinate's value in output units: degrees for angles, m for translations.
fn display_value(model: &Model, c: usize, x: f64) -> f64 {
    match model.coordinates[c].kind {
        AxisKind::Revolute => x.to_degrees(),
        AxisKind::Prismatic => x,
    }
}

fn unit(model: &Model, c: usize) -> &'static str {
    match model.coordinates[c].kind {
        AxisKind::Revolute => "deg",
        AxisKind::Prismatic => "m",
    }
}

/// A table: header names and rows.
struct Table {
    /// OpenSim column labels (no spaces).
    labels: Vec<String>,
    /// CSV header cells with units and signs.
    csv_header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Table {
    /// OpenSim storage text: `name`, `version=1`, `nRows`, `nColumns` (time included),
    /// `inDegrees`, free comment lines (without '='), `endheader`, tab-separated columns.
    fn opensim(&self, name: &str, in_degrees: bool, comments: &[String]) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{name}");
        let _ = writeln!(s, "version=1");
        let _ = writeln!(s, "nRows={}", self.rows.len());
        let _ = writeln!(s, "nColumns={}", self.labels.len());
        let _ = writeln!(s, "inDegrees={}", if in_degrees { "yes" } else { "no" });
        for c in comments {
            let _ = writeln!(s, "{}", c.replace('=', " is "));
        }
        let _ = writeln!(s, "endheader");
        let _ = writeln!(s, "{}", self.labels.join("\t"));
        for r in &self.rows {
            let cells: Vec<String> = r.iter().map(|x| format!("{x:.6}")).collect();
            let _ = writeln!(s, "{}", cells.join("\t"));
        }
        s
    }

    fn csv(&self) -> String {
        let quote = |h: &String| {
            if h.contains([',', '"']) {
                format!("\"{}\"", h.replace('"', "\"\""))
            } else {
                h.clone()
            }
        };
        let mut s = String::new();
        let header: Vec<String> = self.csv_header.iter().map(quote).collect();
        let _ = writeln!(s, "{}", header.join(","));
        for r in &self.rows {
            let cells: Vec<String> = r.iter().map(|x| format!("{x:.6}")).collect();
            let _ = writeln!(s, "{}", cells.join(","));
        }
        s
    }
}

fn coordinates_table(model: &Model, o: &Outcome) -> Table {
    let nq = model.nq();
    let mut labels = vec!["time".to_string()];
    let mut csv_header = vec!["time_s".to_string()];
    for (i, c) in model.coordinates.iter().enumerate() {
        labels.push(c.name.clone());
        csv_header.push(format!("{}_{} (+ {})", c.name, unit(model, i), c.positive));
    }
    let rows = (0..o.traj.len())
        .map(|k| {
            let mut r = vec![o.traj.time[k]];
            r.extend((0..nq).map(|c| display_value(model, c, o.traj.q[nq * k + c])));
            r
        })
        .collect();
    Table {
        labels,
        csv_header,
        rows,
    }
}

fn grf_table(o: &Outcome) -> Table {
    let labels = [
        "time",
        "ground_force_vx",
        "ground_force_vy",
        "ground_force_vz",
        "ground_force_px",
        "ground_force_py",
        "ground_force_pz",
        "ground_torque_x",
        "ground_torque_y",
        "ground_torque_z",
    ];
    let csv_header = [
        "time_s",
        "ground_force_x_N (+right)",
        "ground_force_y_N (+forward)",
        "ground_force_z_N (+up)",
        "cop_x_m (+right; 0 while Fz <= 10 N)",
        "cop_y_m (+forward; 0 while Fz <= 10 N)",
        "cop_z_m (floor)",
        "ground_torque_x_Nm (0: free moment only)",
        "ground_torque_y_Nm (0: free moment only)",
        "free_moment_z_Nm (+counter-clockwise seen from above)",
    ];
    let rows = (0..o.traj.len())
        .map(|k| {
            let f = &o.traj.grf[3 * k..3 * k + 3];
            let p = o.cop[k];
            vec![
                o.traj.time[k],
                f[0],
                f[1],
                f[2],
                p[0],
                p[1],
                p[2],
                0.0,
                0.0,
                o.free_moment[k],
            ]
        })
        .collect();
    Table {
        labels: labels.iter().map(|s| s.to_string()).collect(),
        csv_header: csv_header.iter().map(|s| s.to_string()).collect(),
        rows,
    }
}

const KNEE_LABELS: [(&str, &str); 6] = [
    ("knee_force_x", "knee_force_x_N (+lateral: tibia +x)"),
    ("knee_anterior_drawer", "knee_anterior_drawer_N (+anterior)"),
    ("knee_force_z", "knee_force_z_N (+proximal: tibia +z)"),
    ("knee_moment_x", "knee_moment_x_Nm (+extension: tibia +x)"),
    ("knee_varus_moment", "knee_varus_moment_Nm (+varus)"),
    (
        "knee_internal_rotation_moment",
        "knee_internal_rotation_moment_Nm (+internal rotation)",
    ),
];

fn loads_table(model: &Model, o: &Outcome) -> Table {
    let nm = model.muscles.len();
    let has_knee = !o.traj.knee.is_empty();
    let mut labels = vec!["time".to_string()];
    let mut csv_header = vec!["time_s".to_string()];
    if has_knee {
        for (l, h) in KNEE_LABELS {
            labels.push(l.to_string());
            csv_header.push(h.to_string());
        }
    }
    for m in &model.muscles {
        labels.push(format!("{}_activation", m.name));
        csv_header.push(format!("{}_activation (0..1)", m.name));
    }
    for m in &model.muscles {
        labels.push(format!("{}_force", m.name));
        csv_header.push(format!("{}_force_N (tension >= 0)", m.name));
    }
    let rows = (0..o.traj.len())
        .map(|k| {
            let mut r = vec![o.traj.time[k]];
            if has_knee {
                r.extend_from_slice(&o.traj.knee[6 * k..6 * k + 6]);
            }
            r.extend_from_slice(&o.traj.activation[nm * k..nm * (k + 1)]);
            r.extend_from_slice(&o.traj.muscle_force[nm * k..nm * (k + 1)]);
            r
        })
        .collect();
    Table {
        labels,
        csv_header,
        rows,
    }
}

// ---------------------------------------------------------------------------------------
// Plots

const FONT: &str = "sans-serif";

/// Registers the font compiled into the binary (DejaVu Sans, from the `dejavu` crate)
/// with plotters' ab_glyph text renderer: no system fonts are needed.
pub(crate) fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("cannot load the plot font (DejaVu Sans compiled into stance)".into())
    }
}

pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Padding of a y axis over data in [lo, hi]. A constant series (a locked coordinate) gets
/// a readable range instead of one so narrow that every tick shows the same rounded value.
fn axis_padding(lo: f64, hi: f64) -> f64 {
    if hi - lo <= 1e-9 * (1.0 + hi.abs()) {
        0.5f64.max(0.05 * hi.abs())
    } else {
        ((hi - lo) * 0.08).max(1e-3)
    }
}

/// One panel: lines over time (ms) with a caption, axis labels and a legend.
pub(crate) fn panel(
    area: &Area<'_>,
    caption: &str,
    y_desc: &str,
    t_ms: &[f64],
    lines: &[(String, RGBColor, Vec<f64>)],
    hline: Option<(f64, &str)>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<_>| format!("cannot draw '{caption}': {e}");
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, _, v) in lines {
        for &x in v.iter().filter(|x| x.is_finite()) {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if let Some((y, _)) = hline {
        lo = lo.min(y);
        hi = hi.max(y);
    }
    if !lo.is_finite() {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = axis_padding(lo, hi);
    let span = hi - lo + 2.0 * pad;
    let (t0, t1) = (
        t_ms.first().copied().unwrap_or(0.0),
        t_ms.last().copied().unwrap_or(1.0).max(1.0),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(62)
        .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| {
            if span >= 20.0 {
                format!("{y:.0}")
            } else {
                format!("{y:.1}")
            }
        })
        .x_desc("time after heel strike (ms)")
        .y_desc(y_desc)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    if lo - pad < 0.0 && hi + pad > 0.0 {
        chart
            .draw_series(LineSeries::new(
                [(t0, 0.0), (t1, 0.0)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
    }
    if let Some((y, label)) = hline {
        chart
            .draw_series(LineSeries::new(
                [(t0, y), (t1, y)],
                RGBColor(150, 150, 150).stroke_width(1),
            ))
            .map_err(err)?
            .label(label.to_string())
            .legend(|(x, y)| {
                PathElement::new(
                    [(x, y), (x + 18, y)],
                    RGBColor(150, 150, 150).stroke_width(1),
                )
            });
    }
    for (name, color, v) in lines {
        let color = *color;
        chart
            .draw_series(LineSeries::new(
                t_ms.iter().copied().zip(v.iter().copied()),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    if lines.len() > 1 || hline.is_some() {
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

pub(crate) const COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];

/// Draws a figure into `tmp` (a PNG path), calling `draw` on its root area.
pub(crate) fn figure(
    tmp: &Path,
    size: (u32, u32),
    title: &str,
    draw: impl FnOnce(&Area<'_>) -> Result<(), String>,
) -> Result<(), String> {
    let root = BitMapBackend::new(tmp, size).into_drawing_area();
    let fail = |e: DrawingAreaErrorKind<_>| format!("{}: cannot draw: {e}", tmp.display());
    root.fill(&WHITE).map_err(fail)?;
    let body = root.titled(title, (FONT, 22)).map_err(fail)?;
    draw(&body)?;
    root.present().map_err(fail)
}

fn angles_plot(tmp: &Path, model: &Model, o: &Outcome, t_ms: &[f64]) -> Result<(), String> {
    let nq = model.nq();
    let angles: Vec<usize> = (0..nq)
        .filter(|&c| {
            model.coordinates[c].kind == AxisKind::Revolute
                && !model.wobbling.iter().any(|w| w.coordinates.contains(&c))
        })
        .collect();
    let cols = 3.min(angles.len().max(1));
    let rows = angles.len().div_ceil(cols).max(1);
    figure(
        tmp,
        (1500, 380 * rows as u32),
        "Joint and pelvis angles (deg; sign: the coordinate's positive direction)",
        |area| {
            for (cell, &c) in area.split_evenly((rows, cols)).iter().zip(&angles) {
                let coord = &model.coordinates[c];
                let v: Vec<f64> = column(&o.traj.q, nq, c).map(f64::to_degrees).collect();
                panel(
                    cell,
                    &coord.name,
                    &format!("deg (+ {})", coord.positive),
                    t_ms,
                    &[(coord.name.clone(), COLORS[0], v)],
                    None,
                )?;
            }
            Ok(())
        },
    )
}

fn grf_plot(tmp: &Path, o: &Outcome, bw: f64, t_ms: &[f64]) -> Result<(), String> {
    let names = [
        "Fx medio-lateral (+right)",
        "Fy anterior-posterior (+forward)",
        "Fz vertical (+up)",
    ];
    let lines: Vec<(String, RGBColor, Vec<f64>)> = (0..3)
        .map(|j| {
            (
                names[j].to_string(),
                COLORS[j],
                column(&o.traj.grf, 3, j).collect(),
            )
        })
        .collect();
    let (k, fz) = peak(column(&o.traj.grf, 3, 2));
    let caption = format!(
        "vertical peak {:.2} body weights at {:.0} ms; 1 body weight = {bw:.1} N",
        fz / bw,
        t_ms.get(k).copied().unwrap_or(0.0)
    );
    let note = format!("1 body weight ({bw:.1} N)");
    figure(
        tmp,
        (1200, 700),
        "Ground reaction force on the model (world frame: x right, y forward, z up)",
        |area| panel(area, &caption, "force (N)", t_ms, &lines, Some((bw, &note))),
    )
}

fn knee_plot(tmp: &Path, o: &Outcome, t_ms: &[f64]) -> Result<(), String> {
    let knee = |j: usize| column(&o.traj.knee, 6, j).collect::<Vec<f64>>();
    figure(
        tmp,
        (1200, 900),
        "Knee loads: external load on tibia and foot at the knee centre, tibia axes",
        |area| {
            let (top, bottom) = area.split_vertically(440);
            panel(
                &top,
                "anterior drawer force",
                "force (N; + anterior)",
                t_ms,
                &[("anterior drawer (+anterior)".into(), COLORS[0], knee(1))],
                None,
            )?;
            panel(
                &bottom,
                "varus and internal rotation moments",
                "moment (N m)",
                t_ms,
                &[
                    ("varus (+varus, - valgus)".into(), COLORS[1], knee(4)),
                    (
                        "internal rotation (+internal, - external)".into(),
                        COLORS[2],
                        knee(5),
                    ),
                ],
                None,
            )
        },
    )
}

// ---------------------------------------------------------------------------------------
// Summary

/// Text summary of a run: GRF peak, knee flexion range, knee load peaks, statistics.
pub fn summary(model: &Model, o: &Outcome) -> String {
    let bw = body_weight(model);
    let t = &o.traj.time;
    let ms = |k: usize| t.get(k).copied().unwrap_or(0.0) * 1000.0;
    let mut s = String::new();
    let (k, fz) = peak(column(&o.traj.grf, 3, 2));
    let _ = writeln!(
        s,
        "  vertical GRF peak   {:.2} BW ({fz:.0} N) at {:.0} ms (1 BW = {bw:.1} N)",
        fz / bw,
        ms(k)
    );
    let (kx, fx_left) = peak(column(&o.traj.grf, 3, 0).map(|x| -x));
    let (kxp, fx_right) = peak(column(&o.traj.grf, 3, 0));
    let dt = if t.len() > 1 { t[1] - t[0] } else { 0.0 };
    let impulse: f64 = column(&o.traj.grf, 3, 0).sum::<f64>() * dt;
    let _ = writeln!(
        s,
        "  medio-lateral GRF   peak {:.0} N towards -x (the subject's left) at {:.0} ms, peak {:.0} N towards +x at {:.0} ms, impulse {impulse:.1} N s",
        fx_left.max(0.0),
        ms(kx),
        fx_right.max(0.0),
        ms(kxp)
    );
    if let Some(knee) = model
        .coordinates
        .iter()
        .position(|c| c.name == "knee_extension")
    {
        let nq = model.nq();
        let v: Vec<f64> = column(&o.traj.q, nq, knee).map(f64::to_degrees).collect();
        let (kmin, most) = peak(v.iter().map(|x| -x));
        let _ = writeln!(
            s,
            "  knee_extension      {:.1} deg at heel strike, {:.1} deg at {:.0} ms (most flexed), {:.1} deg at {:.0} ms",
            v.first().copied().unwrap_or(f64::NAN),
            -most,
            ms(kmin),
            v.last().copied().unwrap_or(f64::NAN),
            ms(t.len().saturating_sub(1))
        );
    }
    if !o.traj.knee.is_empty() {
        for (j, what, plus, minus, unit) in [
            (1, "anterior drawer", "anterior", "posterior", "N"),
            (4, "varus moment", "varus", "valgus", "N m"),
            (5, "int. rotation", "internal", "external", "N m"),
        ] {
            let (kp, p) = peak(column(&o.traj.knee, 6, j));
            let (kn, n) = peak(column(&o.traj.knee, 6, j).map(|x| -x));
            let _ = writeln!(
                s,
                "  knee {what:<15} peak {plus} {p:.1} {unit} at {:.0} ms, peak {minus} {n:.1} {unit} at {:.0} ms",
                ms(kp),
                ms(kn)
            );
        }
    }
    let deepest = o
        .lowest_contact_z
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let _ = writeln!(
        s,
        "  deepest contact     {:.1} mm below the floor{}",
        -deepest * 1000.0,
        if deepest < -0.03 {
            " (deeper than 30 mm: outside the contact model's range, the run is not physical; check the initial speeds)"
        } else {
            ""
        }
    );
    let st = o.stats();
    let _ = writeln!(
        s,
        "  integration         {} samples, {} steps, {} rejected, {} right-hand-side calls, {:.1} ms ({} dynamics)",
        o.traj.len(),
        st.steps,
        st.rejected,
        st.rhs_calls,
        o.seconds * 1000.0,
        o.engine
    );
    s
}

// ---------------------------------------------------------------------------------------
// The command

/// Temporary name of an output in the same folder, with the real extension last so
/// that plotters picks the right encoder.
pub(crate) fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{}.{}.tmp.png", name, std::process::id()))
}

pub fn run(
    model_path: Option<&Path>,
    controls: Option<&Path>,
    initial: Option<&Path>,
    out: Option<&Path>,
) -> Result<(), String> {
    let model_path = model_path
        .map(Path::to_path_buf)
        .unwrap_or_else(default_model);
    let controls = controls
        .map(Path::to_path_buf)
        .unwrap_or_else(default_controls);
    let initial = initial
        .map(Path::to_path_buf)
        .unwrap_or_else(default_initial);
    let out = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("results/simulate"));
    let (model, heel, cfg) = load_inputs(&model_path, &controls, &initial)?;
    if let Some(note) = engine_note(&model) {
        println!("note: {note}");
    }
    let o = simulate(&model, &heel, &cfg).map_err(|e| {
        format!(
            "simulation of model '{}' from {} with {} failed: {e}\nnothing was written; try other initial speeds or controls",
            model.name,
            initial.display(),
            controls.display()
        )
    })?;
    if let Some(k) = (0..o.traj.len()).find(|&k| {
        o.traj.q[model.nq() * k..model.nq() * (k + 1)]
            .iter()
            .chain(&o.traj.grf[3 * k..3 * k + 3])
            .any(|x| !x.is_finite())
    }) {
        return Err(format!(
            "simulation of model '{}' produced non-finite values at t = {} s; nothing was written",
            model.name, o.traj.time[k]
        ));
    }

    // Everything is rendered first; files are moved into place only when all succeeded.
    std::fs::create_dir_all(&out)
        .map_err(|e| format!("{}: cannot create the output folder: {e}", out.display()))?;
    let bw = body_weight(&model);
    let coords = coordinates_table(&model, &o);
    let grf = grf_table(&o);
    let loads = loads_table(&model, &o);
    let source = vec![
        format!(
            "stance simulate: model {} ({}), initial {}, controls {}",
            model.name,
            model_path.display(),
            initial.display(),
            controls.display()
        ),
        "units: s, deg (angles), m (translations)".to_string(),
    ];
    let mut texts: Vec<(PathBuf, String)> = vec![
        (
            out.join("coordinates.mot"),
            coords.opensim("coordinates", true, &source),
        ),
        (
            out.join("grf.mot"),
            grf.opensim(
                "grf",
                false,
                &[
                    source[0].clone(),
                    "frame: model world frame, x to the subject's right (neutral posture), y forward, z up, floor at z 0".into(),
                    "ground_force_v*: force of the ground on the model (N); ground_force_p*: centre of pressure on the floor (m), 0 while Fz is at most 10 N".into(),
                    "ground_torque_*: free moment about the centre of pressure (N m), only z is nonzero (+ counter-clockwise seen from above)".into(),
                    format!("body weight {bw:.2} N"),
                ],
            ),
        ),
        (
            out.join("knee_and_muscles.sto"),
            loads.opensim(
                "knee_and_muscles",
                false,
                &[
                    source[0].clone(),
                    "knee_*: external load on tibia, talus and foot at the knee centre, tibia axes (x lateral, y anterior, z proximal for the right leg), N and N m".into(),
                    "signs: knee_anterior_drawer + anterior, knee_varus_moment + varus, knee_internal_rotation_moment + internal rotation".into(),
                    "*_activation: 0..1; *_force: muscle tension (N)".into(),
                ],
            ),
        ),
        (out.join("coordinates.csv"), coords.csv()),
        (out.join("grf.csv"), grf.csv()),
        (out.join("knee_and_muscles.csv"), loads.csv()),
    ];
    let summary_text = summary(&model, &o);
    texts.push((out.join("summary.txt"), summary_text.clone()));

    register_font()?;
    let t_ms: Vec<f64> = o.traj.time.iter().map(|t| t * 1000.0).collect();
    let mut pngs: Vec<(PathBuf, PathBuf)> = vec![];
    let mut plot = |name: &str, draw: &dyn Fn(&Path) -> Result<(), String>| -> Result<(), String> {
        let path = out.join(name);
        let tmp = temp_path(&path);
        let r = draw(&tmp);
        pngs.push((tmp, path));
        r
    };
    let drawn = plot("angles.png", &|p| angles_plot(p, &model, &o, &t_ms))
        .and_then(|_| plot("grf.png", &|p| grf_plot(p, &o, bw, &t_ms)))
        .and_then(|_| {
            if o.traj.knee.is_empty() {
                Ok(())
            } else {
                plot("knee_loads.png", &|p| knee_plot(p, &o, &t_ms))
            }
        });
    if let Err(e) = drawn {
        for (tmp, _) in &pngs {
            let _ = std::fs::remove_file(tmp);
        }
        return Err(e);
    }
    for (path, text) in &texts {
        write_atomic(path, text)?;
    }
    for (tmp, path) in &pngs {
        std::fs::rename(tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(tmp);
            format!("{}: cannot move the plot into place: {e}", path.display())
        })?;
    }

    println!(
        "simulated {} ms of model '{}' from {} with {}",
        (cfg.duration * 1000.0).round(),
        model.name,
        initial.display(),
        controls.display()
    );
    print!("{summary_text}");
    if o.traj.knee.is_empty() {
        println!("  (no knee_load frame in the model: no knee loads)");
    }
    println!("wrote to {}:", out.display());
    for (path, _) in &texts {
        println!(
            "  {}",
            path.file_name().unwrap_or_default().to_string_lossy()
        );
    }
    for (_, path) in &pngs {
        println!(
            "  {}",
            path.file_name().unwrap_or_default().to_string_lossy()
        );
    }
    Ok(())
}

/// Why [`simulate`] falls back to the generic dynamics for `model`, or `None` if it uses
/// the generated code.
pub fn engine_note(model: &Model) -> Option<String> {
    match stance_generated::visit_param(model, NoOp) {
        Some(Ok(())) => None,
        Some(Err(e)) => Some(format!(
            "the generated code for '{}' does not fit this file ({e}); simulating with the generic (Featherstone) dynamics",
            model.name
        )),
        None => Some(format!(
            "no generated code for a model named '{}'; simulating with the generic (Featherstone) dynamics",
            model.name
        )),
    }
}

/// Visits nothing: tells whether generated code exists for a model.
struct NoOp;

impl stance_generated::Visitor for NoOp {
    type Output = ();
    fn visit<D: Dynamics>(self, _: &D) {}
}

#[cfg(test)]
mod tests {
    use super::axis_padding;

    /// Regression: the locked subtalar's constant 2.98 deg was drawn on a 0.002 deg axis
    /// whose one-decimal tick labels all read "3.0".
    #[test]
    fn constant_series_gets_a_readable_axis() {
        let pad = axis_padding(2.976, 2.976);
        let ticks: Vec<String> = (0..=4)
            .map(|k| format!("{:.1}", 2.976 - pad + k as f64 * pad / 2.0))
            .collect();
        let mut distinct = ticks.clone();
        distinct.dedup();
        assert_eq!(distinct.len(), ticks.len(), "{ticks:?}");
        // Varying data keep their tight 8 % margin.
        assert!((axis_padding(-20.0, 40.0) - 4.8).abs() < 1e-12);
    }
}
