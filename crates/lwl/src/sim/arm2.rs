//! A two-joint planar arm moving in a vertical plane, with its analytic rigid-body dynamics
//! `τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + b q̇`.
//!
//! Joint 1 turns link 1 about the base, `q1` measured from the horizontal; joint 2 turns
//! link 2 relative to link 1. Each link is a uniform rod of mass `m`, length `l`, centre of
//! mass at `l/2` and inertia `m l²/12` about it. With `a = I1 + I2 + m1 lc1² + m2 (l1² + lc2²)`,
//! `β = m2 l1 lc2`, `δ = I2 + m2 lc2²`:
//!
//! * `M(q) = [[a + 2β cos q2, δ + β cos q2], [δ + β cos q2, δ]]`,
//! * `C(q, q̇) q̇ = [−β sin q2 (2 q̇1 q̇2 + q̇2²), β sin q2 q̇1²]`,
//! * `g(q) = [(m1 lc1 + m2 l1) g cos q1 + m2 lc2 g cos(q1 + q2), m2 lc2 g cos(q1 + q2)]`,
//!
//! the Euler-Lagrange equations of `L = ½ q̇ᵀ M q̇ − V`,
//! `V = (m1 lc1 + m2 l1) g sin q1 + m2 lc2 g sin(q1 + q2)`.

use serde::{Deserialize, Serialize};

/// Physical parameters (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Arm2 {
    /// Link masses, kg.
    pub m: [f64; 2],
    /// Link lengths, m.
    pub l: [f64; 2],
    /// Gravity, m/s².
    pub g: f64,
    /// Viscous joint friction, N·m·s/rad.
    pub damping: [f64; 2],
}

impl Default for Arm2 {
    /// Two 1 kg, 0.5 m uniform rods, `g = 9.81`, friction 0.05 N·m·s/rad per joint.
    fn default() -> Self {
        Arm2 { m: [1.0, 1.0], l: [0.5, 0.5], g: 9.81, damping: [0.05, 0.05] }
    }
}

/// Joint state `(q, q̇)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct State {
    /// Joint angles, rad.
    pub q: [f64; 2],
    /// Joint velocities, rad/s.
    pub dq: [f64; 2],
}

impl Arm2 {
    fn consts(&self) -> (f64, f64, f64, f64, f64) {
        let lc = [self.l[0] / 2.0, self.l[1] / 2.0];
        let inertia = [self.m[0] * self.l[0].powi(2) / 12.0, self.m[1] * self.l[1].powi(2) / 12.0];
        let a = inertia[0]
            + inertia[1]
            + self.m[0] * lc[0] * lc[0]
            + self.m[1] * (self.l[0] * self.l[0] + lc[1] * lc[1]);
        let beta = self.m[1] * self.l[0] * lc[1];
        let delta = inertia[1] + self.m[1] * lc[1] * lc[1];
        let g1 = (self.m[0] * lc[0] + self.m[1] * self.l[0]) * self.g;
        let g2 = self.m[1] * lc[1] * self.g;
        (a, beta, delta, g1, g2)
    }

    /// The inertia matrix `M(q)`.
    pub fn mass_matrix(&self, q: [f64; 2]) -> [[f64; 2]; 2] {
        let (a, beta, delta, _, _) = self.consts();
        let c2 = q[1].cos();
        [[a + 2.0 * beta * c2, delta + beta * c2], [delta + beta * c2, delta]]
    }

    /// `C(q, q̇) q̇ + g(q) + b q̇`: every torque but the inertial one.
    pub fn bias(&self, s: &State) -> [f64; 2] {
        let (_, beta, _, g1, g2) = self.consts();
        let (q, dq) = (s.q, s.dq);
        let s2 = q[1].sin();
        let c12 = (q[0] + q[1]).cos();
        [
            -beta * s2 * (2.0 * dq[0] * dq[1] + dq[1] * dq[1])
                + g1 * q[0].cos()
                + g2 * c12
                + self.damping[0] * dq[0],
            beta * s2 * dq[0] * dq[0] + g2 * c12 + self.damping[1] * dq[1],
        ]
    }

