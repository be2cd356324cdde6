//! End-to-end tests of the `lwl` binary on temporary files: fit → predict → update →
//! predict, conversions, inspection, plots, bad input files, exit codes, and the atomic-save
//! guarantee under a kill in the middle of a save.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lwl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lwl")).args(args).output().expect("lwl runs")
}

fn ok(args: &[&str]) -> Output {
    let out = lwl(args);
    assert!(out.status.success(), "lwl {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn fails(args: &[&str]) -> String {
    let out = lwl(args);
    assert!(!out.status.success(), "lwl {args:?} should have failed");
    assert_eq!(out.status.code(), Some(1), "exit code of lwl {args:?}");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The 2-D cross function on a jittered grid, plus an ignored text-free column.
fn write_cross(path: &Path, n: usize, offset: usize) {
    let mut t = String::from("id,a,b,extra,y\n");
    for i in offset..offset + n {
        let a = ((i as f64) * 0.618_033_988_75).fract() * 2.0 - 1.0;
        let b = ((i as f64) * 0.414_213_562_37).fract() * 2.0 - 1.0;
        let y = (-10.0 * a * a)
            .exp()
            .max((-50.0 * b * b).exp())
            .max(1.25 * (-5.0 * (a * a + b * b)).exp());
        writeln!(t, "{i},{a},{b},{},{y}", i % 7).unwrap();
    }
    std::fs::write(path, t).unwrap();
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_owned).collect();
    let rows = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    (header, rows)
}

fn dir() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

#[test]
fn fit_predict_update_predict() {
    let d = dir();
    let p = |n: &str| d.path().join(n);
    write_cross(&p("train.csv"), 1500, 0);
    write_cross(&p("more.csv"), 1500, 5000);
    // Queries carry the inputs in another order, with other columns around them.
    std::fs::write(p("query.csv"), "b,noise,a\n0.0,7,0.0\n0.5,1,-0.5\n-0.2,2,0.9\n").unwrap();
    ok(&[
        "fit",
        "--data",
        s(&p("train.csv")),
        "--targets",
        "y",
        "--inputs",
        "a,b",
        "--epochs",
        "3",
        "--set",
        "init_d=50",
        "--set",
        "w_gen=0.2",
        "--seed",
        "4",
        "--out",
        s(&p("m.lwl")),
    ]);
    ok(&[
        "predict",
        "--model",
        s(&p("m.lwl")),
        "--data",
        s(&p("query.csv")),
        "--confidence",
        "--jacobian",
        "--out",
        s(&p("p1.csv")),
    ]);
    let (header, rows) = read_csv(&p("p1.csv"));
    assert_eq!(header, ["y", "y_conf", "dy_da", "dy_db"]);
    assert_eq!(rows.len(), 3);
    // At the origin the cross is 1.25; the learned value is close after 4500 updates.
    assert!((rows[0][0] - 1.25).abs() < 0.25, "prediction at the origin {}", rows[0][0]);
    assert!(rows.iter().all(|r| r[1] > 0.0), "confidences are positive");

    // The same model as JSON predicts exactly the same numbers.
    ok(&["convert", s(&p("m.lwl")), s(&p("m.json"))]);
    ok(&[
        "predict",
        "--model",
        s(&p("m.json")),
        "--data",
        s(&p("query.csv")),
        "--confidence",
        "--jacobian",
        "--out",
        s(&p("p1j.csv")),
    ]);
    assert_eq!(std::fs::read(p("p1.csv")).unwrap(), std::fs::read(p("p1j.csv")).unwrap());

    let before = std::fs::read(p("m.lwl")).unwrap();
    ok(&["update", "--model", s(&p("m.lwl")), "--data", s(&p("more.csv"))]);
    assert_ne!(std::fs::read(p("m.lwl")).unwrap(), before, "update wrote the model back");
    ok(&[
        "predict",
        "--model",
        s(&p("m.lwl")),
        "--data",
        s(&p("query.csv")),
        "--out",
        s(&p("p2.csv")),
    ]);
    let (header2, rows2) = read_csv(&p("p2.csv"));
    assert_eq!(header2, ["y"]);
    assert_ne!(rows2[0][0], rows[0][0], "the update changed the model");

    let out = ok(&["inspect", s(&p("m.lwl")), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["samples_learned"], 4500 + 1500);
    assert_eq!(v["inputs"], serde_json::json!(["a", "b"]));
    assert!(v["per_output"][0]["fields"].as_u64().unwrap() > 5);
    let text = String::from_utf8(ok(&["inspect", s(&p("m.json"))]).stdout).unwrap();
    assert!(text.contains("samples learned: 4500"), "{text}");

    ok(&["plot", "fields", s(&p("m.lwl")), "--out", s(&p("fields.png"))]);
    ok(&["plot", "fields", s(&p("m.lwl")), "--out", s(&p("fields.svg"))]);
    assert!(std::fs::read(p("fields.png")).unwrap().starts_with(b"\x89PNG"));
    assert!(std::fs::read_to_string(p("fields.svg")).unwrap().contains("<svg"));
}

#[test]
fn eval_json_feeds_the_curve_plot() {
    let d = dir();
    let out = ok(&["eval", "--dataset", "cross2d", "--points", "300", "--epochs", "4", "--json"]);
    let report = d.path().join("r.json");
    std::fs::write(&report, &out.stdout).unwrap();
    let png = d.path().join("c.png");
    ok(&["plot", "curve", s(&report), "--out", s(&png)]);
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    // From standard input, into SVG.
    let svg = d.path().join("c.svg");
    let mut child = Command::new(env!("CARGO_BIN_EXE_lwl"))
        .args(["plot", "curve", "--out", s(&svg)])
        .stdin(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child.stdin.take().unwrap().write_all(&out.stdout).unwrap();
    assert!(child.wait().unwrap().success());
    assert!(std::fs::read_to_string(&svg).unwrap().contains("nMSE"));
}

#[test]
fn bad_input_files_name_file_line_and_column_and_write_nothing() {
    let d = dir();
    let p = |n: &str| d.path().join(n);
    write_cross(&p("train.csv"), 300, 0);
    ok(&[
        "fit",
        "--data",
        s(&p("train.csv")),
        "--targets",
        "y",
        "--inputs",
        "a,b",
        "--out",
        s(&p("m.lwl")),
    ]);
    let cases = [
        ("nonnumeric.csv", "a,b\n0.1,0.2\n0.3,abc\n", "line 3, column b"),
        ("nan.csv", "a,b\n0.1,NaN\n", "line 2, column b"),
        ("ragged.csv", "a,b\n0.1,0.2\n0.3\n", "line 3"),
        ("missing.csv", "a,c\n0.1,0.2\n", "column b"),
    ];
    for (name, text, expect) in cases {
        std::fs::write(p(name), text).unwrap();
        let err = fails(&[
            "predict",
            "--model",
            s(&p("m.lwl")),
            "--data",
            s(&p(name)),
            "--out",
            s(&p("out.csv")),
        ]);
        assert!(err.contains(name) && err.contains(expect), "{name}: {err}");
        assert!(!p("out.csv").exists(), "{name}: output written despite the error");
        // Fitting on a bad file writes no model either.
        let err = fails(&[
            "fit",
            "--data",
            s(&p(name)),
            "--targets",
            "b",
            "--inputs",
            "a",
            "--out",
            s(&p("bad.lwl")),
        ]);
        assert!(err.contains(name), "{err}");
        assert!(!p("bad.lwl").exists());
    }
    // A missing target column, an unknown parameter, a bad extension, a missing file.
    let err =
        fails(&["fit", "--data", s(&p("train.csv")), "--targets", "zz", "--out", s(&p("x.lwl"))]);
    assert!(err.contains("zz"), "{err}");
    let err = fails(&[
        "fit",
        "--data",
        s(&p("train.csv")),
        "--targets",
        "y",
        "--set",
        "bogus=1",
        "--out",
        s(&p("x.lwl")),
    ]);
    assert!(err.contains("bogus"), "{err}");
    let err =
        fails(&["fit", "--data", s(&p("train.csv")), "--targets", "y", "--out", s(&p("x.txt"))]);
    assert!(err.contains(".lwl"), "{err}");
    assert!(fails(&["inspect", s(&p("nope.lwl"))]).contains("nope.lwl"));
    // A corrupt model file.
    let mut bytes = std::fs::read(p("m.lwl")).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x10;
    std::fs::write(p("corrupt.lwl"), &bytes).unwrap();
    assert!(fails(&["inspect", s(&p("corrupt.lwl"))]).contains("checksum"));
    // An update on bad data leaves the model file untouched.
    let before = std::fs::read(p("m.lwl")).unwrap();
    fails(&["update", "--model", s(&p("m.lwl")), "--data", s(&p("nan.csv"))]);
    assert_eq!(std::fs::read(p("m.lwl")).unwrap(), before);
    // Usage errors are clap's (exit code 2).
    assert_eq!(lwl(&["fit"]).status.code(), Some(2));
}

/// A C library binary file for 2 inputs, 1 output, one trustworthy field, written from the
/// documented layout.
fn c_library_file(path: &Path) {
    let mut b = Vec::new();
    let int = |b: &mut Vec<u8>, v: i32| b.extend_from_slice(&v.to_ne_bytes());
    let dbl = |b: &mut Vec<u8>, v: f64| b.extend_from_slice(&v.to_ne_bytes());
    let dbls =
        |b: &mut Vec<u8>, v: &[f64]| v.iter().for_each(|x| b.extend_from_slice(&x.to_ne_bytes()));
    b.extend_from_slice(b"LWPR");
    for v in [-1, 2, 1, 0, 0, 100] {
        int(&mut b, v);
    }
    dbls(&mut b, &[0.0, 0.0, 1.0, 1.0]); // mean_x, var_x
    for v in [1, 1, 0] {
        int(&mut b, v);
    }
    dbls(&mut b, &[250.0, 1e-6]);
    dbls(&mut b, &[50.0, 0.0, 0.0, 50.0]); // init_alpha
    dbls(&mut b, &[1.0, 1.0, 1.0]); // norm_in, norm_out
    dbls(&mut b, &[25.0, 0.0, 0.0, 25.0, 5.0, 0.0, 0.0, 5.0]); // init_D, init_M
    dbls(&mut b, &[0.1, 1.0, 0.999, 0.99999, 0.9999, 1e-10, 0.5]);
    b.extend_from_slice(b"SUBM");
    for v in [0, 1, 0] {
        int(&mut b, v);
    }
    b.extend_from_slice(b"[RF]");
    int(&mut b, 1);
    dbls(&mut b, &[4.0, 0.0, 0.0, 4.0, 2.0, 0.0, 0.0, 2.0, 50.0, 0.0, 0.0, 50.0]); // D, M, alpha
    dbl(&mut b, 0.5); // beta0
    dbls(&mut b, &[2.0]); // beta
    dbls(&mut b, &[0.1, -0.1]); // c
    dbls(&mut b, &[3.0, 4.0, 1.0, 0.5]); // SXresYres, SSs2, SSYres
    dbls(&mut b, &[0.2, 0.1, 0.6, 0.8, 0.3, 0.4]); // SSXres, U, P
    dbls(&mut b, &[0.0, 0.0]); // H, r
    dbls(&mut b, &[0.0; 8]); // h, b
    dbls(&mut b, &[30.0, 0.1, 0.05, 0.0]); // sum_w, sum_e_cv2, sum_e2, SSp
    dbls(&mut b, &[50.0]); // n_data
    int(&mut b, 1);
    dbls(&mut b, &[0.999, 0.0, 0.0, 0.1, 0.1, 0.0, 0.0]); // lambda, mean_x, var_x, w, s
    b.extend_from_slice(b"RPWL");
    std::fs::write(path, b).unwrap();
}

#[test]
fn imported_c_models_predict_and_use_default_names() {
    let d = dir();
    let p = |n: &str| d.path().join(n);
    c_library_file(&p("c.bin"));
    ok(&["convert", s(&p("c.bin")), s(&p("c.lwl"))]);
    std::fs::write(p("q.csv"), "x2,x1\n-0.1,0.1\n0.2,0.3\n").unwrap();
    ok(&["predict", "--model", s(&p("c.lwl")), "--data", s(&p("q.csv")), "--out", s(&p("p.csv"))]);
    let (header, rows) = read_csv(&p("p.csv"));
    assert_eq!(header, ["y1"]);
    // One field: y = β0 + β·(u·(x − mean_x)) with u = (0.6, 0.8).
    for (row, x) in rows.iter().zip([[0.1, -0.1], [0.3, 0.2]]) {
        let want = 0.5 + 2.0 * (0.6 * x[0] + 0.8 * x[1]);
        assert!((row[0] - want).abs() < 1e-12, "{} vs {want}", row[0]);
    }
    // The imported model goes on learning.
    std::fs::write(p("more.csv"), "x1,x2,y1\n0.1,0.1,1.0\n0.0,0.2,0.7\n").unwrap();
    ok(&["update", "--model", s(&p("c.lwl")), "--data", s(&p("more.csv"))]);
    let out = ok(&["inspect", s(&p("c.lwl")), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["samples_learned"], 102);
}

fn temp_files(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().contains(".tmp-"))
        .collect()
}

#[test]
fn a_kill_during_a_save_leaves_the_previous_model_intact() {
    let d = dir();
    let p = |n: &str| d.path().join(n);
    write_cross(&p("train.csv"), 400, 0);
    write_cross(&p("more.csv"), 2000, 9000);
    ok(&[
        "fit",
        "--data",
        s(&p("train.csv")),
        "--targets",
        "y",
        "--inputs",
        "a,b",
        "--out",
        s(&p("m.json")),
    ]);
    let before = std::fs::read(p("m.json")).unwrap();
    // A JSON model of this size takes dozens of 1 KiB pieces at 20 ms each.
    let mut child = Command::new(env!("CARGO_BIN_EXE_lwl"))
        .args(["update", "--model", s(&p("m.json")), "--data", s(&p("more.csv"))])
        .env("LWL_TEST_SLOW_SAVE_MS", "20")
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    loop {
        let partial = temp_files(d.path())
            .iter()
            .any(|t| std::fs::metadata(t).map(|m| m.len() >= 2048).unwrap_or(false));
        if partial {
            break;
        }
        assert!(start.elapsed().as_secs() < 60, "the save never started");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the update finished before it could be killed"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(std::fs::read(p("m.json")).unwrap(), before, "the model file changed");
    ok(&["inspect", s(&p("m.json"))]);
    // The half-written temporary is there (a kill gives no chance to clean up) and is not
    // a loadable model.
    let tmp = temp_files(d.path());
    assert_eq!(tmp.len(), 1);
    assert!(lwl(&["inspect", s(&tmp[0])]).status.code() == Some(1));
    // Without the kill, the same update completes and replaces the file.
    ok(&["update", "--model", s(&p("m.json")), "--data", s(&p("more.csv"))]);
    assert_ne!(std::fs::read(p("m.json")).unwrap(), before);
}

#[test]
fn ctrl_c_during_fit_writes_nothing() {
    let d = dir();
    let p = |n: &str| d.path().join(n);
    write_cross(&p("train.csv"), 2000, 0);
    let child = Command::new(env!("CARGO_BIN_EXE_lwl"))
        .args([
            "fit",
            "--data",
            s(&p("train.csv")),
            "--targets",
            "y",
            "--inputs",
            "a,b",
            "--epochs",
            "100000",
            "--out",
            s(&p("m.lwl")),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(400));
    let sent = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(sent.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("interrupted: nothing was written"));
    assert!(!p("m.lwl").exists());
    assert!(temp_files(d.path()).is_empty());
}

#[test]
fn rfwr_lwr_and_lwpls_fit_predict_update_and_inspect() {
    let d = dir();
    let p = |n: &str| d.path().join(n);
    write_cross(&p("train.csv"), 1200, 0);
    write_cross(&p("more.csv"), 300, 5000);
    std::fs::write(p("query.csv"), "b,a\n0.0,0.0\n0.5,-0.5\n-0.2,0.9\n").unwrap();
    let (train, query) = (p("train.csv"), p("query.csv"));
    for (algo, sets, conf) in [
        ("rfwr", vec!["--set", "init_d=25", "--epochs", "2"], true),
        ("lwr", vec!["--set", "loo_points=300"], false),
        ("lwpls", vec!["--set", "loo_points=300"], false),
    ] {
        let model = p(&format!("{algo}.lwl"));
        let mut args = vec![
            "fit",
            "--algo",
            algo,
            "--data",
            s(&train),
            "--targets",
            "y",
            "--inputs",
            "a,b",
            "--out",
            s(&model),
        ];
        args.extend(&sets);
        ok(&args);
        let out_csv = p(&format!("{algo}.csv"));
        let mut pred = vec![
            "predict",
            "--model",
            s(&model),
            "--data",
            s(&query),
            "--jacobian",
            "--out",
            s(&out_csv),
        ];
        if conf {
            pred.push("--confidence");
        }
        ok(&pred);
        let (header, rows) = read_csv(&out_csv);
        let want: &[&str] =
            if conf { &["y", "y_conf", "dy_da", "dy_db"] } else { &["y", "dy_da", "dy_db"] };
        assert_eq!(header, want, "{algo}");
        assert!((rows[0][0] - 1.25).abs() < 0.3, "{algo}: prediction at the origin {}", rows[0][0]);
        if conf {
            assert!(rows.iter().all(|r| r[1] > 0.0), "{algo}: confidences are positive");
        } else {
            let e = fails(&[
                "predict",
                "--model",
                s(&model),
                "--data",
                s(&p("query.csv")),
                "--confidence",
            ]);
            assert!(e.contains("no confidence"), "{algo}: {e}");
        }
        // The JSON encoding predicts the same numbers.
        let json = p(&format!("{algo}.json"));
        ok(&["convert", s(&model), s(&json)]);
        let out_json = p(&format!("{algo}_j.csv"));
        let mut pred_j = pred.clone();
        pred_j[2] = s(&json);
        pred_j[7] = s(&out_json);
        ok(&pred_j);
        assert_eq!(std::fs::read(&out_csv).unwrap(), std::fs::read(&out_json).unwrap(), "{algo}");

        let before = std::fs::read(&model).unwrap();
        ok(&["update", "--model", s(&model), "--data", s(&p("more.csv"))]);
        assert_ne!(std::fs::read(&model).unwrap(), before, "{algo}: update wrote the model back");

        let out = ok(&["inspect", s(&model), "--json"]);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["algorithm"], algo);
        assert_eq!(v["inputs"], serde_json::json!(["a", "b"]));
        if algo == "rfwr" {
            assert_eq!(v["samples_learned"], 2 * 1200 + 300);
            assert!(v["fields"].as_array().unwrap().len() > 3, "{v}");
        } else {
            assert_eq!(v["samples_learned"], 1500);
            assert_eq!(v["diagnostics"]["stored"], 1500.0);
            assert!(v["diagnostics"]["h"].as_f64().unwrap() > 0.0);
        }
        let text = String::from_utf8(ok(&["inspect", s(&model)]).stdout).unwrap();
        assert!(text.contains(&format!("{algo} model")), "{text}");
    }
}

/// `nmse` and `n_rfs` of an `lwl eval --json` run.
fn eval_figures(args: &[&str]) -> (serde_json::Value, serde_json::Value) {
    let out = ok(&[&["eval", "--json"], args].concat());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    (v["nmse"].clone(), v["n_rfs"].clone())
}

#[test]
fn dataset_files_are_the_data_eval_learns_from() {
    let d = dir();
    let p = |n: &str| d.path().join(n);
    // cross10d with irrelevant inputs: the rotation, the noise inputs and their order of
    // drawing (test set first) all have to match for the figures to agree to the bit.
    for (name, algo, epochs, extra) in
        [("cross2d", "rfwr", "3", "0"), ("cross10d", "lwpr", "2", "2")]
    {
        let (tr, te) = (p(&format!("{name}_train.csv")), p(&format!("{name}_test.csv")));
        let common = ["--points", "120", "--seed", "7"];
        ok(&[
            &["dataset", "--dataset", name, "--irrelevant", extra],
            &common[..],
            &["--train-out", s(&tr), "--test-out", s(&te)],
        ]
        .concat());
        let (head, rows) = read_csv(&tr);
        let n_in = if name == "cross2d" { 2 } else { 10 } + extra.parse::<usize>().unwrap();
        assert_eq!(head.len(), n_in + 1);
        assert_eq!((head[0].as_str(), head[n_in].as_str()), ("x1", "y"));
        assert_eq!(rows.len(), 120);
        assert_eq!(read_csv(&te).1.len(), 1681);
        let built_in = eval_figures(
            &[
                &["--algo", algo, "--dataset", name, "--epochs", epochs, "--irrelevant", extra],
                &common[..],
            ]
            .concat(),
        );
        let from_files = eval_figures(&[
            "--algo",
            algo,
            "--train",
            s(&tr),
            "--test",
            s(&te),
            "--targets",
            "y",
            "--epochs",
            epochs,
            "--seed",
            "7",
        ]);
        assert_eq!(built_in, from_files, "{name}");
        assert!(built_in.0[0].as_f64().unwrap() < 1.0, "{name} learned nothing");
    }
    let err = fails(&[
        "dataset",
        "--dataset",
        "cross3d",
        "--train-out",
        s(&p("a.csv")),
        "--test-out",
        s(&p("b.csv")),
    ]);
    assert!(err.contains("unknown dataset `cross3d`"), "{err}");
    assert!(!p("a.csv").exists() && !p("b.csv").exists());
}
