//! The paper's model checked against this implementation: eq. 3 and 4
//! (the director's [`allowed_motion`] and [`reuse_frames`]) against the
//! printed Tables 1 and 2, and the terms of eq. 5's delivered pixel rate
//! measured on this machine.

use serde::Serialize;
use trompe_director::{allowed_motion, reuse_frames};

/// Table 1 of the paper: allowed camera motion f in metres, for 1024x768
/// at a 90 degree horizontal field of view (k = 512) and 1 px; rows
/// z = 1, 5, 25, 100 m, columns d = 0.05, 0.25, 1, 5 m; "-" where z <= d.
const TABLE_1: [[&str; 4]; 4] =
    [["0.04", "0.01", "-", "-"], ["0.97", "0.19", "0.04", "-"], ["24.37", "4.83", "1.17", "0.2"], ["390.4", "77.93", "19.34", "3.71"]];
/// Table 2: frames of reuse R at V = 20 km/h, H = 60 Hz.
const TABLE_2: [[i64; 4]; 4] = [[1, 1, 1, 1], [10, 2, 1, 1], [263, 52, 12, 2], [4216, 841, 208, 40]];
const ZS: [f64; 4] = [1.0, 5.0, 25.0, 100.0];
const DS: [f64; 4] = [0.05, 0.25, 1.0, 5.0];

#[derive(Clone, Debug, Serialize)]
pub struct TablesCheck {
    pub matches: bool,
    /// Cells that differ: "Table N, z = .., d = ..: printed X, computed Y".
    pub mismatches: Vec<String>,
}

/// Eq. 3 and 4 printed as the paper prints them, cell by cell.
pub fn tables_1_2() -> TablesCheck {
    let (k, ds, v, h) = (512.0, 1.0, 20.0 / 3.6, 60.0);
    let mut mismatches = Vec::new();
    for (i, z) in ZS.iter().enumerate() {
        for (j, d) in DS.iter().enumerate() {
            let f = allowed_motion(*z, *d, ds, k);
            let printed = if z <= d {
                "-".to_string()
            } else {
                // Two decimals, trailing zeros dropped; one decimal from 100 m.
                let t = if f >= 100.0 { format!("{f:.1}") } else { format!("{f:.2}") };
                t.trim_end_matches('0').trim_end_matches('.').to_string()
            };
            if printed != TABLE_1[i][j] {
                mismatches.push(format!("Table 1, z = {z}, d = {d}: printed {}, computed {printed}", TABLE_1[i][j]));
            }
            // Whole frames, at least one.
            let r = if z <= d { 1 } else { reuse_frames(f, h, v).floor().max(1.0) as i64 };
            if r != TABLE_2[i][j] {
                mismatches.push(format!("Table 2, z = {z}, d = {d}: printed {}, computed {r}", TABLE_2[i][j]));
            }
        }
    }
    TablesCheck { matches: mismatches.is_empty(), mismatches }
}

/// Eq. 5: delivered pixels per second
/// `B = min(B_R P R, B_N C_N R, B_U C_U R, B_C) / D`, each term measured.
#[derive(Clone, Debug, Serialize)]
pub struct Pipeline {
    /// Render rate of one worker, texels/s.
    pub b_r: f64,
    pub workers: usize,
    /// Frames each impostor is shown (achieved reuse).
    pub r: f64,
    /// Network: link bytes/s over wire bytes per texel, texels/s.
    pub b_n_c_n: f64,
    /// Upload to the compositor's GPU (with mip chains), texels/s.
    pub b_u_c_u: f64,
    /// Compositing: screen pixels of quads drawn per second.
    pub b_c: f64,
    /// Depth complexity: quad area on screen over the viewport.
    pub d: f64,
    pub terms: Vec<(String, f64)>,
    /// Delivered pixels/s.
    pub b: f64,
    pub bottleneck: String,
}

impl Pipeline {
    pub fn new(b_r: f64, workers: usize, r: f64, b_n_c_n: f64, b_u_c_u: f64, b_c: f64, d: f64) -> Self {
        let terms = vec![
            ("B_R P R".to_string(), b_r * workers as f64 * r),
            ("B_N C_N R".into(), b_n_c_n * r),
            ("B_U C_U R".into(), b_u_c_u * r),
            ("B_C".into(), b_c),
        ];
        let (name, min) = terms.iter().fold(("".to_string(), f64::INFINITY), |a, t| if t.1 < a.1 { (t.0.clone(), t.1) } else { a });
        Pipeline { b_r, workers, r, b_n_c_n, b_u_c_u, b_c, d, terms, b: min / d.max(1e-9), bottleneck: name }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_director_reproduces_tables_1_and_2() {
        let t = tables_1_2();
        assert!(t.matches, "{:?}", t.mismatches);
    }

    #[test]
    fn the_smallest_term_is_the_bottleneck() {
        let p = Pipeline::new(1e6, 2, 100.0, 5e7, 1e9, 3e7, 2.0);
        assert_eq!(p.bottleneck, "B_C");
        assert!((p.b - 1.5e7).abs() < 1.0);
        let p = Pipeline::new(1e6, 2, 10.0, 5e7, 1e9, 3e7, 2.0);
        assert_eq!(p.bottleneck, "B_R P R");
    }
}
