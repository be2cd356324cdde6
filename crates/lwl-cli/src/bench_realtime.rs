//! `lwl bench realtime`: the latency budget of 7 LWPR outputs with 21 inputs on the arm7
//! stream, a learner beside a controller; `lwl bench growth`: exhaustive against
//! neighbour-confined calls as the number of fields grows.

use anyhow::{Context, Result, bail};
use lwl::lwpr::{Cursor, Steps};
use lwl::realtime::Publisher;
use lwl::{Lwpr, LwprParams, Table};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// `lwl bench ...`.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    #[command(subcommand)]
    what: BenchWhat,
}

#[derive(clap::Subcommand, Debug, Clone)]
enum BenchWhat {
    /// Learner and controller on the arm7 stream: rates and latency percentiles.
    Realtime(RealtimeArgs),
    /// Exhaustive against neighbour-confined lookups and updates as fields grow.
    Growth(GrowthArgs),
}

/// Arguments of `lwl bench realtime`.
#[derive(clap::Args, Debug, Clone)]
pub struct RealtimeArgs {
    /// The arm7 training CSV (inputs q1..q7, dq1..dq7, ddq1..ddq7; targets tau1..tau7).
    #[arg(long, default_value = "../shared/data/arm7_train.csv")]
    pub data: String,
    /// Seconds measured (after the warm-up).
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Samples learned (in stream order) before measuring.
    #[arg(long, default_value_t = 20000)]
    pub warmup: usize,
    /// Scan every field instead of the neighbourhood of the previous winner.
    #[arg(long)]
    pub no_neighbours: bool,
    /// 1: one thread pinned to one core interleaving one update with `--ratio` lookups;
    /// 2: a learner thread and a controller thread pinned to two cores.
    #[arg(long, default_value_t = 1)]
    pub cores: usize,
    /// Lookups per update in the one-core loop.
    #[arg(long, default_value_t = 10)]
    pub ratio: usize,
    /// Two cores: publish a snapshot after this many updates...
    #[arg(long, default_value_t = 100)]
    pub publish_every: u64,
    /// ...or after this many milliseconds, whichever comes first.
    #[arg(long, default_value_t = 10)]
    pub publish_ms: u64,
    /// Initial metric `init_d·I` (inputs normalised by their training std). The default and
    /// `--init-alpha`'s are the arm7 settings of the LWPR accuracy figures (README).
    #[arg(long, default_value_t = ARM7_INIT_D)]
    pub init_d: f64,
    /// Initial learning rate of the metric.
    #[arg(long, default_value_t = ARM7_INIT_ALPHA)]
    pub init_alpha: f64,
    /// Activation below which a new field is created.
    #[arg(long, default_value_t = 0.2)]
    pub w_gen: f64,
    /// Run the measuring threads under the real-time FIFO scheduler at this priority
    /// (1-99, Linux; needs root or CAP_SYS_NICE) with all memory locked, as a robot's control
    /// thread runs: other processes and kernel threads then cannot preempt them. 0: the
    /// normal scheduler.
    #[arg(long, default_value_t = 0)]
    pub rt_priority: i32,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Latency percentiles of one kind of call, in microseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    /// Calls measured.
    pub calls: usize,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Maximum.
    pub max_us: f64,
}

impl Latency {
    fn from_nanos(mut v: Vec<u64>) -> Latency {
        v.sort_unstable();
        let at = |p: f64| {
            if v.is_empty() {
                return 0.0;
            }
            let i = ((v.len() as f64 * p).ceil() as usize).clamp(1, v.len()) - 1;
            v[i] as f64 / 1e3
        };
        Latency {
            calls: v.len(),
            p50_us: at(0.5),
            p99_us: at(0.99),
            p999_us: at(0.999),
            max_us: v.last().map_or(0.0, |&m| m as f64 / 1e3),
        }
    }
}

