//! The scene file: a [`SceneSource`] on disk. `trompe import` writes one;
//! `trompe serve --scene` and `trompe render --scene` read it back before the
//! scene builder turns it into a renderable scene.
//!
//! Layout: the magic `TROMPESC`, the format version (u32, little-endian),
//! then the `trompe.scene.v1.SceneSource` message of `proto/scene.proto`,
//! zlib-compressed. The schema lives in the proto file alone; this module
//! only maps it to and from the Rust types.

use super::source::{Building, Elevation, GroundArea, GroundClass, Orthophoto, RoofShape, SceneSource, Species, Tree, Way, WayEnd};
use flate2::{read::ZlibDecoder, write::ZlibEncoder, Compression};
use glam::{DVec2, DVec3};
use prost::Message;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use trompe_proto::scene::v1 as pb;

/// First bytes of every scene file.
pub const MAGIC: &[u8; 8] = b"TROMPESC";
/// The format version this build writes and reads.
pub const VERSION: u32 = pb::Format::Version as u32;

#[derive(Debug, thiserror::Error)]
pub enum SceneFileError {
    /// The I/O error's message is part of this one's, so it is not
    /// chained as a source (which would print it twice).
    #[error("{path}: {error}")]
    Io { path: PathBuf, error: std::io::Error },
    #[error("{path}: not a Trompe scene file (it does not start with \"TROMPESC\")")]
    NotASceneFile { path: PathBuf },
    #[error("{path}: scene file format version {found}, this build reads version {VERSION}")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: corrupt scene file ({reason})")]
    Corrupt { path: PathBuf, reason: String },
    #[error("{path}: {field} is {value}, which {why}")]
    Invalid { path: PathBuf, field: String, value: String, why: &'static str },
}

impl SceneSource {
    /// Reads a scene file written by [`SceneSource::write`].
    pub fn read(path: &Path) -> Result<SceneSource, SceneFileError> {
        let io = |error| SceneFileError::Io { path: path.to_owned(), error };
        let bytes = std::fs::read(path).map_err(io)?;
        decode(&bytes).map_err(|e| e.at(path))
    }

    /// Writes the scene to `path` through a temporary file in the same
    /// folder, renamed into place only once complete, so a failure (or a
    /// reader racing the writer) never sees a partial file.
    pub fn write(&self, path: &Path) -> Result<(), SceneFileError> {
        self.write_checked(path, |_| Ok::<(), SceneFileError>(()))
    }

    /// [`SceneSource::write`], with `check` run over the complete
    /// temporary file before it is renamed into place: if it fails,
    /// nothing is written and its error is returned.
    pub fn write_checked<E: From<SceneFileError>>(&self, path: &Path, check: impl FnOnce(&Path) -> Result<(), E>) -> Result<(), E> {
        let io = |error| SceneFileError::Io { path: path.to_owned(), error };
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let mut tmp = tempfile::Builder::new().prefix(".trompe-scene-").suffix(".partial").tempfile_in(dir).map_err(io)?;
        tmp.write_all(&encode(self)).map_err(io)?;
        tmp.as_file().sync_all().map_err(io)?;
        // The temporary is private (0600); the scene file is an ordinary one.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644)).map_err(io)?;
        }
        check(tmp.path())?;
        // Dropping `tmp` on any error above removes the temporary file.
        tmp.persist(path).map_err(|e| io(e.error))?;
        Ok(())
    }
}

/// The whole file as bytes.
pub fn encode(s: &SceneSource) -> Vec<u8> {
    let mut out = Vec::with_capacity(64 + s.elevation.heights.len() * 3);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    let mut z = ZlibEncoder::new(out, Compression::default());
    z.write_all(&to_proto(s).encode_to_vec()).expect("writing to a Vec cannot fail");
    z.finish().expect("writing to a Vec cannot fail")
}

