//! One simulation of a stance: run it with the model's engine, derive the centre of pressure,
//! free moment and penetration, find the knee-load peaks, and summarise it.

pub mod output;
pub mod peaks;
pub mod scenario;

pub use peaks::{knee_peaks, study_peaks, Peak, KNEE_DRAWER, KNEE_INTERNAL, KNEE_VARUS};
pub use scenario::{Layout, Scenario};

use crate::io::{read_controls, read_heelstrike, HeelStrike};
use crate::Result;
use stance_model::Model;
use stance_runtime::config::RunConfig;
use stance_runtime::contact::centre_of_pressure;
use stance_runtime::simulate::{SimulationError, Simulator, Trajectory};
use stance_runtime::{Dynamics, Stats};

pub use stance_generated::{Engine, EngineKind};
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// The deepest a contact point may go below the floor in a run that stance accepts as
/// physical, m; deeper, the run fails ([`SimulationError::Unphysical`]) in every command
/// (`simulate`; the fit's cost, where it is a failed simulation; `validate`, `study`,
/// `montecarlo`, where it is a failed sample; `synth`), unless `--allow-unphysical` leaves
/// only the runtime's hard limit
/// ([`MAX_PENETRATION_M`](stance_runtime::simulate::MAX_PENETRATION_M), 500 mm).
///
/// Why 100 mm, measured with `examples/penetration.rs`: the bundled sidestep reaches 21 mm;
/// the bundled pipeline's fit 29.5 mm from the mean heel strike and 38.7 mm from the trials'
/// own; its Monte Carlo samples 33 mm at the median and 50.9 mm at most (3,000 samples).
/// Fits of measured running (Hamner & Delp 2013, 5 m/s) press the toe deeper as it pushes
/// off: 54-62 mm with the reference sole, 69-100 mm with the sole softened by `--free sole`,
/// and up to the limit in their Monte Carlo samples. Those fits were made under 100 mm (the
/// runtime's limit before it became the hard 500 mm) and press against it, so a lower limit
/// would fail valid work, and no limit leaves a margin above them. Depth alone does not mark
/// an absurd heel strike either: 100 m/s forward reaches 46.4 mm, inside the bundled Monte
/// Carlo's range.
pub const PHYSICAL_PENETRATION_M: f64 = 0.10;

/// Fails a finished run (`traj`) whose contact points went deeper below the floor than
/// [`PHYSICAL_PENETRATION_M`], at its first output sample past it; with `allow_unphysical`
/// every run passes (the runtime has checked its hard limit). The depths are those the
/// runtime recorded per sample ([`Trajectory::lowest_contact`]).
pub fn check_penetration(
    model: &Model,
    traj: &Trajectory,
    allow_unphysical: bool,
) -> Result<(), SimulationError> {
    if allow_unphysical || model.contact_points.is_empty() {
        return Ok(());
    }
    let past = traj
        .lowest_contact
        .iter()
        .position(|&(_, z)| z < -PHYSICAL_PENETRATION_M);
    match past {
        Some(k) => {
            let (point, z) = traj.lowest_contact[k];
            Err(SimulationError::Unphysical {
                t: traj.time[k],
                point: model.contact_points[point].name.clone(),
                depth_m: -z,
                limit_m: PHYSICAL_PENETRATION_M,
            })
        }
        None => Ok(()),
    }
}

/// The name of an enum variant from its `Debug` text (`StepLimit { .. }` -> `StepLimit`).
fn variant(debug: &str) -> String {
    debug
        .split(|c: char| !(c.is_alphanumeric() || c == '_'))
        .next()
        .unwrap_or("")
        .to_string()
}

/// A short class of a simulation error, as the Monte Carlo's failure table and the fit's
/// report count them, e.g. `Integration.StepSizeUnderflow`, `Muscle`, `Unphysical`.
pub fn failure_kind(e: &SimulationError) -> String {
    match e {
        SimulationError::Integration(i) => format!("Integration.{}", variant(&format!("{i:?}"))),
        other => variant(&format!("{other:?}")),
    }
}

