//! Derivative-free minimisers for the batch oracle ([`super::oracle`]): a coordinate search
//! that scans a grid along each coordinate and refines the best cell by golden section,
//! a full grid over two coordinates, and Nelder-Mead. Costs that are not finite count as
//! `+∞`.

/// Golden-section steps of a line refinement (the bracket shrinks by 0.618 per step).
const GOLDEN_STEPS: usize = 20;

fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { f64::INFINITY }
}

/// A point and its cost.
#[derive(Debug, Clone)]
pub struct Best {
    /// Parameters.
    pub theta: Vec<f64>,
    /// Cost at `theta`.
    pub cost: f64,
}

/// Golden-section minimisation of `f` on `[a, b]`, starting from a known value at `x0`;
/// returns the best point seen.
fn golden(f: &mut impl FnMut(f64) -> f64, mut a: f64, mut b: f64, x0: f64, f0: f64) -> (f64, f64) {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut best_x, mut best_f) = (x0, f0);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (finite(f(c)), finite(f(d)));
    for _ in 0..GOLDEN_STEPS {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = finite(f(c));
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = finite(f(d));
        }
        for (x, v) in [(c, fc), (d, fd)] {
            if v < best_f {
                best_x = x;
                best_f = v;
            }
        }
    }
    (best_x, best_f)
}

/// Coordinate search from `start`: along each coordinate in turn, the grid
/// `lo, lo + step, ..., hi` (plus the current value) is scanned and the best cell refined by
/// golden section; cycles until a cycle improves the cost by less than `tol` (relative) or
/// after `max_cycles`.
pub fn coordinate_search(
    f: &mut impl FnMut(&[f64]) -> f64,
    start: &[f64],
    lo: f64,
    hi: f64,
    step: f64,
    max_cycles: usize,
    tol: f64,
) -> Best {
    let mut theta = start.to_vec();
    let mut cost = finite(f(&theta));
    let points = ((hi - lo) / step).round() as usize;
    for _ in 0..max_cycles {
        let before = cost;
        for i in 0..theta.len() {
            let (mut bx, mut bf) = (theta[i], cost);
            let mut line = |v: f64| {
                let old = theta[i];
                theta[i] = v;
                let c = finite(f(&theta));
                theta[i] = old;
                c
            };
            for k in 0..=points {
                let v = lo + step * k as f64;
                let c = line(v);
                if c < bf {
                    bx = v;
                    bf = c;
                }
            }
            let (x, v) = golden(&mut line, bx - step, bx + step, bx, bf);
            theta[i] = x;
            cost = v;
        }
        if before - cost <= tol * cost.abs() {
            break;
        }
    }
    Best { theta, cost }
}

/// The best point of the full grid `lo, lo + step, ..., hi` in two coordinates.
pub fn grid2(f: &mut impl FnMut(&[f64]) -> f64, lo: f64, hi: f64, step: f64) -> Best {
    let points = ((hi - lo) / step).round() as usize;
    let mut best = Best { theta: vec![lo, lo], cost: f64::INFINITY };
    for a in 0..=points {
        for b in 0..=points {
            let t = [lo + step * a as f64, lo + step * b as f64];
            let c = finite(f(&t));
            if c < best.cost {
                best = Best { theta: t.to_vec(), cost: c };
            }
        }
    }
    best
}

/// Nelder-Mead (reflection 1, expansion 2, contraction ½, shrink ½) from `start` with an
/// initial simplex of `scale` along each coordinate, at most `max_evals` evaluations.
pub fn nelder_mead(
    f: &mut impl FnMut(&[f64]) -> f64,
    start: &[f64],
    scale: f64,
    max_evals: usize,
) -> Best {
    let n = start.len();
    let mut simplex: Vec<Vec<f64>> = vec![start.to_vec()];
    for i in 0..n {
        let mut p = start.to_vec();
        p[i] += scale;
        simplex.push(p);
    }
    let mut costs: Vec<f64> = simplex.iter().map(|p| finite(f(p))).collect();
    let mut evals = n + 1;
    let along = |a: &[f64], b: &[f64], t: f64| -> Vec<f64> {
        a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect()
    };
    while evals < max_evals {
        let mut order: Vec<usize> = (0..=n).collect();
        order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
        simplex = order.iter().map(|&i| simplex[i].clone()).collect();
        costs = order.iter().map(|&i| costs[i]).collect();
        if (costs[n] - costs[0]).abs() <= 1e-12 * costs[0].abs() {
            break;
        }
        let mut centroid = vec![0.0; n];
        for p in &simplex[..n] {
            for (c, v) in centroid.iter_mut().zip(p) {
                *c += v / n as f64;
            }
        }
        let worst = simplex[n].clone();
        let reflected = along(&worst, &centroid, 2.0);
        let fr = finite(f(&reflected));
        evals += 1;
        if fr < costs[0] {
            let expanded = along(&worst, &centroid, 3.0);
            let fe = finite(f(&expanded));
            evals += 1;
            (simplex[n], costs[n]) = if fe < fr { (expanded, fe) } else { (reflected, fr) };
        } else if fr < costs[n - 1] {
            (simplex[n], costs[n]) = (reflected, fr);
        } else {
            let contracted = along(&worst, &centroid, if fr < costs[n] { 1.5 } else { 0.5 });
            let fc = finite(f(&contracted));
            evals += 1;
            if fc < costs[n].min(fr) {
                (simplex[n], costs[n]) = (contracted, fc);
            } else {
                for i in 1..=n {
                    simplex[i] = along(&simplex[0], &simplex[i], 0.5);
                    costs[i] = finite(f(&simplex[i]));
                }
                evals += n;
            }
        }
    }
    let k = (0..=n).min_by(|&a, &b| costs[a].total_cmp(&costs[b])).expect("non-empty");
    Best { theta: simplex[k].clone(), cost: costs[k] }
}
