//! `lwl demo figure8`: a simulated two-joint arm tracks a figure 8 with a low-gain PD
//! controller plus learned inverse dynamics as feedforward, learning online while it tracks
//! (Constructive paper §4.4, Humanoids §4.2), then the interference test: learn the upper 8,
//! then the lower 8, then return to the upper 8.
//!
//! Setup (all fixed, documented in `docs/realtime.md`): the arm of [`lwl::sim::arm2`]
//! (two 1 kg, 0.5 m rods, friction 0.05 N·m·s/rad, gravity along −y), RK4 at 1 ms, control
//! and learning at 1 kHz with the torque held over each step. Desired hand path: `x = cx +
//! 0.10 sin(2ωt)`, `y = cy + 0.15 sin(ωt)`, period 1.5 s, upper 8 centred at (0.35, 0.45) m,
//! lower 8 at (0.35, −0.05) m, joint targets by inverse kinematics (elbow up) with
//! velocities and accelerations by central differences. PD gains `Kp = (20, 10)` N·m/rad,
//! `Kd = (2, 1)` N·m·s/rad. The learner maps `(q, q̇, q̈)` (the measured state and
//! acceleration) to the applied torque; the feedforward is its prediction at `(q_d, q̇_d,
//! q̈_d)`.

use anyhow::{Result, bail};
use lwl::lwpr::{Cursor, Steps};
use lwl::sim::arm2::{Arm2, State};
use lwl::{Learner, Lwpr, LwprParams};
use serde::Serialize;
use std::path::PathBuf;

const DT: f64 = 1e-3;
const PERIOD: f64 = 1.5;
const UPPER: [f64; 2] = [0.35, 0.45];
const LOWER: [f64; 2] = [0.35, -0.05];
const KP: [f64; 2] = [20.0, 10.0];
const KD: [f64; 2] = [2.0, 1.0];
/// Seconds to move between the two 8s.
const TRANSITION: f64 = 1.0;

/// Arguments of `lwl demo figure8`.
#[derive(clap::Args, Debug, Clone)]
pub struct Figure8Args {
    /// Learner of the inverse dynamics: `lwpr` or `rfwr`.
    #[arg(long, default_value = "lwpr")]
    pub algo: String,
    /// Seconds of learning on the upper 8 (and again on the lower 8).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Where the plots go (`figure8.png`, `figure8.svg`).
    #[arg(long, default_value = "figure8-out")]
    pub out_dir: PathBuf,
    /// Learner parameters `key=value` (applied after the demo's own).
    #[arg(long = "set", value_parser = crate::algos::parse_set)]
    pub sets: Vec<(String, String)>,
}

/// What the demo reports (radians, joint space).
#[derive(Debug, Clone, Serialize)]
pub struct Figure8Report {
    /// RMS joint error tracking the upper 8 with PD only (after a settling period).
    pub rms_error_no_ff: f64,
    /// RMS joint error over the last second of learning on the upper 8.
    pub rms_error_after_60s: f64,
    /// RMS joint error over the 10th second of learning.
    pub rms_error_after_10s: f64,
    /// Upper 8 with learning frozen, before the lower-8 phase.
    pub upper8_error_before: f64,
    /// Upper 8 with learning frozen, after the lower-8 phase.
    pub upper8_error_after: f64,
    /// Lower 8 with learning frozen, at the end of its phase.
    pub lower8_error: f64,
    /// RMS joint error per second of learning on the upper 8.
    pub error_per_second: Vec<f64>,
    /// RMS joint error per second of learning on the lower 8.
    pub lower_error_per_second: Vec<f64>,
    /// Receptive fields at the end (per output).
    pub fields: Vec<usize>,
    /// Seconds of learning per 8.
    pub seconds: f64,
}

/// The learned feedforward: LWPR with neighbour-confined calls, or any [`Learner`].
enum Model {
    Lwpr { model: Box<Lwpr>, learn: Cursor, look: Cursor },
    Other(Box<dyn Learner>),
}

impl Model {
    fn learn(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        match self {
            Model::Lwpr { model, learn, .. } => {
                let mut yp = [0.0; 2];
                model.update_with(x, y, learn, &mut yp)?;
            }
            Model::Other(m) => m.learn(x, y)?,
        }
        Ok(())
    }
    fn predict(&mut self, x: &[f64], y: &mut [f64]) -> Result<()> {
        match self {
            Model::Lwpr { model, look, .. } => model.predict_with(x, look, y)?,
            Model::Other(m) => m.predict(x, y)?,
        }
        Ok(())
    }
    fn n_fields(&self) -> Vec<usize> {
        match self {
            Model::Lwpr { model, .. } => model.n_fields(),
            Model::Other(m) => m.n_fields(),
        }
    }
}

