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
