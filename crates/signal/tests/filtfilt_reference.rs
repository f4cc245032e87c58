//! Butterworth design and zero-lag filtering against scipy (`signal.butter`, `filtfilt`,
//! `sosfiltfilt`), on the fixed vectors of `tests/reference/filtfilt_reference.txt` produced
//! once by `tests/reference/make_filtfilt_reference.py`.

use signal::{filtfilt, filtfilt_sos, Band, Butterworth, Padding};
use std::collections::HashMap;

/// Filter outputs: same algorithm, same operation order up to the zi solve, so agreement is
/// at rounding level; 1e-10 of the output scale is the acceptance the issue asks for.
const OUTPUT_REL_TOL: f64 = 1e-10;
/// Coefficients: a few dozen operations from the same formulas; 1e-11 of the largest one.
const COEF_REL_TOL: f64 = 1e-11;

struct Case {
    name: String,
    band: Band,
    order: usize,
    cutoff_hz: f64,
    fs: f64,
    padlen: usize,
    compare_ba: bool,
    rows: HashMap<String, Vec<f64>>,
}

fn parse_row(line: &str) -> (String, Vec<f64>) {
    let mut it = line.split_whitespace();
    let name = it.next().expect("row name").to_string();
    let v = it
        .map(|s| {
            s.parse::<f64>()
                .unwrap_or_else(|e| panic!("{name}: {s}: {e}"))
        })
        .collect();
    (name, v)
}

fn load() -> (Vec<f64>, Vec<Case>) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/filtfilt_reference.txt"
    );
    let text = std::fs::read_to_string(path).expect("reference file is committed");
    let mut x = Vec::new();
    let mut cases: Vec<Case> = Vec::new();
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        if let Some(rest) = line.strip_prefix("case ") {
            let f: Vec<&str> = rest.split_whitespace().collect();
            cases.push(Case {
                name: f[0].to_string(),
                band: if f[1] == "highpass" {
                    Band::Highpass
                } else {
                    Band::Lowpass
                },
                order: f[2].parse().unwrap(),
                cutoff_hz: f[3].parse().unwrap(),
                fs: f[4].parse().unwrap(),
                padlen: f[5].parse().unwrap(),
                compare_ba: f[6] == "1",
                rows: HashMap::new(),
            });
        } else {
            let (name, v) = parse_row(line);
            match cases.last_mut() {
                None if name == "x" => x = v,
                Some(c) => {
                    c.rows.insert(name, v);
                }
                None => panic!("row {name} before any case"),
            }
        }
    }
    assert!(!x.is_empty() && cases.len() >= 6);
    (x, cases)
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Asserts and prints (visible with `--nocapture`) the worst error relative to the scale.
fn assert_close(what: &str, got: &[f64], want: &[f64], rel: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = max_abs(want);
    let worst = got
        .iter()
        .zip(want)
        .map(|(g, w)| (g - w).abs())
        .fold(0.0, f64::max);
    println!("{what:32} max |Δ| / scale = {:.2e}", worst / scale);
    assert!(
        worst <= rel * scale,
        "{what}: max |Δ| = {worst:e} > {rel:e} × {scale}"
    );
}

#[test]
fn butter_and_filtfilt_match_scipy() {
    let (x, cases) = load();
    for c in &cases {
        let f = Butterworth {
            band: c.band,
            ..Butterworth::lowpass(c.order, c.cutoff_hz, c.fs)
        };
        let (b, a) = f.ba().unwrap();
        assert_close(&format!("{} b", c.name), &b, &c.rows["b"], COEF_REL_TOL);
        assert_close(&format!("{} a", c.name), &a, &c.rows["a"], COEF_REL_TOL);
        let sos = f.sos().unwrap();
        let flat: Vec<f64> = sos.iter().flatten().copied().collect();
        assert_close(
            &format!("{} sos", c.name),
            &flat,
            &c.rows["sos"],
            COEF_REL_TOL,
        );

        let y = filtfilt_sos(&sos, &x, Padding::Odd(c.padlen)).unwrap();
        assert_close(
            &format!("{} y_sos", c.name),
            &y,
            &c.rows["y_sos"],
            OUTPUT_REL_TOL,
        );
        if c.compare_ba {
            let y = filtfilt(&b, &a, &x, Padding::Odd(c.padlen)).unwrap();
            assert_close(
                &format!("{} y_ba", c.name),
                &y,
                &c.rows["y_ba"],
                OUTPUT_REL_TOL,
            );
        }
        // MATLAB's default padding is 3 × order: the scipy cases without an explicit padlen.
        if c.padlen == 3 * c.order {
            let y = filtfilt_sos(&sos, &x, Padding::Matlab).unwrap();
            assert_close(
                &format!("{} matlab", c.name),
                &y,
                &c.rows["y_sos"],
                OUTPUT_REL_TOL,
            );
        }
    }
}
