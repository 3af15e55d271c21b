//! Checks of whole simulations of the reference model from a plausible heel strike
//! (`stance::bench::bench_case`): convergence of the peak loads in the
//! integration tolerance, knee loads two independent ways, typed failures.

use nalgebra::{Matrix3, Vector3};
use stance::bench::{bench_case, BenchCase, SIM_TOLERANCES};
use stance_codegen::formulation::{transforms, world_poses, Values};
use stance_generated::mclean2003::Folded;
use stance_model::Model;
use stance_runtime::config::RunConfig;
use stance_runtime::rhs::Rhs;
use stance_runtime::simulate::{initial_state, SimulationError, Simulator, Trajectory};
use stance_runtime::{IntegrationError, Integrator, Tolerances};

fn reference() -> Model {
    Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/mclean2003.yaml"
    ))
    .expect("reference model loads")
}

fn sample(model: &Model) -> BenchCase {
    bench_case(model).expect("the reference model has the sample's coordinates")
}

/// Dormand-Prince at the given tolerances: these checks re-integrate with `Integrator`
/// and were tuned for it.
fn with_tolerances(cfg: &RunConfig, rel: f64, abs: f64) -> RunConfig {
    RunConfig {
        method: stance_runtime::config::Method::DormandPrince,
        tolerances: Tolerances {
            max_steps: 2_000_000,
            ..Tolerances::new(rel, abs)
        },
        ..cfg.clone()
    }
}

const PEAK_NAMES: [&str; 4] = [
    "vertical GRF",
    "|anterior drawer force|",
    "|varus/valgus moment|",
    "|internal/external rotation moment|",
];

/// Peak vertical GRF (N), peak |anterior drawer force| (N), peak |varus/valgus moment|
/// and peak |internal/external rotation moment| (N m) over the output samples.
fn peaks(out: &Trajectory) -> [f64; 4] {
    let peak = |v: &[f64], stride: usize, k: usize| {
        v.chunks(stride).map(|c| c[k].abs()).fold(0.0f64, f64::max)
    };
    [
        out.grf.chunks(3).map(|c| c[2]).fold(0.0f64, f64::max),
        peak(&out.knee, 6, 1),
        peak(&out.knee, 6, 4),
        peak(&out.knee, 6, 5),
    ]
}

/// The peak loads change by less than 0.1 % from the benchmark tolerance
/// ([`SIM_TOLERANCES`], rel 5e-6, abs 5e-8) to half of it and from half to a quarter.
///
/// Measured with [`tolerance_scan`] (abs = rel / 100, both halved together): largest
/// change over the four peaks and both halvings, for this sample (worst of 8 runs
/// with the absolute tolerance jittered by up to 0.7 %, since the change is partly
/// noise from the step sequence) and for 100 random perturbations of it:
///
/// | rel  | sample  | perturbed: fails, worst | rhs calls |
/// |------|---------|-------------------------|-----------|
/// | 1e-4 | 3.5e-2  | 72/100, 4.4e-2          | 9051      |
/// | 5e-5 | 4.6e-3  | 43/100, 2.9e-2          | 9615      |
/// | 4e-5 | 1.1e-3  | 30/100, 1.0e-2          | 9763      |
/// | 3e-5 | 1.1e-3  | 16/100, 5.0e-3          | 9805      |
/// | 2e-5 | 2.6e-4  | 10/100, 3.1e-3          | 9952      |
/// | 1e-5 | 2.6e-4  | 1/100, 1.2e-3           | 10283     |
/// | 5e-6 | 6.7e-5  | 0/100, 5.6e-4           | 11163     |
/// | 3e-6 | 1.9e-5  | 0/100, 8.7e-4           | 11499     |
/// | 1e-6 | 1.1e-5  | 0/100, 2.4e-4           | 12064     |
///
/// The worst peak is nearly always the varus/valgus moment (30-45 N m, a small
/// difference of large terms); the vertical GRF converges to 1e-6 already at rel 1e-3.
#[test]
fn peak_loads_converge_at_the_benchmark_tolerance() {
    let model = reference();
    let hs = sample(&model);
    let mut sim = Simulator::new(&model, &Folded);
    let mut out = Trajectory::default();
    let (rel, abs) = SIM_TOLERANCES;
    let mut previous: Option<[f64; 4]> = None;
    for halvings in 0..3 {
        let scale = 0.5f64.powi(halvings);
        let cfg = with_tolerances(&hs.cfg, rel * scale, abs * scale);
        sim.run(&cfg, &hs.q, &hs.u, &mut out)
            .unwrap_or_else(|e| panic!("run at rel {:e}: {e}", rel * scale));
        let p = peaks(&out);
        println!(
            "rel {:e} abs {:e}: peaks {p:?}, {:?}",
            rel * scale,
            abs * scale,
            out.stats
        );
        assert!(p[0] > 500.0, "the sample loads the foot: peak GRF {}", p[0]);
        if let Some(prev) = previous {
            for k in 0..4 {
                let change = (p[k] - prev[k]).abs() / prev[k];
                assert!(
                    change < 1e-3,
                    "peak {} changed by {change:.2e} ({} -> {}) from rel {:e} to rel {:e}",
                    PEAK_NAMES[k],
                    prev[k],
                    p[k],
                    2.0 * rel * scale,
                    rel * scale
                );
            }
        }
        previous = Some(p);
    }
}