/// Input scales: rough spreads of `q`, `q̇`, `q̈` on these paths, and of the torques.
const NORM_IN: [f64; 6] = [0.5, 0.5, 1.0, 1.0, 10.0, 10.0];
const NORM_OUT: [f64; 2] = [3.0, 1.0];

fn build(args: &Figure8Args) -> Result<Model> {
    match args.algo.as_str() {
        "lwpr" => {
            // The guarded metric-step rules: an arm learning online sees its data in
            // temporal order (README, "Which rules").
            let mut p = LwprParams::new(6, 2)
                .init_d(15.0)
                .init_alpha(100.0)
                .w_gen(0.2)
                .steps(Steps::Guarded)
                .norm_in(NORM_IN.to_vec())
                .norm_out(NORM_OUT.to_vec());
            for (k, v) in &args.sets {
                lwl::learner::ParamText::set_text(&mut p, k, v)?;
            }
            let mut model = Box::new(p.build()?);
            model.enable_neighbours();
            Ok(Model::Lwpr { model, learn: Cursor::new(2), look: Cursor::new(2) })
        }
        other => {
            // Any other learner the CLI knows, with the same scales. RFWR's default
            // `init_d = 25` (the cross benchmark's) is far too narrow for these six scaled
            // inputs: `init_d = 5` unless the user sets it (measured in docs/realtime.md).
            let mut sets = args.sets.clone();
            if other == "rfwr" && !sets.iter().any(|(k, _)| k == "init_d") {
                sets.insert(0, ("init_d".to_string(), "5".to_string()));
            }
            let spec = crate::algos::Spec {
                algo: other,
                n_in: 6,
                n_out: 2,
                sets: &sets,
                normalization: Some((NORM_IN.to_vec(), NORM_OUT.to_vec())),
                seed: 1,
            };
            Ok(Model::Other(crate::algos::build_model(&spec)?.into_learner()))
        }
    }
}

/// The desired hand centre at time `t` of a phase moving from `from` to `to` over
/// `TRANSITION` seconds (smoothstep), or staying at `to` when `from == to`.
#[derive(Clone, Copy)]
struct Path {
    from: [f64; 2],
    to: [f64; 2],
    /// When the transition starts (the figure-8 phase runs on absolute time).
    t0: f64,
}

impl Path {
    fn hand(&self, t: f64) -> [f64; 2] {
        let u = ((t - self.t0) / TRANSITION).clamp(0.0, 1.0);
        let s = u * u * (3.0 - 2.0 * u);
        let c = [
            self.from[0] + s * (self.to[0] - self.from[0]),
            self.from[1] + s * (self.to[1] - self.from[1]),
        ];
        let w = 2.0 * std::f64::consts::PI / PERIOD;
        [c[0] + 0.10 * (2.0 * w * t).sin(), c[1] + 0.15 * (w * t).sin()]
    }
    fn joints(&self, arm: &Arm2, t: f64) -> [f64; 2] {
        arm.inverse_kinematics(self.hand(t)).expect("the paths are inside the workspace")
    }
    /// `(q_d, q̇_d, q̈_d)` by central differences of the inverse kinematics.
    fn desired(&self, arm: &Arm2, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let h = 1e-3;
        let (a, b, c) = (self.joints(arm, t - h), self.joints(arm, t), self.joints(arm, t + h));
        let d = |i: usize| (c[i] - a[i]) / (2.0 * h);
        let dd = |i: usize| (c[i] - 2.0 * b[i] + a[i]) / (h * h);
        (b, [d(0), d(1)], [dd(0), dd(1)])
    }
}

struct Sim {
    arm: Arm2,
    s: State,
    /// Simulated time, s.
    t: f64,
    /// Hand paths, desired and actual, of the current recording.
    rec: Vec<([f64; 2], [f64; 2])>,
}