/// A decoding failure before the path is known.
#[derive(Debug)]
pub enum DecodeError {
    NotASceneFile,
    Version(u32),
    Corrupt(String),
    Invalid { field: String, value: String, why: &'static str },
}

impl DecodeError {
    fn at(self, path: &Path) -> SceneFileError {
        let path = path.to_owned();
        match self {
            DecodeError::NotASceneFile => SceneFileError::NotASceneFile { path },
            DecodeError::Version(found) => SceneFileError::Version { path, found },
            DecodeError::Corrupt(reason) => SceneFileError::Corrupt { path, reason },
            DecodeError::Invalid { field, value, why } => SceneFileError::Invalid { path, field, value, why },
        }
    }
}

pub fn decode(bytes: &[u8]) -> Result<SceneSource, DecodeError> {
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err(DecodeError::NotASceneFile);
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != VERSION {
        return Err(DecodeError::Version(version));
    }
    let mut body = Vec::new();
    ZlibDecoder::new(&bytes[12..]).read_to_end(&mut body).map_err(|e| DecodeError::Corrupt(format!("zlib: {e}")))?;
    let msg = pb::SceneSource::decode(body.as_slice()).map_err(|e| DecodeError::Corrupt(format!("protobuf: {e}")))?;
    from_proto(msg)
}

fn polyline(points: &[DVec2]) -> pb::Polyline {
    pb::Polyline { xy: points.iter().flat_map(|p| [p.x, p.y]).collect() }
}

fn to_proto(s: &SceneSource) -> pb::SceneSource {
    let e = &s.elevation;
    pb::SceneSource {
        name: s.name.clone(),
        origin: Some(pb::Vec3 { x: s.origin.x, y: s.origin.y, z: s.origin.z }),
        epsg: s.epsg,
        latitude_deg: s.latitude_deg,
        longitude_deg: s.longitude_deg,
        elevation: Some(pb::Elevation {
            min_x: e.min.x,
            min_y: e.min.y,
            spacing: e.spacing,
            nx: e.nx as u32,
            ny: e.ny as u32,
            heights: e.heights.clone(),
        }),
        buildings: s
            .buildings
            .iter()
            .map(|b| pb::Building {
                name: b.name.clone(),
                footprint: Some(polyline(&b.footprint)),
                holes: b.holes.iter().map(|h| polyline(h)).collect(),
                height: b.height,
                min_height: b.min_height,
                roof: match b.roof {
                    RoofShape::Flat => pb::RoofShape::Flat,
                    RoofShape::Hipped => pb::RoofShape::Hipped,
                } as i32,
            })
            .collect(),
        trees: s
            .trees
            .iter()
            .map(|t| pb::Tree {
                x: t.position.x,
                y: t.position.y,
                species: match t.species {
                    Species::Broadleaf => pb::Species::Broadleaf,
                    Species::Conifer => pb::Species::Conifer,
                    Species::Columnar => pb::Species::Columnar,
                } as i32,
                height: t.height,
                seed: t.seed,
            })
            .collect(),
        ground: s
            .ground
            .iter()
            .map(|g| pb::GroundArea {
                class: class_to_proto(g.class) as i32,
                polygon: Some(polyline(&g.polygon)),
                holes: g.holes.iter().map(|h| polyline(h)).collect(),
            })
            .collect(),
        ways: s
            .ways
            .iter()
            .map(|w| pb::Way {
                class: class_to_proto(w.class) as i32,
                points: Some(polyline(&w.points)),
                width: w.width,
                start: end_to_proto(w.ends[0]) as i32,
                end: end_to_proto(w.ends[1]) as i32,
            })
            .collect(),
        orthophoto: s.orthophoto.as_ref().map(|o| pb::Orthophoto {
            min_x: o.min_x,
            max_y: o.max_y,
            pixel_size: o.pixel_size,
            width: o.width as u32,
            height: o.height as u32,
            rgb: o.rgb.clone(),
        }),
    }
}

fn class_to_proto(c: GroundClass) -> pb::GroundClass {
    match c {
        GroundClass::Grass => pb::GroundClass::Grass,
        GroundClass::Sidewalk => pb::GroundClass::Sidewalk,
        GroundClass::Road => pb::GroundClass::Road,
        GroundClass::Parking => pb::GroundClass::Parking,
        GroundClass::Footprint => pb::GroundClass::Footprint,
        GroundClass::Water => pb::GroundClass::Water,
    }
}

fn end_to_proto(e: WayEnd) -> pb::WayEnd {
    match e {
        WayEnd::Round => pb::WayEnd::Round,
        WayEnd::Flat => pb::WayEnd::Flat,
        WayEnd::Square => pb::WayEnd::Square,
    }
}

fn end_from_proto(v: i32, field: String) -> Result<WayEnd, DecodeError> {
    Ok(match pb::WayEnd::try_from(v) {
        Ok(pb::WayEnd::Unspecified | pb::WayEnd::Round) => WayEnd::Round,
        Ok(pb::WayEnd::Flat) => WayEnd::Flat,
        Ok(pb::WayEnd::Square) => WayEnd::Square,
        Err(_) => return Err(invalid(field, v, "is not a known way end")),
    })
}

fn invalid(field: String, value: impl std::fmt::Display, why: &'static str) -> DecodeError {
    DecodeError::Invalid { field, value: value.to_string(), why }
}

fn points(p: Option<pb::Polyline>, field: String) -> Result<Vec<DVec2>, DecodeError> {
    let xy = p.map(|p| p.xy).unwrap_or_default();
    if !xy.len().is_multiple_of(2) {
        return Err(invalid(field, format!("{} numbers", xy.len()), "is not a whole number of x, y pairs"));
    }
    Ok(xy.chunks_exact(2).map(|c| DVec2::new(c[0], c[1])).collect())
}

fn rings(r: Vec<pb::Polyline>, field: &str) -> Result<Vec<Vec<DVec2>>, DecodeError> {
    r.into_iter().enumerate().map(|(k, p)| points(Some(p), format!("{field}[{k}]"))).collect()
}

fn class_from_proto(v: i32, field: String) -> Result<GroundClass, DecodeError> {
    Ok(match pb::GroundClass::try_from(v) {
        Ok(pb::GroundClass::Grass) => GroundClass::Grass,
        Ok(pb::GroundClass::Sidewalk) => GroundClass::Sidewalk,
        Ok(pb::GroundClass::Road) => GroundClass::Road,
        Ok(pb::GroundClass::Parking) => GroundClass::Parking,
        Ok(pb::GroundClass::Footprint) => GroundClass::Footprint,
        Ok(pb::GroundClass::Water) => GroundClass::Water,
        _ => return Err(invalid(field, v, "is not a known ground class")),
    })
}

fn from_proto(m: pb::SceneSource) -> Result<SceneSource, DecodeError> {
    let e = m.elevation.ok_or_else(|| invalid("elevation".into(), "missing", "every scene needs"))?;
    let (nx, ny) = (e.nx as usize, e.ny as usize);
    if nx < 2 || ny < 2 || e.heights.len() != nx * ny {
        return Err(invalid("elevation".into(), format!("{nx}x{ny} with {} heights", e.heights.len()), "is not a grid of at least 2x2"));
    }
    if !(e.spacing > 0.0 && e.spacing.is_finite()) {
        return Err(invalid("elevation.spacing".into(), e.spacing, "is not a positive number of metres"));
    }
    let origin = m.origin.unwrap_or_default();
    let mut buildings = Vec::with_capacity(m.buildings.len());
    for (i, b) in m.buildings.into_iter().enumerate() {
        let roof = match pb::RoofShape::try_from(b.roof) {
            Ok(pb::RoofShape::Flat) => RoofShape::Flat,
            Ok(pb::RoofShape::Hipped) => RoofShape::Hipped,
            _ => return Err(invalid(format!("buildings[{i}].roof"), b.roof, "is not a known roof shape")),
        };
        let footprint = points(b.footprint, format!("buildings[{i}].footprint"))?;
        let holes = rings(b.holes, &format!("buildings[{i}].holes"))?;
        buildings.push(Building { name: b.name, footprint, holes, height: b.height, min_height: b.min_height, roof });
    }
    let mut trees = Vec::with_capacity(m.trees.len());
    for (i, t) in m.trees.into_iter().enumerate() {
        let species = match pb::Species::try_from(t.species) {
            Ok(pb::Species::Broadleaf) => Species::Broadleaf,
            Ok(pb::Species::Conifer) => Species::Conifer,
            Ok(pb::Species::Columnar) => Species::Columnar,
            _ => return Err(invalid(format!("trees[{i}].species"), t.species, "is not a known species")),
        };
        trees.push(Tree { position: DVec2::new(t.x, t.y), species, height: t.height, seed: t.seed });
    }
    let mut ground = Vec::with_capacity(m.ground.len());
    for (i, g) in m.ground.into_iter().enumerate() {
        ground.push(GroundArea {
            class: class_from_proto(g.class, format!("ground[{i}].class"))?,
            polygon: points(g.polygon, format!("ground[{i}].polygon"))?,
            holes: rings(g.holes, &format!("ground[{i}].holes"))?,
        });
    }
    let mut ways = Vec::with_capacity(m.ways.len());
    for (i, w) in m.ways.into_iter().enumerate() {
        ways.push(Way {
            class: class_from_proto(w.class, format!("ways[{i}].class"))?,
            points: points(w.points, format!("ways[{i}].points"))?,
            width: w.width,
            ends: [end_from_proto(w.start, format!("ways[{i}].start"))?, end_from_proto(w.end, format!("ways[{i}].end"))?],
        });
    }
    let orthophoto = match m.orthophoto {
        None => None,
        Some(o) => {
            let (w, h) = (o.width as usize, o.height as usize);
            if o.rgb.len() != w * h * 3 {
                return Err(invalid("orthophoto.rgb".into(), format!("{} bytes", o.rgb.len()), "does not match width x height x 3"));
            }
            Some(Orthophoto { min_x: o.min_x, max_y: o.max_y, pixel_size: o.pixel_size, width: w, height: h, rgb: o.rgb })
        }
    };
    Ok(SceneSource {
        name: m.name,
        origin: DVec3::new(origin.x, origin.y, origin.z),
        epsg: m.epsg,
        latitude_deg: m.latitude_deg,
        longitude_deg: m.longitude_deg,
        elevation: Elevation { min: DVec2::new(e.min_x, e.min_y), spacing: e.spacing, nx, ny, heights: e.heights },
        buildings,
        trees,
        ground,
        ways,
        orthophoto,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SceneSource {
        SceneSource {
            name: "test".into(),
            origin: DVec3::new(500_123.25, 4_649_776.5, 231.0),
            epsg: 32616,
            latitude_deg: 42.0,
            longitude_deg: -87.0,
            elevation: Elevation {
                min: DVec2::new(-10.0, -20.0),
                spacing: 2.5,
                nx: 3,
                ny: 2,
                heights: vec![0.0, 1.5, 2.0, -3.0, 4.25, 5.0],
            },
            buildings: vec![Building {
                name: "Hall".into(),
                footprint: vec![DVec2::new(0.0, 0.0), DVec2::new(10.0, 0.0), DVec2::new(10.0, 5.0)],
                holes: vec![vec![DVec2::new(6.0, 1.0), DVec2::new(8.0, 1.0), DVec2::new(8.0, 2.0)]],
                height: 12.5,
                min_height: 4.5,
                roof: RoofShape::Hipped,
            }],
            trees: vec![Tree { position: DVec2::new(3.0, -4.0), species: Species::Conifer, height: 9.0, seed: 77 }],
            ground: vec![
                GroundArea { class: GroundClass::Parking, polygon: vec![DVec2::ZERO, DVec2::X, DVec2::Y], holes: vec![] },
                GroundArea { class: GroundClass::Water, polygon: vec![DVec2::ZERO, DVec2::NEG_X, DVec2::NEG_Y], holes: vec![] },
            ],
            ways: vec![Way {
                class: GroundClass::Sidewalk,
                points: vec![DVec2::ZERO, DVec2::new(5.0, 5.0)],
                width: 2.0,
                ends: [WayEnd::Flat, WayEnd::Square],
            }],
            orthophoto: Some(Orthophoto { min_x: -10.0, max_y: 10.0, pixel_size: 0.5, width: 2, height: 1, rgb: vec![1, 2, 3, 4, 5, 6] }),
        }
    }

    #[test]
    fn round_trips_exactly_through_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.trompe");
        let s = sample();
        s.write(&path).unwrap();
        assert_eq!(SceneSource::read(&path).unwrap(), s);
        // Only the file itself is left behind: no temporary.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn ways_written_before_their_ends_were_recorded_read_as_round() {
        let mut m = to_proto(&sample());
        (m.ways[0].start, m.ways[0].end) = (0, 0);
        assert_eq!(from_proto(m.clone()).unwrap().ways[0].ends, [WayEnd::Round; 2]);
        m.ways[0].end = 9;
        let e = from_proto(m).unwrap_err();
        assert!(matches!(&e, DecodeError::Invalid { field, .. } if field == "ways[0].end"), "{e:?}");
    }

    #[test]
    fn refuses_other_files_and_versions_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.trompe");
        std::fs::write(&path, b"PK\x03\x04 not a scene").unwrap();
        let e = SceneSource::read(&path).unwrap_err().to_string();
        assert!(e.contains("bad.trompe") && e.contains("not a Trompe scene file"), "{e}");

        let mut bytes = encode(&sample());
        bytes[8..12].copy_from_slice(&7u32.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let e = SceneSource::read(&path).unwrap_err().to_string();
        assert!(e.contains("version 7"), "{e}");

        let bytes = encode(&sample());
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let e = SceneSource::read(&path).unwrap_err().to_string();
        assert!(e.contains("bad.trompe: corrupt scene file"), "{e}");
    }

    #[test]
    fn a_failed_check_leaves_nothing_and_a_passed_one_sees_the_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.trompe");
        let refused = sample().write_checked(&path, |_| Err(SceneFileError::Corrupt { path: path.clone(), reason: "no".into() }));
        assert!(matches!(refused, Err(SceneFileError::Corrupt { .. })));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        sample().write_checked(&path, |written| SceneSource::read(written).map(|s| assert_eq!(s, sample()))).unwrap();
        assert_eq!(SceneSource::read(&path).unwrap(), sample());
    }

    #[test]
    fn a_failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        // The target is a folder, so the final rename must fail.
        let path = dir.path().join("taken");
        std::fs::create_dir(&path).unwrap();
        assert!(sample().write(&path).is_err());
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("taken")]);
    }
}