    /// Inverse dynamics `τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + b q̇`.
    pub fn inverse(&self, s: &State, ddq: [f64; 2]) -> [f64; 2] {
        let m = self.mass_matrix(s.q);
        let h = self.bias(s);
        [m[0][0] * ddq[0] + m[0][1] * ddq[1] + h[0], m[1][0] * ddq[0] + m[1][1] * ddq[1] + h[1]]
    }

    /// Forward dynamics `q̈ = M(q)⁻¹ (τ − C q̇ − g − b q̇)`.
    pub fn forward(&self, s: &State, tau: [f64; 2]) -> [f64; 2] {
        let m = self.mass_matrix(s.q);
        let h = self.bias(s);
        let r = [tau[0] - h[0], tau[1] - h[1]];
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        [(m[1][1] * r[0] - m[0][1] * r[1]) / det, (m[0][0] * r[1] - m[1][0] * r[0]) / det]
    }

    /// Kinetic plus potential energy.
    pub fn energy(&self, s: &State) -> f64 {
        let m = self.mass_matrix(s.q);
        let dq = s.dq;
        let kinetic = 0.5
            * (m[0][0] * dq[0] * dq[0] + 2.0 * m[0][1] * dq[0] * dq[1] + m[1][1] * dq[1] * dq[1]);
        let (_, _, _, g1, g2) = self.consts();
        kinetic + g1 * s.q[0].sin() + g2 * (s.q[0] + s.q[1]).sin()
    }

    /// One RK4 step of length `dt` with the torque held constant; returns the new state.
    pub fn step(&self, s: &State, tau: [f64; 2], dt: f64) -> State {
        let deriv = |s: &State| (s.dq, self.forward(s, tau));
        let add = |s: &State, k: &([f64; 2], [f64; 2]), h: f64| State {
            q: [s.q[0] + h * k.0[0], s.q[1] + h * k.0[1]],
            dq: [s.dq[0] + h * k.1[0], s.dq[1] + h * k.1[1]],
        };
        let k1 = deriv(s);
        let k2 = deriv(&add(s, &k1, dt / 2.0));
        let k3 = deriv(&add(s, &k2, dt / 2.0));
        let k4 = deriv(&add(s, &k3, dt));
        let comb = |a: f64, b: f64, c: f64, d: f64| (a + 2.0 * b + 2.0 * c + d) / 6.0;
        State {
            q: [
                s.q[0] + dt * comb(k1.0[0], k2.0[0], k3.0[0], k4.0[0]),
                s.q[1] + dt * comb(k1.0[1], k2.0[1], k3.0[1], k4.0[1]),
            ],
            dq: [
                s.dq[0] + dt * comb(k1.1[0], k2.1[0], k3.1[0], k4.1[0]),
                s.dq[1] + dt * comb(k1.1[1], k2.1[1], k3.1[1], k4.1[1]),
            ],
        }
    }

    /// Hand position of joint angles `q`.
    pub fn hand(&self, q: [f64; 2]) -> [f64; 2] {
        [
            self.l[0] * q[0].cos() + self.l[1] * (q[0] + q[1]).cos(),
            self.l[0] * q[0].sin() + self.l[1] * (q[0] + q[1]).sin(),
        ]
    }