/// What `lwl bench realtime` reports.
#[derive(Debug, Clone, Serialize)]
pub struct RealtimeReport {
    /// Cores used (1 or 2).
    pub cores: usize,
    /// Whether lookups and updates used the neighbour lists.
    pub neighbours: bool,
    /// Sustained 7-output updates per second (wall clock).
    pub update_hz: f64,
    /// 7-output lookups per second (wall clock).
    pub lookup_hz: f64,
    /// 99.9th percentile of the 7-output lookup, µs.
    pub lookup_p999_us: f64,
    /// Latency of the 7-output update call.
    pub update: Latency,
    /// Latency of the 7-output lookup call (snapshot load included with two cores).
    pub lookup: Latency,
    /// Fields per output at the end.
    pub fields: Vec<usize>,
    /// Mean neighbour-list length.
    pub mean_neighbours: f64,
    /// Share of per-output searches confined to a neighbourhood (lookups).
    pub lookup_confined: f64,
    /// Median time to clone the model (the cost of one publish), ms.
    pub clone_ms: f64,
    /// Snapshots published (two cores).
    pub published: u64,
    /// Whether pinning the threads to cores succeeded.
    pub pinned: bool,
    /// FIFO priority the measuring threads ran at (0: normal scheduler, or `--rt-priority`
    /// was refused).
    pub rt_priority: i32,
}

struct Stream {
    x: Vec<f64>,
    y: Vec<f64>,
    n: usize,
}

impl Stream {
    fn len(&self) -> usize {
        self.y.len() / 7
    }
    fn xi(&self, i: usize) -> &[f64] {
        let i = i % self.len();
        &self.x[i * 21..(i + 1) * 21]
    }
    fn yi(&self, i: usize) -> &[f64] {
        let i = i % self.len();
        &self.y[i * 7..(i + 1) * 7]
    }
    /// The controller's query between samples `i` and `i + 1` at fraction `f`.
    fn between(&self, i: usize, f: f64, out: &mut [f64]) {
        let (a, b) = (self.xi(i), self.xi(i + 1));
        for k in 0..self.n {
            out[k] = a[k] + f * (b[k] - a[k]);
        }
    }
}

fn arm7_names() -> (Vec<String>, Vec<String>) {
    let mut inputs = Vec::new();
    for pre in ["q", "dq", "ddq"] {
        for j in 1..=7 {
            inputs.push(format!("{pre}{j}"));
        }
    }
    (inputs, (1..=7).map(|j| format!("tau{j}")).collect())
}

fn load_arm7(path: &str) -> Result<Stream> {
    let mut p = std::path::PathBuf::from(path);
    if !p.exists() {
        // Also accept running from the repository root beside `shared/`.
        let alt = std::path::Path::new("/work/shared/data/arm7_train.csv");
        if alt.exists() && path == "../shared/data/arm7_train.csv" {
            p = alt.to_path_buf();
        }
    }
    let table = Table::from_csv_path(&p).with_context(|| format!("reading {}", p.display()))?;
    let (inputs, targets) = arm7_names();
    let d = table.dataset(&inputs, &targets)?;
    Ok(Stream { x: d.x, y: d.y, n: 21 })
}

/// `init_d` of the arm7 model (the settings of the README's LWPR arm7 figures).
const ARM7_INIT_D: f64 = 0.5;
/// `init_alpha` of the arm7 model.
const ARM7_INIT_ALPHA: f64 = 1000.0;

/// The arm7 model: 21 inputs and 7 outputs normalised by their training std, with the
/// guarded metric-step rules, the choice for a robot's data in temporal order (README,
/// "Which rules"; the reference rules grow 2-3× the fields there).
fn arm7_model(s: &Stream, init_d: f64, init_alpha: f64, w_gen: f64) -> Result<Lwpr> {
    let norm_in = lwl::norm::column_std(&s.x, 21);
    let norm_out = lwl::norm::column_std(&s.y, 7);
    Ok(LwprParams::new(21, 7)
        .init_d(init_d)
        .init_alpha(init_alpha)
        .w_gen(w_gen)
        .steps(Steps::Guarded)
        .norm_in(norm_in)
        .norm_out(norm_out)
        .build()?)
}

