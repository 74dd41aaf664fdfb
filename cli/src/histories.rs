//! Time histories as CSV (DESIGN.md "Command line").

use anyhow::{Context, Result};
use railcosim_run::History;
use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

fn csv_file(dir: &Path, name: &str) -> Result<std::io::BufWriter<std::fs::File>> {
    let p = dir.join(name);
    Ok(std::io::BufWriter::new(
        std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?,
    ))
}

/// bridge.csv, cars.csv, contacts.csv (DESIGN.md) and irregularity.csv.
pub fn write(dir: &Path, h: &History) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut f = csv_file(dir, "bridge.csv")?;
    writeln!(f, "t_s,midspan_deflection_m,midspan_acc_ms2")?;
    for i in 0..h.t_s.len() {
        writeln!(
            f,
            "{:e},{:e},{:e}",
            h.t_s[i], h.midspan_deflection_m[i], h.midspan_acc_ms2[i]
        )?;
    }
    let mut f = csv_file(dir, "cars.csv")?;
    let cars = h.cars.first().map(|c| c.len()).unwrap_or(0);
    let mut head = "t_s".to_string();
    for c in 1..=cars {
        let _ = write!(
            head,
            ",car{c}_centre_acc_ms2,car{c}_front_acc_ms2,car{c}_rear_acc_ms2"
        );
    }
    writeln!(f, "{head}")?;
    for i in 0..h.t_s.len() {
        let mut line = format!("{:e}", h.t_s[i]);
        for &(a, b, c) in &h.cars[i] {
            let _ = write!(line, ",{a:e},{b:e},{c:e}");
        }
        writeln!(f, "{line}")?;
    }
    let mut f = csv_file(dir, "contacts.csv")?;
    let wheels = h.contact_forces_n.first().map(|c| c.len()).unwrap_or(0);
    let mut head = "t_s".to_string();
    for j in 1..=wheels {
        let _ = write!(head, ",wheel{j}_force_n");
    }
    writeln!(f, "{head}")?;
    for i in 0..h.t_s.len() {
        let mut line = format!("{:e}", h.t_s[i]);
        for v in &h.contact_forces_n[i] {
            let _ = write!(line, ",{v:e}");
        }
        writeln!(f, "{line}")?;
    }
    let mut f = csv_file(dir, "irregularity.csv")?;
    writeln!(
        f,
        "t_s,front_wheel_x_m,front_wheel_irregularity_m,coupling_iterations,coupling_residual"
    )?;
    for i in 0..h.t_s.len() {
        writeln!(
            f,
            "{:e},{:e},{:e},{},{:e}",
            h.t_s[i], h.front_x_m[i], h.front_irregularity_m[i], h.iterations[i], h.residuals[i]
        )?;
    }
    Ok(())
}