/// A finished simulation with the outputs derived from it.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub traj: Trajectory,
    /// Per sample: centre of pressure on the floor (world, m), zero while Fz <= 10 N.
    pub cop: Vec<[f64; 3]>,
    /// Per sample: vertical free moment about the centre of pressure, N m.
    pub free_moment: Vec<f64>,
    /// Per sample: height of the lowest contact point, m (negative: below the floor).
    pub lowest_contact_z: Vec<f64>,
    /// The engine that ran it.
    pub engine: EngineKind,
    /// Wall-clock time of the integration, s.
    pub seconds: f64,
    /// Run under `--allow-unphysical`: held to the runtime's hard limit only.
    pub allow_unphysical: bool,
}

impl Simulation {
    pub fn stats(&self) -> Stats {
        self.traj.stats
    }
}

/// Simulates with any dynamics, holds the run to [`PHYSICAL_PENETRATION_M`] (unless
/// `allow_unphysical`: [`check_penetration`]) and derives centre of pressure and penetration.
pub fn simulate_with<D: Dynamics>(
    dynamics: &D,
    model: &Model,
    heel: &HeelStrike,
    cfg: &RunConfig,
    engine: EngineKind,
    allow_unphysical: bool,
) -> Result<Simulation, SimulationError> {
    let mut sim = Simulator::new(model, dynamics);
    let mut traj = Trajectory::default();
    let start = Instant::now();
    sim.run(cfg, &heel.q, &heel.u, &mut traj)?;
    let seconds = start.elapsed().as_secs_f64();
    check_penetration(model, &traj, allow_unphysical)?;
    let nq = model.nq();
    let nc = model.contact_points.len();
    let all: Vec<usize> = (0..nc).collect();
    let mut ws = dynamics.workspace();
    let (mut pos, mut vel) = (vec![0.0; 3 * nc], vec![0.0; 3 * nc]);
    let mut out = Simulation {
        cop: Vec::with_capacity(traj.len()),
        free_moment: Vec::with_capacity(traj.len()),
        lowest_contact_z: Vec::with_capacity(traj.len()),
        traj,
        engine,
        seconds,
        allow_unphysical,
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

/// Simulates with the model's engine ([`Engine::for_model`]: its generated code with this
/// model's numbers, or the generic dynamics when no code was generated for a model of that
/// name or that code does not fit the file's tree; [`Engine::note`] says why), held to
/// [`PHYSICAL_PENETRATION_M`].
pub fn simulate(
    model: &Model,
    heel: &HeelStrike,
    cfg: &RunConfig,
) -> Result<Simulation, SimulationError> {
    let engine = Engine::for_model(model);
    simulate_with(&engine, model, heel, cfg, engine.kind(), false)
}

/// Model, heel-strike state and run configuration read from their files.
pub fn load_inputs(
    model: &Path,
    controls: &Path,
    initial: &Path,
) -> Result<(Model, HeelStrike, RunConfig)> {
    let model = crate::load_model(model)?;
    let heel = read_heelstrike(initial, &model)?;
    let cfg = read_controls(controls, &model)?.run_config(&model);
    Ok((model, heel, cfg))
}

/// Body weight of the model, N.
pub fn body_weight(model: &Model) -> f64 {
    model.segments.iter().map(|s| s.mass).sum::<f64>() * model.gravity.norm()
}

/// Index and value of the largest entry of `v`.
pub fn peak(v: impl Iterator<Item = f64>) -> (usize, f64) {
    v.enumerate().fold(
        (0, f64::NEG_INFINITY),
        |b, (i, x)| if x > b.1 { (i, x) } else { b },
    )
}

/// Column `j` of a row-major array of rows of `width`.
pub fn column(flat: &[f64], width: usize, j: usize) -> impl Iterator<Item = f64> + '_ {
    flat.chunks(width).map(move |r| r[j])
}

/// Text summary of a run: GRF peak, knee flexion range, knee load peaks, statistics.
pub fn summary(model: &Model, o: &Simulation) -> String {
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
    // No verdict below the limit: a run deeper than it has failed, unless allowed.
    let _ = writeln!(
        s,
        "  deepest contact     {:.1} mm below the floor{}",
        -deepest * 1000.0,
        if o.allow_unphysical && deepest < -PHYSICAL_PENETRATION_M {
            format!(
                " (deeper than the {:.0} mm of a physical run: kept by --allow-unphysical)",
                PHYSICAL_PENETRATION_M * 1e3
            )
        } else {
            String::new()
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