fn pin(core: usize) -> bool {
    match core_affinity::get_core_ids() {
        Some(ids) if !ids.is_empty() => core_affinity::set_for_current(ids[core % ids.len()]),
        _ => false,
    }
}

/// Puts the current thread under `SCHED_FIFO` at `priority` and locks the process's memory
/// (current and future pages, so no page fault interrupts a call); returns the priority in
/// force (0 when `priority` is 0 or the system refused).
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn realtime_priority(priority: i32) -> i32 {
    if priority <= 0 {
        return 0;
    }
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: plain system calls on the calling thread/process with a valid, initialised
    // argument; failure is reported through the return value only.
    let ok = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
    if !ok {
        return 0;
    }
    // SAFETY: as above; locking memory changes no Rust-visible state.
    unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    priority
}

#[cfg(not(target_os = "linux"))]
fn realtime_priority(_priority: i32) -> i32 {
    0
}

fn median_clone_ms(m: &Lwpr) -> f64 {
    let t: Vec<f64> = (0..5)
        .map(|_| {
            let s = Instant::now();
            let c = m.clone();
            let e = s.elapsed().as_secs_f64() * 1e3;
            drop(c);
            e
        })
        .collect();
    lwl::metrics::median(&t)
}

/// Runs the benchmark.
pub fn realtime(args: &RealtimeArgs) -> Result<RealtimeReport> {
    if args.cores != 1 && args.cores != 2 {
        bail!("--cores must be 1 or 2, got {}", args.cores);
    }
    if args.seconds.is_nan() || args.seconds <= 0.0 {
        bail!("--seconds must be positive");
    }
    if !(0..=99).contains(&args.rt_priority) {
        bail!("--rt-priority must be 0 (off) or 1-99, got {}", args.rt_priority);
    }
    let stream = load_arm7(&args.data)?;
    let mut model = arm7_model(&stream, args.init_d, args.init_alpha, args.w_gen)?;
    // The warm-up model is bit for bit the same either way; the confined path is faster.
    let mut yp = [0.0; 7];
    let mut cur = Cursor::new(7);
    for i in 0..args.warmup {
        model.update_with(stream.xi(i), stream.yi(i), &mut cur, &mut yp)?;
    }
    let use_nb = !args.no_neighbours;
    if !use_nb {
        model.disable_neighbours();
    }
    let clone_ms = median_clone_ms(&model);
    let seconds = Duration::from_secs_f64(args.seconds);
    if args.cores == 1 {
        one_core(args, &stream, model, use_nb, seconds, clone_ms)
    } else {
        two_cores(args, stream, model, use_nb, seconds, clone_ms)
    }
}

fn one_core(
    args: &RealtimeArgs,
    s: &Stream,
    mut model: Lwpr,
    use_nb: bool,
    seconds: Duration,
    clone_ms: f64,
) -> Result<RealtimeReport> {
    let pinned = pin(0);
    let rt = realtime_priority(args.rt_priority);
    let (mut ucur, mut lcur) = (Cursor::new(7), Cursor::new(7));
    let (mut yp, mut y, mut q) = ([0.0; 7], [0.0; 7], [0.0; 21]);
    let mut up_ns = Vec::with_capacity(1 << 16);
    let mut look_ns = Vec::with_capacity(1 << 20);
    let start = Instant::now();
    let mut i = args.warmup;
    while start.elapsed() < seconds {
        let t = Instant::now();
        if use_nb {
            model.update_with(s.xi(i), s.yi(i), &mut ucur, &mut yp)?;
        } else {
            model.update(s.xi(i), s.yi(i), &mut yp)?;
        }
        up_ns.push(t.elapsed().as_nanos() as u64);
        for r in 0..args.ratio {
            s.between(i, r as f64 / args.ratio as f64, &mut q);
            let t = Instant::now();
            if use_nb {
                model.predict_with(&q, &mut lcur, &mut y)?;
            } else {
                model.predict(&q, &mut y)?;
            }
            look_ns.push(t.elapsed().as_nanos() as u64);
        }
        i += 1;
    }
    let wall = start.elapsed().as_secs_f64();
    Ok(report(
        1,
        use_nb,
        up_ns.len() as f64 / wall,
        look_ns.len() as f64 / wall,
        up_ns,
        look_ns,
        &model,
        &lcur,
        clone_ms,
        0,
        pinned,
        rt,
    ))
}

