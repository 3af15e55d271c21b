//! The result set of one simulation: OpenSim `.mot`/`.sto`, CSV, a text summary and PNG plots.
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

use super::{body_weight, column, peak, summary, Simulation};
use crate::io::{persist, write_atomic, TimeSeries};
use crate::plot::{draw_png, panel, COLORS};
use crate::{Error, Result};
use plotters::prelude::*;
use stance_model::{AxisKind, Model};
use std::path::{Path, PathBuf};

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

fn coordinates_table(model: &Model, o: &Simulation) -> TimeSeries {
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
    TimeSeries {
        decimals: vec![],
        labels,
        csv_header,
        rows,
    }
}

fn grf_table(o: &Simulation) -> TimeSeries {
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
    TimeSeries {
        decimals: vec![],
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

fn loads_table(model: &Model, o: &Simulation) -> TimeSeries {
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
    TimeSeries {
        decimals: vec![],
        labels,
        csv_header,
        rows,
    }
}

fn angles_plot(tmp: &Path, model: &Model, o: &Simulation, t_ms: &[f64]) -> Result<(), String> {
    let nq = model.nq();
    let angles: Vec<usize> = (0..nq)
        .filter(|&c| {
            model.coordinates[c].kind == AxisKind::Revolute
                && !model.wobbling.iter().any(|w| w.coordinates.contains(&c))
        })
        .collect();
    let cols = 3.min(angles.len().max(1));
    let rows = angles.len().div_ceil(cols).max(1);
    draw_png(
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

fn grf_plot(tmp: &Path, o: &Simulation, bw: f64, t_ms: &[f64]) -> Result<(), String> {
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
    draw_png(
        tmp,
        (1200, 700),
        "Ground reaction force on the model (world frame: x right, y forward, z up)",
        |area| panel(area, &caption, "force (N)", t_ms, &lines, Some((bw, &note))),
    )
}

fn knee_plot(tmp: &Path, o: &Simulation, t_ms: &[f64]) -> Result<(), String> {
    let knee = |j: usize| column(&o.traj.knee, 6, j).collect::<Vec<f64>>();
    draw_png(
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

/// The first output time at which a coordinate or the ground reaction force is not finite.
pub fn first_non_finite(model: &Model, o: &Simulation) -> Option<f64> {
    let nq = model.nq();
    (0..o.traj.len())
        .find(|&k| {
            o.traj.q[nq * k..nq * (k + 1)]
                .iter()
                .chain(&o.traj.grf[3 * k..3 * k + 3])
                .any(|x| !x.is_finite())
        })
        .map(|k| o.traj.time[k])
}

/// Where a simulation came from, for the files' headers.
pub struct Source<'a> {
    pub model_file: &'a Path,
    pub initial: &'a Path,
    pub controls: &'a Path,
}

/// Writes the result set of simulation `o` into `out` (created): coordinates, ground
/// reaction force and knee loads with muscles as `.mot`/`.sto` and CSV, `summary.txt`
/// and PNG plots. Everything is written into a temporary folder inside `out` first and moved
/// into place only when all of it succeeded, so a failure leaves the folder as it was.
/// Returns the paths written, in order.
pub fn write_outputs(
    out: &Path,
    model: &Model,
    o: &Simulation,
    source: &Source<'_>,
) -> Result<Vec<PathBuf>> {
    if let Some(t) = first_non_finite(model, o) {
        return Err(Error::Input(format!(
            "simulation of model '{}' produced non-finite values at t = {t} s; nothing was written",
            model.name
        )));
    }
    std::fs::create_dir_all(out)
        .map_err(|e| Error::io(out, "cannot create the output folder", e))?;
    let bw = body_weight(model);
    let coords = coordinates_table(model, o);
    let grf = grf_table(o);
    let loads = loads_table(model, o);
    let origin = vec![
        format!(
            "stance simulate: model {} ({}), initial {}, controls {}",
            model.name,
            source.model_file.display(),
            source.initial.display(),
            source.controls.display()
        ),
        "units: s, deg (angles), m (translations)".to_string(),
    ];
    let mut texts: Vec<(PathBuf, String)> = vec![
        (
            out.join("coordinates.mot"),
            coords.opensim("coordinates", true, &origin),
        ),
        (
            out.join("grf.mot"),
            grf.opensim(
                "grf",
                false,
                &[
                    origin[0].clone(),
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
                    origin[0].clone(),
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
    texts.push((out.join("summary.txt"), summary(model, o)));

    let t_ms: Vec<f64> = o.traj.time.iter().map(|t| t * 1000.0).collect();
    type Draw<'d> = Box<dyn Fn(&Path) -> std::result::Result<(), String> + 'd>;
    let mut pngs: Vec<(PathBuf, Draw<'_>)> = vec![
        (
            out.join("angles.png"),
            Box::new(|p: &Path| angles_plot(p, model, o, &t_ms)),
        ),
        (
            out.join("grf.png"),
            Box::new(|p: &Path| grf_plot(p, o, bw, &t_ms)),
        ),
    ];
    if !o.traj.knee.is_empty() {
        pngs.push((
            out.join("knee_loads.png"),
            Box::new(|p: &Path| knee_plot(p, o, &t_ms)),
        ));
    }
    let targets: Vec<PathBuf> = texts
        .iter()
        .map(|(p, _)| p.clone())
        .chain(pngs.iter().map(|(p, _)| p.clone()))
        .collect();
    // Nothing is moved into place unless every file could be written.
    for path in &targets {
        if path.exists() && !path.is_file() {
            return Err(Error::Input(format!(
                "{}: exists and is not a file, so the result set cannot be written; nothing was written (remove it or choose another --out)",
                path.display()
            )));
        }
    }
    let staging = out.join(format!(".stance-simulate.{}.tmp", std::process::id()));
    let staged = |path: &Path| staging.join(path.file_name().unwrap_or_default());
    let stage = || -> Result<()> {
        std::fs::create_dir_all(&staging)
            .map_err(|e| Error::io(&staging, "cannot create a temporary folder", e))?;
        for (path, text) in &texts {
            write_atomic(&staged(path), text)?;
        }
        for (path, draw) in &pngs {
            draw(&staged(path)).map_err(|e| {
                Error::Input(format!("{}: cannot draw the plot: {e}", path.display()))
            })?;
        }
        Ok(())
    };
    if let Err(e) = stage() {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(e);
    }
    for path in &targets {
        if let Err(e) = persist(&staged(path), path) {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
    }
    let _ = std::fs::remove_dir(&staging);
    Ok(targets)
}