impl Sim {
    /// Runs `seconds` on `path`; feedforward if `ff`, learning if `learn`. Returns the RMS
    /// joint error of each whole second. Records the hand path over `[rec_from, rec_to)`.
    fn run(
        &mut self,
        model: &mut Model,
        path: Path,
        seconds: f64,
        ff: bool,
        learn: bool,
        rec: (f64, f64),
    ) -> Result<Vec<f64>> {
        let steps = (seconds / DT).round() as usize;
        let per_sec = (1.0 / DT).round() as usize;
        let (mut sum, mut errs) = (0.0, Vec::new());
        let mut tau_ff = [0.0; 2];
        let t_start = self.t;
        for k in 0..steps {
            let t = t_start + k as f64 * DT;
            let rel = t - t_start;
            let (qd, dqd, ddqd) = path.desired(&self.arm, t);
            if ff {
                model.predict(&[qd[0], qd[1], dqd[0], dqd[1], ddqd[0], ddqd[1]], &mut tau_ff)?;
            }
            let mut tau = [0.0; 2];
            for i in 0..2 {
                tau[i] =
                    KP[i] * (qd[i] - self.s.q[i]) + KD[i] * (dqd[i] - self.s.dq[i]) + tau_ff[i];
            }
            let e2 = (qd[0] - self.s.q[0]).powi(2) + (qd[1] - self.s.q[1]).powi(2);
            sum += e2;
            if rel >= rec.0 && rel < rec.1 {
                self.rec.push((self.arm.hand(qd), self.arm.hand(self.s.q)));
            }
            if learn {
                let ddq = self.arm.forward(&self.s, tau);
                let x = [self.s.q[0], self.s.q[1], self.s.dq[0], self.s.dq[1], ddq[0], ddq[1]];
                model.learn(&x, &tau)?;
            }
            self.s = self.arm.step(&self.s, tau, DT);
            self.t = t_start + (k + 1) as f64 * DT;
            if !self.s.q.iter().chain(&self.s.dq).all(|v| v.is_finite()) {
                bail!("the simulated arm diverged");
            }
            if (k + 1) % per_sec == 0 {
                errs.push((sum / per_sec as f64).sqrt());
                sum = 0.0;
            }
        }
        Ok(errs)
    }
}

type Recording = Vec<([f64; 2], [f64; 2])>;

/// Runs the demo (no output); returns the report and the three recorded paths.
pub fn simulate(args: &Figure8Args) -> Result<(Figure8Report, [Recording; 3])> {
    if !(args.seconds >= 2.0 && args.seconds.is_finite()) {
        bail!("--seconds must be at least 2");
    }
    let arm = Arm2::default();
    let upper = Path { from: UPPER, to: UPPER, t0: 0.0 };
    let start = |path: Path| {
        let (q, dq, _) = path.desired(&arm, 0.0);
        Sim { arm, s: State { q, dq }, t: 0.0, rec: Vec::new() }
    };
    let mut model = build(args)?;
    // PD alone: settle one period, measure two, record the second.
    let mut sim = start(upper);
    sim.run(&mut model, upper, 2.0 * PERIOD, false, false, (PERIOD, 2.0 * PERIOD))?;
    let no_ff_rec = std::mem::take(&mut sim.rec);
    let rms_error_no_ff = joint_rms(&arm, &mut model, upper, PERIOD, 2.0 * PERIOD, false)?;

    // Learning on the upper 8.
    let mut sim = start(upper);
    let s = args.seconds;
    let mut error_per_second = sim.run(
        &mut model,
        upper,
        10.0f64.min(s),
        true,
        true,
        (10.0f64.min(s) - PERIOD, 10.0f64.min(s)),
    )?;
    let after10 = std::mem::take(&mut sim.rec);
    if s > 10.0 {
        let rest =
            sim.run(&mut model, upper, s - 10.0, true, true, (s - 10.0 - PERIOD, s - 10.0))?;
        error_per_second.extend(rest);
    }
    let after_s = if s > 10.0 { std::mem::take(&mut sim.rec) } else { after10.clone() };
    let rms_error_after_10s = error_per_second.get(9).copied().unwrap_or(f64::NAN);
    let rms_error_after_60s = *error_per_second.last().unwrap_or(&f64::NAN);
    let frozen =
        |model: &mut Model, path: Path| joint_rms(&arm, model, path, PERIOD, 2.0 * PERIOD, true);
    let upper8_error_before = frozen(&mut model, upper)?;
    // The lower 8, reached through a transition from where the arm is.
    let down = Path { from: UPPER, to: LOWER, t0: sim.t };
    sim.run(&mut model, down, TRANSITION, true, true, (0.0, 0.0))?;
    let lower = Path { from: LOWER, to: LOWER, t0: 0.0 };
    let lower_error_per_second = sim.run(&mut model, lower, s, true, true, (0.0, 0.0))?;
    let lower8_error = frozen(&mut model, lower)?;
    let upper8_error_after = frozen(&mut model, upper)?;
    let report = Figure8Report {
        rms_error_no_ff,
        rms_error_after_60s,
        rms_error_after_10s,
        upper8_error_before,
        upper8_error_after,
        lower8_error,
        error_per_second,
        lower_error_per_second,
        fields: model.n_fields(),
        seconds: s,
    };
    Ok((report, [no_ff_rec, after10, after_s]))
}