fn two_cores(
    args: &RealtimeArgs,
    s: Stream,
    model: Lwpr,
    use_nb: bool,
    seconds: Duration,
    clone_ms: f64,
) -> Result<RealtimeReport> {
    let s = Arc::new(s);
    let now_at = Arc::new(AtomicUsize::new(args.warmup));
    let stop = Arc::new(AtomicBool::new(false));
    let mut publisher =
        Publisher::new(model, args.publish_every, Duration::from_millis(args.publish_ms));
    let reader = publisher.reader();
    let rt_priority = args.rt_priority;
    let controller = {
        let (s, now_at, stop) = (Arc::clone(&s), Arc::clone(&now_at), Arc::clone(&stop));
        std::thread::spawn(move || {
            let pinned = pin(1);
            let rt = realtime_priority(rt_priority);
            let mut cur = Cursor::new(7);
            let (mut y, mut q) = ([0.0; 7], [0.0; 21]);
            let mut ns = Vec::with_capacity(1 << 22);
            let mut r = 0usize;
            let start = Instant::now();
            while !stop.load(Ordering::Relaxed) {
                s.between(now_at.load(Ordering::Relaxed), (r % 10) as f64 / 10.0, &mut q);
                r += 1;
                let t = Instant::now();
                let snap = reader.snapshot();
                let res = if use_nb {
                    snap.model.predict_with(&q, &mut cur, &mut y)
                } else {
                    snap.model.predict(&q, &mut y)
                };
                drop(snap);
                ns.push(t.elapsed().as_nanos() as u64);
                res.expect("lookup of a finite stream sample");
            }
            (ns, cur, start.elapsed().as_secs_f64(), pinned, rt)
        })
    };
    let pinned = pin(0);
    let rt = realtime_priority(args.rt_priority);
    let mut cur = Cursor::new(7);
    let mut yp = [0.0; 7];
    let mut up_ns = Vec::with_capacity(1 << 16);
    let start = Instant::now();
    let mut i = args.warmup;
    while start.elapsed() < seconds {
        let t = Instant::now();
        publisher.learn(|m| {
            if use_nb {
                m.update_with(s.xi(i), s.yi(i), &mut cur, &mut yp)
            } else {
                m.update(s.xi(i), s.yi(i), &mut yp)
            }
        })?;
        up_ns.push(t.elapsed().as_nanos() as u64);
        i += 1;
        now_at.store(i, Ordering::Relaxed);
    }
    let wall = start.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let (look_ns, lcur, look_wall, pinned_c, rt_c) = controller.join().expect("controller thread");
    Ok(report(
        2,
        use_nb,
        up_ns.len() as f64 / wall,
        look_ns.len() as f64 / look_wall,
        up_ns,
        look_ns,
        publisher.model(),
        &lcur,
        clone_ms,
        publisher.version(),
        pinned && pinned_c,
        rt.min(rt_c),
    ))
}

