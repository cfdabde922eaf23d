//! `trompe import`: a scene file from a GeoTIFF elevation model, an
//! OpenStreetMap extract and an orthophoto, re-projected into UTM, with
//! progress bars on the long steps.

use anyhow::Result;
use clap::Args;
use std::path::{Path, PathBuf};
use trompe_import::{self as importer, Inputs};

#[derive(Args)]
pub struct ImportArgs {
    /// Elevation GeoTIFF in any coordinate system PROJ knows (an EPSG code, or a user-defined
    /// projection in its GeoKeys); int16, uint16, int32, float32 or float64.
    /// Nodata (declared, or NaN) is filled from the neighbours.
    #[arg(long)]
    elevation: PathBuf,
    /// OpenStreetMap extract (.osm.pbf or .osm XML).
    #[arg(long)]
    osm: Option<PathBuf>,
    /// RGB orthophoto GeoTIFF, draped over the ground as its albedo.
    #[arg(long)]
    orthophoto: Option<PathBuf>,
    /// The orthophoto's red, green and blue bands, numbered from 1 (such as 3,2,1), for imagery
    /// with more than RGB or RGBA (multispectral).
    #[arg(long, value_name = "R,G,B", value_parser = parse_bands)]
    bands: Option<[usize; 3]>,
    /// Scene name (default: the OSM file's name, else the elevation's).
    #[arg(long)]
    name: Option<String>,
    /// Refuse an extract with features whose nodes or member ways it does
    /// not hold (the edges of every bounding-box extract) or with tags that
    /// are not numbers, instead of skipping them with one summary line.
    #[arg(long)]
    strict: bool,
    /// Fill elevation samples that are no plausible height (infinite, or
    /// outside -12000 to 9000 m: corrupt data or an undeclared nodata)
    /// from their neighbours instead of refusing the file.
    #[arg(long)]
    fill_bad_heights: bool,
    /// List each feature skipped, not only the counts.
    #[arg(long, short)]
    verbose: bool,
    /// The scene file to write; in an existing folder, NAME.trompe there.
    #[arg(long)]
    out: PathBuf,
}

/// Progress of the import's long steps on stderr.
struct Bars {
    bar: std::sync::Mutex<Option<indicatif::ProgressBar>>,
}

impl importer::Progress for Bars {
    fn begin(&self, step: &str, total: Option<u64>) {
        let bar = match total {
            Some(n) => indicatif::ProgressBar::new(n).with_style(
                indicatif::ProgressStyle::with_template("{msg:28} [{bar:40}] {pos}/{len} {elapsed}")
                    .expect("a valid template")
                    .progress_chars("=> "),
            ),
            None => indicatif::ProgressBar::new_spinner()
                .with_style(indicatif::ProgressStyle::with_template("{spinner} {msg:28} {pos} {elapsed}").expect("a valid template")),
        };
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        bar.set_message(step.to_owned());
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        *self.bar.lock().unwrap() = Some(bar);
    }
    fn advance(&self, units: u64) {
        if let Some(b) = &*self.bar.lock().unwrap() {
            b.inc(units);
        }
    }
    fn end(&self) {
        if let Some(b) = self.bar.lock().unwrap().take() {
            b.finish_and_clear();
            eprintln!("{} done in {:.2} s", b.message(), b.elapsed().as_secs_f64());
        }
    }
}

/// "3,2,1": three band numbers from 1.
fn parse_bands(s: &str) -> Result<[usize; 3], String> {
    let bands: Vec<usize> = s
        .split(',')
        .map(|b| b.trim().parse::<usize>().ok().filter(|&n| n >= 1))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("{s:?} is not three band numbers from 1, such as 3,2,1"))?;
    bands.try_into().map_err(|b: Vec<usize>| format!("{s:?} names {} bands; give three (red, green, blue), such as 3,2,1", b.len()))
}

/// Where the scene file goes: `out`, or in `out` when it is a folder.
fn out_path(out: &Path, inputs: &Inputs) -> Result<PathBuf> {
    if out.is_dir() {
        return Ok(out.join(format!("{}.trompe", inputs.scene_name())));
    }
    if out.as_os_str().to_string_lossy().ends_with('/') {
        anyhow::bail!("--out {}: no such folder", out.display());
    }
    if let Some(folder) = out.parent().filter(|p| !p.as_os_str().is_empty() && !p.is_dir()) {
        anyhow::bail!("--out {}: no folder {} to write it in", out.display(), folder.display());
    }
    Ok(out.to_owned())
}

pub fn import(a: ImportArgs) -> Result<()> {
    let inputs = Inputs {
        elevation: a.elevation,
        osm: a.osm,
        orthophoto: a.orthophoto,
        name: a.name,
        strict: a.strict,
        fill_bad_heights: a.fill_bad_heights,
        bands: a.bands,
    };
    if inputs.bands.is_some() && inputs.orthophoto.is_none() {
        anyhow::bail!("--bands chooses the orthophoto's bands, but there is no --orthophoto");
    }
    let out = out_path(&a.out, &inputs)?;
    let bars = Bars { bar: std::sync::Mutex::new(None) };
    let im = importer::import_to_file(&inputs, &out, &bars)?;
    if let Some(summary) = im.skipped.summary() {
        let hint = if a.verbose { "" } else { " (--verbose lists them)" };
        eprintln!("warning: {summary}{hint}");
    }
    if a.verbose {
        for d in &im.skipped.details {
            eprintln!("  skipped {d}");
        }
    }
    print_summary(&out, &im);
    Ok(())
}

/// What was written, on standard output.
fn print_summary(out: &Path, im: &importer::Imported) {
    let s = &im.source;
    let e = &s.elevation;
    let (w, h) = ((e.nx - 1) as f64 * e.spacing, (e.ny - 1) as f64 * e.spacing);
    println!("{}: \"{}\"", out.display(), s.name);
    println!(
        "  UTM zone {} (EPSG:{}), origin {:.0} E {:.0} N {:.0} m, at {:.6}, {:.6}",
        im.zone(),
        s.epsg,
        s.origin.x,
        s.origin.y,
        s.origin.z,
        s.latitude_deg,
        s.longitude_deg
    );
    println!(
        "  elevation {}x{} samples of {} m ({:.0} m x {:.0} m){}{}{}",
        e.nx,
        e.ny,
        e.spacing,
        w,
        h,
        if im.resampled { format!(", resampled from {}", im.elevation_crs) } else { String::new() },
        if im.filled > 0 { format!(", {} nodata filled", im.filled) } else { String::new() },
        if im.bad_filled > 0 { format!(", {} implausible heights filled", im.bad_filled) } else { String::new() }
    );
    println!(
        "  {} buildings, {} trees, {} ways, {} ground areas ({} skipped)",
        s.buildings.len(),
        s.trees.len(),
        s.ways.len(),
        s.ground.len(),
        im.skipped.total()
    );
    if let Some(o) = &s.orthophoto {
        println!("  orthophoto {}x{} pixels of {} m", o.width, o.height, o.pixel_size);
    }
}
