//! The demos write their plots on a machine without system fonts (the embedded font is used).

use std::process::Command;

#[test]
fn figure8_demo_writes_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_lwl"))
        .args(["demo", "figure8", "--seconds", "2", "--json", "--out-dir"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for name in ["figure8.png", "figure8.svg"] {
        let len = std::fs::metadata(dir.path().join(name)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "{name}: {len} bytes");
    }
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(json["rms_error_no_ff"].as_f64().unwrap() > 0.0);
}

#[test]
fn fields_plot_draws_rfwr_and_lwpr_models() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("cross.csv");
    let mut text = String::from("x1,x2,y\n");
    for i in 0..400 {
        let (a, b) = (((i * 37) % 101) as f64 / 50.0 - 1.0, ((i * 71) % 103) as f64 / 51.0 - 1.0);
        text.push_str(&format!("{a},{b},{}\n", lwl::datasets::cross(a, b)));
    }
    std::fs::write(&csv, text).unwrap();
    let lwl = env!("CARGO_BIN_EXE_lwl");
    for algo in ["rfwr", "lwpr"] {
        let model = dir.path().join(format!("{algo}.lwl"));
        let png = dir.path().join(format!("{algo}.png"));
        let fit = Command::new(lwl)
            .args([
                "fit",
                "--algo",
                algo,
                "--targets",
                "y",
                "--epochs",
                "3",
                "--set",
                "init_d=25",
                "--data",
            ])
            .arg(&csv)
            .arg("--out")
            .arg(&model)
            .output()
            .unwrap();
        assert!(fit.status.success(), "{algo}: {}", String::from_utf8_lossy(&fit.stderr));
        let plot = Command::new(lwl)
            .args(["plot", "fields"])
            .arg(&model)
            .arg("--out")
            .arg(&png)
            .output()
            .unwrap();
        assert!(plot.status.success(), "{algo}: {}", String::from_utf8_lossy(&plot.stderr));
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    }
}