fn report(
    cores: usize,
    neighbours: bool,
    update_hz: f64,
    lookup_hz: f64,
    up_ns: Vec<u64>,
    look_ns: Vec<u64>,
    model: &Lwpr,
    lcur: &Cursor,
    clone_ms: f64,
    published: u64,
    pinned: bool,
    rt_priority: i32,
) -> RealtimeReport {
    let lookup = Latency::from_nanos(look_ns);
    let searches = (lcur.confined() + lcur.exhaustive()).max(1);
    RealtimeReport {
        cores,
        neighbours,
        update_hz,
        lookup_hz,
        lookup_p999_us: lookup.p999_us,
        update: Latency::from_nanos(up_ns),
        lookup,
        fields: model.n_fields(),
        mean_neighbours: model.mean_neighbours(),
        lookup_confined: lcur.confined() as f64 / searches as f64,
        clone_ms,
        published,
        pinned,
        rt_priority,
    }
}

fn print_latency(name: &str, l: &Latency) {
    println!(
        "  {name:<8} {:>9} calls  p50 {:>8.1} µs  p99 {:>8.1} µs  p99.9 {:>8.1} µs  max {:>9.1} µs",
        l.calls, l.p50_us, l.p99_us, l.p999_us, l.max_us
    );
}

/// Arguments of `lwl bench growth`.
#[derive(clap::Args, Debug, Clone)]
pub struct GrowthArgs {
    /// `arm7` (the CSV of `--data`) or `cross20d`.
    #[arg(long, default_value = "arm7")]
    pub dataset: String,
    /// The arm7 training CSV.
    #[arg(long, default_value = "../shared/data/arm7_train.csv")]
    pub data: String,
    /// Samples learned in all.
    #[arg(long, default_value_t = 20000)]
    pub points: usize,
    /// Measurements along the way.
    #[arg(long, default_value_t = 5)]
    pub checkpoints: usize,
    /// Calls timed per path at each checkpoint.
    #[arg(long, default_value_t = 300)]
    pub calls: usize,
    /// Seed of the cross20d data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print JSON lines.
    #[arg(long)]
    pub json: bool,
}

/// One checkpoint of `lwl bench growth`.
#[derive(Debug, Clone, Serialize)]
pub struct GrowthPoint {
    /// Samples learned.
    pub samples: usize,
    /// Mean fields per output.
    pub fields: f64,
    /// Mean neighbour-list length.
    pub mean_neighbours: f64,
    /// µs per lookup, exhaustive.
    pub lookup_us_exhaustive: f64,
    /// µs per lookup, neighbour-confined.
    pub lookup_us_neighbours: f64,
    /// µs per update, exhaustive.
    pub update_us_exhaustive: f64,
    /// µs per update, neighbour-confined.
    pub update_us_neighbours: f64,
}