/// The largest relative change of the four peaks over two successive halvings of
/// (rel, abs) for the heel strike (q, u).
fn convergence_change(
    sim: &mut Simulator<'_, Folded>,
    cfg: &RunConfig,
    (q, u): (&[f64], &[f64]),
    (rel, abs): (f64, f64),
) -> Result<(f64, usize, usize, f64), SimulationError> {
    let mut out = Trajectory::default();
    let mut previous: Option<[f64; 4]> = None;
    let (mut worst, mut rhs_calls, mut which, mut value) = (0.0f64, 0, 0, 0.0);
    for halvings in 0..3 {
        let scale = 0.5f64.powi(halvings);
        sim.run(
            &with_tolerances(cfg, rel * scale, abs * scale),
            q,
            u,
            &mut out,
        )?;
        if halvings == 0 {
            rhs_calls = out.stats.rhs_calls;
        }
        let p = peaks(&out);
        if let Some(prev) = previous {
            for k in 0..4 {
                let change = (p[k] - prev[k]).abs() / prev[k];
                if change > worst {
                    (worst, which, value) = (change, k, p[k]);
                }
            }
        }
        previous = Some(p);
    }
    Ok((worst, rhs_calls, which, value))
}

/// How [`SIM_TOLERANCES`] was found: per base tolerance (abs = rel / 100), the largest
/// change of the peaks over two halvings for the sample and for random perturbations
/// of it (angles ±5 deg, angular speeds ±50 deg/s, pelvis speeds ±0.3 m/s; uniform;
/// `SCAN_SAMPLES`, default 20). `cargo test --release --test simulation_checks --
/// --ignored --nocapture tolerance_scan`.
#[test]
#[ignore = "a measurement (about 15 s in release), not a check"]
fn tolerance_scan() {
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use stance_model::AxisKind;
    let model = reference();
    let hs = sample(&model);
    let count: usize = std::env::var("SCAN_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut rng = StdRng::seed_from_u64(7);
    let wobbling: Vec<usize> = model.wobbling.iter().flat_map(|w| w.coordinates).collect();
    let mut samples = vec![(hs.q.clone(), hs.u.clone())];
    for _ in 0..count {
        let (mut q, mut u) = (hs.q.clone(), hs.u.clone());
        for (i, c) in model.coordinates.iter().enumerate() {
            if wobbling.contains(&i) {
                continue;
            }
            if c.kind == AxisKind::Revolute {
                q[i] += rng.gen_range(-5.0f64..5.0).to_radians();
                u[i] += rng.gen_range(-50.0f64..50.0).to_radians();
            } else {
                u[i] += rng.gen_range(-0.3..0.3);
            }
        }
        samples.push((q, u));
    }
    let mut sim = Simulator::new(&model, &Folded);
    println!("rel      sample (8 abs jitters)  perturbed: fails  worst change  mean rhs calls");
    for rel in [1e-4, 5e-5, 4e-5, 3e-5, 2e-5, 1e-5, 5e-6, 3e-6, 1e-6] {
        let (mut fails, mut worst, mut calls, mut nominal) = (0, 0.0f64, 0, 0.0);
        let mut worst_case = String::new();
        // The sample itself, with the absolute tolerance jittered by up to 0.7 %: the
        // change is partly noise from the step sequence.
        for jitter in 0..8 {
            let abs = rel / 100.0 * (1.0 + 1e-3 * jitter as f64);
            let (change, ..) = convergence_change(&mut sim, &hs.cfg, (&hs.q, &hs.u), (rel, abs))
                .unwrap_or_else(|e| panic!("sample at rel {rel:e}: {e}"));
            nominal = f64::max(nominal, change);
        }
        for (k, (q, u)) in samples.iter().enumerate().skip(1) {
            let (change, rhs_calls, which, value) =
                convergence_change(&mut sim, &hs.cfg, (q, u), (rel, rel / 100.0))
                    .unwrap_or_else(|e| panic!("sample {k} at rel {rel:e}: {e}"));
            if change > worst {
                worst_case = format!("sample {k}, peak {} {value:.2}", PEAK_NAMES[which]);
            }
            fails += usize::from(change >= 1e-3);
            worst = worst.max(change);
            calls += rhs_calls;
        }
        println!(
            "{rel:<8.0e} {nominal:>22.2e}  {fails:>10}/{count}  {worst:>12.2e}  {:>14}  ({worst_case})",
            calls / count.max(1)
        );
    }
}

fn vec3(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v)
}