    /// Joint angles placing the hand at `p` with the elbow bent positively (`q2 ∈ (0, π)`),
    /// or `None` when `p` is out of reach.
    pub fn inverse_kinematics(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let (l1, l2) = (self.l[0], self.l[1]);
        let c2 = (p[0] * p[0] + p[1] * p[1] - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&c2) {
            return None;
        }
        let q2 = c2.acos();
        let q1 = p[1].atan2(p[0]) - (l2 * q2.sin()).atan2(l1 + l2 * q2.cos());
        Some([q1, q2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_conserves_energy_without_friction_or_torque() {
        let arm = Arm2 { damping: [0.0, 0.0], ..Arm2::default() };
        let mut s = State { q: [0.3, 1.1], dq: [2.0, -3.0] };
        let e0 = arm.energy(&s);
        let mut worst = 0.0f64;
        for _ in 0..10_000 {
            s = arm.step(&s, [0.0, 0.0], 1e-3);
            worst = worst.max((arm.energy(&s) - e0).abs());
        }
        // 10 s of chaotic double-pendulum motion; RK4 at 1 ms drifts far below this.
        assert!(worst < 1e-6 * (1.0 + e0.abs()), "energy drift {worst} (E0 = {e0})");
    }

    #[test]
    fn damping_dissipates_energy() {
        let arm = Arm2::default();
        let mut s = State { q: [0.3, 1.1], dq: [2.0, -3.0] };
        let e0 = arm.energy(&s);
        for _ in 0..2000 {
            s = arm.step(&s, [0.0, 0.0], 1e-3);
        }
        assert!(arm.energy(&s) < e0 - 1e-3);
    }

    /// The Euler-Lagrange equations by finite differences of the Lagrangian:
    /// `τ_i = d/dt ∂L/∂q̇_i − ∂L/∂q_i` (+ friction).
    #[test]
    fn inverse_dynamics_matches_finite_differences_of_the_lagrangian() {
        let arm = Arm2::default();
        let lagrangian = |q: [f64; 2], dq: [f64; 2]| {
            let s = State { q, dq };
            let m = arm.mass_matrix(q);
            let kinetic = 0.5
                * (m[0][0] * dq[0] * dq[0]
                    + 2.0 * m[0][1] * dq[0] * dq[1]
                    + m[1][1] * dq[1] * dq[1]);
            2.0 * kinetic - arm.energy(&s) // T − V
        };
        let h = 1e-5;
        for &(q, dq, ddq) in &[
            ([0.3, 1.1], [2.0, -3.0], [1.5, 0.7]),
            ([-1.0, 0.2], [-0.4, 0.9], [-2.0, 3.0]),
            ([2.0, -1.5], [0.0, 0.0], [0.0, 0.0]),
        ] {
            let s = State { q, dq };
            let tau = arm.inverse(&s, ddq);
            for i in 0..2 {
                // ∂L/∂q̇_i along the path q(t) = q + q̇ t + ½ q̈ t², q̇(t) = q̇ + q̈ t.
                let p_at = |t: f64| {
                    let qt = [
                        q[0] + dq[0] * t + 0.5 * ddq[0] * t * t,
                        q[1] + dq[1] * t + 0.5 * ddq[1] * t * t,
                    ];
                    let dqt = [dq[0] + ddq[0] * t, dq[1] + ddq[1] * t];
                    let (mut up, mut dn) = (dqt, dqt);
                    up[i] += h;
                    dn[i] -= h;
                    (lagrangian(qt, up) - lagrangian(qt, dn)) / (2.0 * h)
                };
                let dt = 1e-4;
                let ddt = (p_at(dt) - p_at(-dt)) / (2.0 * dt);
                let (mut up, mut dn) = (q, q);
                up[i] += h;
                dn[i] -= h;
                let dldq = (lagrangian(up, dq) - lagrangian(dn, dq)) / (2.0 * h);
                let want = ddt - dldq + arm.damping[i] * dq[i];
                assert!((tau[i] - want).abs() < 1e-4, "joint {i}: {} vs {want}", tau[i]);
            }
        }
    }

    #[test]
    fn forward_inverts_inverse_and_kinematics_round_trip() {
        let arm = Arm2::default();
        let s = State { q: [0.7, 0.9], dq: [-1.0, 2.0] };
        let ddq = arm.forward(&s, [3.0, -1.0]);
        let tau = arm.inverse(&s, ddq);
        assert!((tau[0] - 3.0).abs() < 1e-12 && (tau[1] + 1.0).abs() < 1e-12);
        let q = arm.inverse_kinematics([0.4, 0.5]).unwrap();
        let p = arm.hand(q);
        assert!((p[0] - 0.4).abs() < 1e-12 && (p[1] - 0.5).abs() < 1e-12);
        assert!(q[1] > 0.0);
        assert!(arm.inverse_kinematics([2.0, 0.0]).is_none());
    }
}