fn growth(args: &GrowthArgs) -> Result<()> {
    let (x, y, n_in, n_out, mut model) = match args.dataset.as_str() {
        "arm7" => {
            let s = load_arm7(&args.data)?;
            let m = arm7_model(&s, ARM7_INIT_D, ARM7_INIT_ALPHA, 0.2)?;
            (s.x, s.y, 21, 7, m)
        }
        "cross20d" => {
            let mut b = lwl::datasets::CrossBenchmark::new(lwl::datasets::CrossDim::D20, args.seed);
            let d = b.training(args.points.max(1));
            let p = LwprParams::new(20, 1).init_d(50.0).init_alpha(250.0).w_gen(0.2);
            let m = p.steps(Steps::Guarded).build()?;
            (d.x, d.y, 20, 1, m)
        }
        other => bail!("unknown dataset {other:?} (arm7 or cross20d)"),
    };
    let len = y.len() / n_out;
    let xi = |i: usize| &x[(i % len) * n_in..(i % len + 1) * n_in];
    let yi = |i: usize| &y[(i % len) * n_out..(i % len + 1) * n_out];
    model.enable_neighbours();
    let mut cur = Cursor::new(n_out);
    let mut yp = vec![0.0; n_out];
    let per = (args.points / args.checkpoints.max(1)).max(1);
    let mut i = 0;
    if !args.json {
        println!(
            "{:>8} {:>8} {:>10} {:>14} {:>14} {:>8} {:>14} {:>14} {:>8}",
            "samples",
            "fields",
            "neighbours",
            "lookup exh µs",
            "lookup nb µs",
            "speedup",
            "update exh µs",
            "update nb µs",
            "speedup"
        );
    }
    for _ in 0..args.checkpoints.max(1) {
        for _ in 0..per {
            model.update_with(xi(i), yi(i), &mut cur, &mut yp)?;
            i += 1;
        }
        // Lookups along the next stretch of the stream, both ways.
        let time_lookups = |confined: bool| -> Result<f64> {
            let mut c = Cursor::new(n_out);
            let mut out = vec![0.0; n_out];
            let t = Instant::now();
            for k in 0..args.calls {
                if confined {
                    model.predict_with(xi(i + k), &mut c, &mut out)?;
                } else {
                    model.predict(xi(i + k), &mut out)?;
                }
            }
            Ok(t.elapsed().as_secs_f64() * 1e6 / args.calls as f64)
        };
        let (le, ln) = (time_lookups(false)?, time_lookups(true)?);
        let time_updates = |confined: bool| -> Result<f64> {
            let mut m = model.clone();
            if !confined {
                m.disable_neighbours();
            }
            let mut c = cur.clone();
            let mut out = vec![0.0; n_out];
            let t = Instant::now();
            for k in 0..args.calls {
                if confined {
                    m.update_with(xi(i + k), yi(i + k), &mut c, &mut out)?;
                } else {
                    m.update(xi(i + k), yi(i + k), &mut out)?;
                }
            }
            Ok(t.elapsed().as_secs_f64() * 1e6 / args.calls as f64)
        };
        let (ue, un) = (time_updates(false)?, time_updates(true)?);
        let nf = model.n_fields();
        let p = GrowthPoint {
            samples: i,
            fields: nf.iter().sum::<usize>() as f64 / nf.len() as f64,
            mean_neighbours: model.mean_neighbours(),
            lookup_us_exhaustive: le,
            lookup_us_neighbours: ln,
            update_us_exhaustive: ue,
            update_us_neighbours: un,
        };
        if args.json {
            println!("{}", serde_json::to_string(&p)?);
        } else {
            println!(
                "{:>8} {:>8.1} {:>10.1} {:>14.2} {:>14.2} {:>7.2}x {:>14.2} {:>14.2} {:>7.2}x",
                p.samples,
                p.fields,
                p.mean_neighbours,
                le,
                ln,
                le / ln,
                ue,
                un,
                ue / un
            );
        }
    }
    Ok(())
}

/// `lwl bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    match &args.what {
        BenchWhat::Growth(g) => growth(g),
        BenchWhat::Realtime(a) => {
            let r = realtime(a)?;
            if a.json {
                println!("{}", serde_json::to_string(&r)?);
                return Ok(());
            }
            println!(
                "arm7, one LWPR model, 21 inputs, 7 outputs; {} core(s){}, neighbour lists {}, {}",
                r.cores,
                if r.pinned { " (pinned)" } else { " (not pinned)" },
                if r.neighbours { "on" } else { "off" },
                if r.rt_priority > 0 {
                    format!("SCHED_FIFO priority {}", r.rt_priority)
                } else {
                    "normal scheduler".to_string()
                }
            );
            println!(
                "  fields per output {:?}, mean neighbours {:.1}, lookups confined {:.1}%",
                r.fields,
                r.mean_neighbours,
                100.0 * r.lookup_confined
            );
            println!(
                "  updates {:.0} Hz, lookups {:.0} Hz, clone {:.2} ms, published {}",
                r.update_hz, r.lookup_hz, r.clone_ms, r.published
            );
            print_latency("update", &r.update);
            print_latency("lookup", &r.lookup);
            Ok(())
        }
    }
}