fn mat3(m: [[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

/// The axial vector of the antisymmetric part of `m`.
fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    0.5 * Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
}

/// World COM and world-from-segment rotation of every segment at `q`, from the f64
/// codegen formulation (positions only).
fn segment_kinematics(
    model: &Model,
    vals: &Values<f64>,
    q: &[f64],
) -> Vec<(Vector3<f64>, Matrix3<f64>, Vector3<f64>)> {
    let tf = transforms(model, vals, q);
    let poses = world_poses(model, &tf);
    model
        .segments
        .iter()
        .map(|s| {
            let (r, o) = poses[s.link];
            let (r, o) = (mat3(r), vec3(o));
            (o + r * s.com, r, o)
        })
        .collect()
}

/// The knee load by Newton-Euler on the segments distal to the knee (the knee-load
/// frame's segment and its descendants): the external forces on the group (contact
/// forces `forces`, world, N, at the contact points; gravity) minus the inertial
/// forces m a_com and the rates of angular momentum, reduced to the frame origin,
/// in frame axes. Force then moment.
///
/// Accelerations come from positions alone: along the curve q(t) = q + t u + t^2/2
/// qdd, which has the motion's velocity and acceleration at t = 0, the COM
/// acceleration is d^2 c / dt^2 and the angular velocity and acceleration follow from
/// dR/dt R^T and d^2R/dt^2 R^T; all by fourth-order central differences with step `h`.
fn newton_euler_knee(
    model: &Model,
    vals: &Values<f64>,
    frame: usize,
    (q, u, qdd): (&[f64], &[f64], &[f64]),
    forces: &[f64],
    h: f64,
) -> [f64; 6] {
    let fr = &model.frames[frame];
    let distal: Vec<usize> = (0..model.segments.len())
        .filter(|&s| {
            let mut seg = Some(s);
            while let Some(k) = seg {
                if k == fr.segment {
                    return true;
                }
                seg = model.segments[k].parent;
            }
            false
        })
        .collect();
    let at = |t: f64| {
        let qt: Vec<f64> = (0..q.len())
            .map(|i| q[i] + t * u[i] + 0.5 * t * t * qdd[i])
            .collect();
        segment_kinematics(model, vals, &qt)
    };
    let stencil: Vec<_> = [-2.0, -1.0, 0.0, 1.0, 2.0]
        .iter()
        .map(|&k| at(k * h))
        .collect();
    let d1 = |f: &dyn Fn(usize) -> nalgebra::Matrix3<f64>| {
        (f(0) - 8.0 * f(1) + 8.0 * f(3) - f(4)) / (12.0 * h)
    };
    let d2 = |f: &dyn Fn(usize) -> nalgebra::Matrix3<f64>| {
        (-f(0) + 16.0 * f(1) - 30.0 * f(2) + 16.0 * f(3) - f(4)) / (12.0 * h * h)
    };
    let now = &stencil[2];
    let (_, r_knee, o_knee) = now[fr.segment];
    let knee = o_knee + r_knee * fr.origin;
    let g = model.gravity;
    let (mut force, mut moment) = (Vector3::zeros(), Vector3::zeros());
    for &s in &distal {
        let seg = &model.segments[s];
        // COM acceleration (the column 0 of a matrix carries the vector).
        let com = |k: usize| {
            let mut m = Matrix3::zeros();
            m.set_column(0, &stencil[k][s].0);
            m
        };
        let a = d2(&com).column(0).into_owned();
        let rot = |k: usize| stencil[k][s].1;
        let (r, r_dot, r_ddot) = (now[s].1, d1(&rot), d2(&rot));
        let omega = vee(&(r_dot * r.transpose()));
        let alpha = vee(&(r_ddot * r.transpose()));
        let inertia = r * seg.inertia * r.transpose();
        let h_dot = inertia * alpha + omega.cross(&(inertia * omega));
        let f = seg.mass * (g - a);
        force += f;
        moment += (now[s].0 - knee).cross(&f) - h_dot;
    }
    for (i, point) in model.contact_points.iter().enumerate() {
        if !distal.contains(&point.segment) {
            continue;
        }
        let (_, r, o) = now[point.segment];
        let p = o + r * point.position;
        let f = Vector3::new(forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]);
        force += f;
        moment += (p - knee).cross(&f);
    }
    let to_frame = (r_knee * fr.rotation).transpose();
    let (f, m) = (to_frame * force, to_frame * moment);
    [f[0], f[1], f[2], m[0], m[1], m[2]]
}

/// `Trajectory::knee` (joint reaction output) against Newton-Euler on tibia, talus
/// and foot with accelerations from positions only (see [`newton_euler_knee`]), at
/// every output sample. The two agree to 1e-7 of the peak force (for the forces) and
/// of the peak moment (for the moments) about the knee centre.
#[test]
fn knee_loads_match_newton_euler_on_the_distal_segments() {
    let model = reference();
    let hs = sample(&model);
    let cfg = with_tolerances(&hs.cfg, SIM_TOLERANCES.0, SIM_TOLERANCES.1);
    let frame = model
        .frames
        .iter()
        .position(|f| f.name == "knee_load")
        .expect("knee_load frame");
    let mut sim = Simulator::new(&model, &Folded);
    let mut out = Trajectory::default();
    sim.run(&cfg, &hs.q, &hs.u, &mut out).expect("run");
    assert_eq!(out.knee.len(), 6 * out.len());

    // The full states (with muscle states) at the same output times, for qdd and the
    // contact forces: the same integration outside the simulator.
    let mut rhs = Rhs::new(&model, &Folded);
    let n = rhs.state_len();
    let mut y = vec![0.0; n];
    initial_state(&mut rhs, &cfg, &hs.q, &hs.u, &mut y).expect("initial state");
    let mut states: Vec<(f64, Vec<f64>)> = vec![];
    Integrator::new(n)
        .integrate(
            |t, y, dy| rhs.eval(&cfg, t, y, dy),
            0.0,
            cfg.duration,
            &mut y,
            &cfg.tolerances,
            Some(cfg.output_dt),
            |t, y| states.push((t, y.to_vec())),
        )
        .expect("integration");
    assert_eq!(states.len(), out.len());

    let nq = model.nq();
    let vals = Values::<f64>::folded(&model);
    let mut dy = vec![0.0; n];
    let (mut worst_force, mut worst_moment) = (0.0f64, 0.0f64);
    let (mut peak_force, mut peak_moment) = (0.0f64, 0.0f64);
    let (mut worst_force_t, mut worst_moment_t) = (0.0, 0.0);
    for (k, (t, y)) in states.iter().enumerate() {
        assert_eq!(*t, out.time[k]);
        let (q, u) = (&y[..nq], &y[nq..2 * nq]);
        for (i, (a, b)) in q.iter().zip(&out.q[nq * k..nq * (k + 1)]).enumerate() {
            let d = (a - b).abs();
            assert!(
                d <= 1e-12 * (1.0 + a.abs()),
                "sample {k} q[{i}] differs by {d:e}"
            );
        }
        rhs.eval(&cfg, *t, y, &mut dy);
        let ne = newton_euler_knee(&model, &vals, frame, (q, u, &rhs.qdd), &rhs.forces, 1e-4);
        let reaction = &out.knee[6 * k..6 * k + 6];
        let norm = |v: &[f64]| vec3([v[0], v[1], v[2]]).norm();
        let diff: Vec<f64> = (0..6).map(|i| ne[i] - reaction[i]).collect();
        peak_force = peak_force.max(norm(&reaction[..3]));
        peak_moment = peak_moment.max(norm(&reaction[3..]));
        if norm(&diff[..3]) > worst_force {
            (worst_force, worst_force_t) = (norm(&diff[..3]), *t);
        }
        if norm(&diff[3..]) > worst_moment {
            (worst_moment, worst_moment_t) = (norm(&diff[3..]), *t);
        }
    }
    println!(
        "peak |knee force| {peak_force:.3} N, |moment| {peak_moment:.3} N m; largest \
         differences {worst_force:.3e} N ({:.1e} of peak) at t = {worst_force_t}, \
         {worst_moment:.3e} N m ({:.1e} of peak) at t = {worst_moment_t}",
        worst_force / peak_force,
        worst_moment / peak_moment,
    );
    assert!(peak_force > 500.0 && peak_moment > 20.0);
    assert!(
        worst_force <= 1e-7 * peak_force,
        "knee force: reaction output and Newton-Euler differ by {worst_force:e} N \
         (peak {peak_force} N)"
    );
    assert!(
        worst_moment <= 1e-7 * peak_moment,
        "knee moment: reaction output and Newton-Euler differ by {worst_moment:e} N m \
         (peak {peak_moment} N m)"
    );
}

/// A heel strike with a NaN or infinite entry, or the wrong length, is a
/// `BadInitialState` error, not a panic.
#[test]
fn non_finite_or_misshapen_heel_strikes_are_typed_errors() {
    let model = reference();
    let hs = sample(&model);
    let mut sim = Simulator::new(&model, &Folded);
    let mut out = Trajectory::default();
    let knee = model.coordinate_index("knee_extension").unwrap();
    let tz = model.coordinate_index("pelvis_tz").unwrap();
    let mut cases: Vec<(&str, Vec<f64>, Vec<f64>)> = vec![];
    let mut q = hs.q.clone();
    q[knee] = f64::NAN;
    cases.push(("NaN knee angle", q, hs.u.clone()));
    let mut q = hs.q.clone();
    q[tz] = f64::INFINITY;
    cases.push(("infinite pelvis height", q, hs.u.clone()));
    let mut u = hs.u.clone();
    u[tz] = f64::NAN;
    cases.push(("NaN pelvis_tz speed", hs.q.clone(), u));
    let mut u = hs.u.clone();
    u[tz] = f64::NEG_INFINITY;
    cases.push(("infinite pelvis_tz speed", hs.q.clone(), u));
    cases.push(("short q", hs.q[..5].to_vec(), hs.u.clone()));
    for (label, q, u) in cases {
        match sim.run(&hs.cfg, &q, &u, &mut out) {
            Err(SimulationError::BadInitialState(why)) => println!("{label}: {why}"),
            other => panic!("{label}: expected BadInitialState, got {other:?}"),
        }
    }
}

/// A control that becomes NaN during the run stops the integration with a typed
/// `NonFinite` error at the last good time.
#[test]
fn nan_stimulation_during_the_run_is_a_typed_error() {
    let model = reference();
    let hs = sample(&model);
    let mut cfg = hs.cfg.clone();
    let vasti = model.groups.iter().position(|g| g == "vasti").unwrap();
    cfg.controls.values[vasti][2] = f64::NAN;
    let mut sim = Simulator::new(&model, &Folded);
    let mut out = Trajectory::default();
    match sim.run(&cfg, &hs.q, &hs.u, &mut out) {
        Err(SimulationError::Integration(IntegrationError::NonFinite { t, .. })) => {
            // The stimulation is NaN from the first instant after the 50 ms node.
            assert!((0.045..=0.05).contains(&t), "stopped at t = {t}");
        }
        other => panic!("expected a NonFinite integration error, got {other:?}"),
    }
}

/// A heel strike with an absurd vertical speed (-1000 m/s) is refused with a typed
/// error. (Once the run "succeeded": the pelvis went 3.8 m below the floor and the
/// vertical GRF peaked at 6.9 MN.)
#[test]
fn absurd_heel_strike_speed_is_a_typed_error() {
    let model = reference();
    let hs = sample(&model);
    let (nq, tz) = (model.nq(), model.coordinate_index("pelvis_tz").unwrap());
    let mut u = hs.u.clone();
    u[tz] = -1000.0;
    let mut sim = Simulator::new(&model, &Folded);
    let mut out = Trajectory::default();
    match sim.run(&hs.cfg, &hs.q, &u, &mut out) {
        Err(e) => println!("refused: {e}"),
        Ok(()) => panic!(
            "a -1000 m/s heel strike ran without error: peak vertical GRF {:.3e} N, \
             lowest pelvis height {:.2} m",
            peaks(&out)[0],
            out.q
                .chunks(nq)
                .map(|c| c[tz])
                .fold(f64::INFINITY, f64::min)
        ),
    }
}