/// RMS joint error over `[from, from + len)` of a run starting on `path` (learning off).
fn joint_rms(
    arm: &Arm2,
    model: &mut Model,
    path: Path,
    from: f64,
    len: f64,
    ff: bool,
) -> Result<f64> {
    let (q, dq, _) = path.desired(arm, 0.0);
    let mut s = State { q, dq };
    let steps = ((from + len) / DT).round() as usize;
    let skip = (from / DT).round() as usize;
    let (mut sum, mut count) = (0.0, 0usize);
    let mut tau_ff = [0.0; 2];
    for k in 0..steps {
        let t = k as f64 * DT;
        let (qd, dqd, ddqd) = path.desired(arm, t);
        if ff {
            model.predict(&[qd[0], qd[1], dqd[0], dqd[1], ddqd[0], ddqd[1]], &mut tau_ff)?;
        }
        let mut tau = [0.0; 2];
        for i in 0..2 {
            tau[i] = KP[i] * (qd[i] - s.q[i]) + KD[i] * (dqd[i] - s.dq[i]) + tau_ff[i];
        }
        if k >= skip {
            sum += (qd[0] - s.q[0]).powi(2) + (qd[1] - s.q[1]).powi(2);
            count += 1;
        }
        s = arm.step(&s, tau, DT);
    }
    Ok((sum / count.max(1) as f64).sqrt())
}

/// `lwl demo figure8`.
pub fn run(args: &Figure8Args) -> Result<()> {
    let (r, recs) = simulate(args)?;
    std::fs::create_dir_all(&args.out_dir)?;
    let png = args.out_dir.join("figure8.png");
    let svg = args.out_dir.join("figure8.svg");
    crate::figure8_plot::draw_png(&png, &recs, &r)?;
    crate::figure8_plot::draw_svg(&svg, &recs, &r)?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    println!("Figure-8 tracking, two-joint arm, {} feedforward learned online.", args.algo);
    println!("PD only (no feedforward): RMS joint error {:.4} rad", r.rms_error_no_ff);
    println!("Learning on the upper 8, RMS joint error per second:");
    for (i, e) in r.error_per_second.iter().enumerate() {
        println!("  {:>4} s  {:.4} rad", i + 1, e);
    }
    println!("Interference test (learning frozen while measuring):");
    println!("  upper 8 before the lower-8 phase  {:.4} rad", r.upper8_error_before);
    println!("  lower 8 after {} s of learning     {:.4} rad", r.seconds, r.lower8_error);
    println!("  upper 8 after the lower-8 phase   {:.4} rad", r.upper8_error_after);
    println!("Fields per output: {:?}", r.fields);
    println!("Plots: {} and {}", png.display(), svg.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learning_the_feedforward_reduces_the_tracking_error_without_interference() {
        let args = Figure8Args {
            algo: "lwpr".into(),
            seconds: 8.0,
            json: true,
            out_dir: PathBuf::from("unused"),
            sets: vec![],
        };
        let (r, recs) = simulate(&args).unwrap();
        assert!(r.rms_error_no_ff > 0.1, "PD alone should track badly: {}", r.rms_error_no_ff);
        assert!(r.rms_error_after_60s < 0.2 * r.rms_error_no_ff, "{r:?}");
        assert!(r.upper8_error_before < 0.2 * r.rms_error_no_ff, "{r:?}");
        assert!(r.upper8_error_after < 0.5 * r.rms_error_no_ff, "{r:?}");
        assert_eq!(r.error_per_second.len(), 8);
        assert!(recs.iter().all(|rec| rec.len() == 1500));
    }

    #[test]
    fn an_unknown_learner_is_an_error() {
        let args = Figure8Args {
            algo: "nope".into(),
            seconds: 3.0,
            json: true,
            out_dir: PathBuf::from("unused"),
            sets: vec![],
        };
        assert!(simulate(&args).is_err());
    }
}
