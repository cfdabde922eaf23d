//! OpenStreetMap extracts for the importer: reads an `.osm.pbf` (with
//! `osmpbf`) or an `.osm` XML file (with `quick-xml`) into one plain
//! in-memory form, [`OsmData`], that `features` turns into buildings, trees,
//! ways and ground areas. Node positions stay in degrees here.

use super::{ImportError, Progress};
use quick_xml::events::{BytesStart, Event};
use std::collections::HashMap;
use std::path::Path;

pub type Tags = Vec<(String, String)>;

pub fn tag<'a>(tags: &'a Tags, key: &str) -> Option<&'a str> {
    tags.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MemberKind {
    Node,
    Way,
    Relation,
}

#[derive(Clone, Debug)]
pub struct Member {
    pub kind: MemberKind,
    pub id: i64,
    pub role: String,
}

#[derive(Clone, Debug, Default)]
pub struct OsmWay {
    pub refs: Vec<i64>,
    pub tags: Tags,
}

#[derive(Clone, Debug)]
pub struct Relation {
    pub id: i64,
    pub members: Vec<Member>,
    pub tags: Tags,
}

#[derive(Debug, Default)]
pub struct OsmData {
    /// Every node: (longitude, latitude) in degrees.
    pub nodes: HashMap<i64, (f64, f64)>,
    /// Nodes with tags (the only point features read are trees).
    pub tagged_nodes: Vec<(i64, Tags)>,
    pub ways: HashMap<i64, OsmWay>,
    pub relations: Vec<Relation>,
}

/// Reads either kind of extract, chosen by the file name (`.pbf` or
/// `.osm`/`.xml`), else by its first bytes.
/// An empty file, or one without nodes, is refused.
pub fn read(path: &Path, progress: &dyn Progress) -> Result<OsmData, ImportError> {
    let size = std::fs::metadata(path).map_err(|error| ImportError::Io { path: path.to_owned(), error })?.len();
    if size == 0 {
        return Err(ImportError::Empty { path: path.to_owned() });
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let xml = if name.ends_with(".pbf") {
        false
    } else if name.ends_with(".osm") || name.ends_with(".xml") {
        true
    } else {
        use std::io::Read;
        let mut head = [0u8; 64];
        let n = std::fs::File::open(path)
            .and_then(|mut f| f.read(&mut head))
            .map_err(|error| ImportError::Io { path: path.to_owned(), error })?;
        head[..n].iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'<')
    };
    progress.begin(if xml { "reading OSM XML" } else { "reading OSM PBF" }, None);
    let out = if xml { read_xml(path, progress) } else { read_pbf(path, progress) };
    progress.end();
    let data = out?;
    if data.nodes.is_empty() {
        return Err(ImportError::NoNodes { path: path.to_owned() });
    }
    Ok(data)
}

fn read_pbf(path: &Path, progress: &dyn Progress) -> Result<OsmData, ImportError> {
    use osmpbf::{Element, ElementReader, RelMemberType};
    let pbf = |e: osmpbf::Error| ImportError::Pbf { path: path.to_owned(), reason: pbf_reason(&e) };
    let reader = ElementReader::from_path(path).map_err(pbf)?;
    let mut d = OsmData::default();
    let mut role_error = None;
    let tags_of = |it: &mut dyn Iterator<Item = (&str, &str)>| -> Tags { it.map(|(k, v)| (k.to_owned(), v.to_owned())).collect() };
    let mut count = 0u64;
    reader
        .for_each(|el| {
            count += 1;
            if count.is_multiple_of(65536) {
                progress.advance(65536);
            }
            match el {
                Element::Node(n) => {
                    d.nodes.insert(n.id(), (n.lon(), n.lat()));
                    let t = tags_of(&mut n.tags());
                    if !t.is_empty() {
                        d.tagged_nodes.push((n.id(), t));
                    }
                }
                Element::DenseNode(n) => {
                    d.nodes.insert(n.id(), (n.lon(), n.lat()));
                    let t = tags_of(&mut n.tags());
                    if !t.is_empty() {
                        d.tagged_nodes.push((n.id(), t));
                    }
                }
                Element::Way(w) => {
                    d.ways.insert(w.id(), OsmWay { refs: w.refs().collect(), tags: tags_of(&mut w.tags()) });
                }
                Element::Relation(r) => {
                    let members = r
                        .members()
                        .map(|m| {
                            let role = m.role().map(str::to_owned).unwrap_or_else(|e| {
                                role_error.get_or_insert(format!("relation {}: unreadable member role ({e})", r.id()));
                                String::new()
                            });
                            let kind = match m.member_type {
                                RelMemberType::Node => MemberKind::Node,
                                RelMemberType::Way => MemberKind::Way,
                                RelMemberType::Relation => MemberKind::Relation,
                            };
                            Member { kind, id: m.member_id, role }
                        })
                        .collect();
                    d.relations.push(Relation { id: r.id(), members, tags: tags_of(&mut r.tags()) });
                }
            }
        })
        .map_err(pbf)?;
    if let Some(reason) = role_error {
        return Err(ImportError::Pbf { path: path.to_owned(), reason });
    }
    Ok(d)
}

fn pbf_reason(e: &osmpbf::Error) -> String {
    use osmpbf::{BlobError, ErrorKind};
    match e.kind() {
        ErrorKind::Blob(BlobError::InvalidHeaderSize | BlobError::HeaderTooBig { .. }) => format!("bad blob header: {e}"),
        ErrorKind::Protobuf { .. } => format!("bad protobuf data: {e}"),
        ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => format!("truncated: {e}"),
        _ => e.to_string(),
    }
}

/// What the XML reader is inside of.
enum Open {
    None,
    Node(i64),
    Way(i64),
    Relation(usize),
}

fn read_xml(path: &Path, progress: &dyn Progress) -> Result<OsmData, ImportError> {
    let mut reader = quick_xml::Reader::from_file(path).map_err(|e| ImportError::Xml { path: path.to_owned(), reason: e.to_string() })?;
    let mut d = OsmData::default();
    let mut open = Open::None;
    let mut node_tags: Tags = Vec::new();
    let mut buf = Vec::new();
    let mut count = 0u64;
    loop {
        let pos = reader.buffer_position();
        let xml_err = |reason: String| ImportError::Xml { path: path.to_owned(), reason: format!("at byte {pos}: {reason}") };
        let ev = reader.read_event_into(&mut buf).map_err(|e| xml_err(e.to_string()))?;
        let (e, empty) = match &ev {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(e) => {
                match (e.name().as_ref(), &open) {
                    ("node", Open::Node(id)) => {
                        if !node_tags.is_empty() {
                            d.tagged_nodes.push((*id, std::mem::take(&mut node_tags)));
                        }
                        open = Open::None;
                    }
                    ("way" | "relation", _) => open = Open::None,
                    _ => {}
                }
                buf.clear();
                continue;
            }
            Event::Eof => break,
            _ => {
                buf.clear();
                continue;
            }
        };
        let attrs = attributes(e).map_err(&xml_err)?;
        let get = |k: &str| attrs.iter().find(|(a, _)| a == k).map(|(_, v)| v.as_str());
        let id_of = |what: &str, key: &str| -> Result<i64, ImportError> {
            let v = get(key).ok_or_else(|| xml_err(format!("<{what}> without {key}")))?;
            v.parse().map_err(|_| xml_err(format!("<{what}> has {key}=\"{v}\", not an integer")))
        };
        let coord = |key: &str, range: f64| -> Result<f64, ImportError> {
            let v = get(key).ok_or_else(|| xml_err(format!("<node> without {key}")))?;
            v.parse::<f64>().ok().filter(|x| x.abs() <= range).ok_or_else(|| xml_err(format!("<node> has {key}=\"{v}\", not a coordinate")))
        };
        match e.name().as_ref() {
            "node" => {
                let id = id_of("node", "id")?;
                d.nodes.insert(id, (coord("lon", 180.0)?, coord("lat", 90.0)?));
                count += 1;
                if count.is_multiple_of(65536) {
                    progress.advance(65536);
                }
                open = if empty { Open::None } else { Open::Node(id) };
            }
            "way" => {
                let id = id_of("way", "id")?;
                d.ways.insert(id, OsmWay::default());
                count += 1;
                if count.is_multiple_of(65536) {
                    progress.advance(65536);
                }
                open = if empty { Open::None } else { Open::Way(id) };
            }
            "relation" => {
                let id = id_of("relation", "id")?;
                d.relations.push(Relation { id, members: Vec::new(), tags: Vec::new() });
                count += 1;
                if count.is_multiple_of(65536) {
                    progress.advance(65536);
                }
                open = if empty { Open::None } else { Open::Relation(d.relations.len() - 1) };
            }
            "nd" => {
                if let Open::Way(w) = open {
                    let r = id_of("nd", "ref")?;
                    d.ways.get_mut(&w).expect("the open way was inserted").refs.push(r);
                }
            }
            "member" => {
                if let Open::Relation(i) = open {
                    let kind = match get("type") {
                        Some("node") => MemberKind::Node,
                        Some("way") => MemberKind::Way,
                        Some("relation") => MemberKind::Relation,
                        other => return Err(xml_err(format!("<member> has type={other:?}"))),
                    };
                    let id = id_of("member", "ref")?;
                    d.relations[i].members.push(Member { kind, id, role: get("role").unwrap_or("").to_owned() });
                }
            }
            "tag" => {
                let (Some(k), Some(v)) = (get("k"), get("v")) else {
                    return Err(xml_err("<tag> without k or v".into()));
                };
                let kv = (k.to_owned(), v.to_owned());
                match open {
                    Open::Node(_) => node_tags.push(kv),
                    Open::Way(w) => d.ways.get_mut(&w).expect("the open way was inserted").tags.push(kv),
                    Open::Relation(i) => d.relations[i].tags.push(kv),
                    Open::None => {}
                }
            }
            _ => {}
        }
        buf.clear();
    }
    Ok(d)
}

fn attributes(e: &BytesStart) -> Result<Vec<(String, String)>, String> {
    let mut out = Vec::new();
    for a in e.attributes() {
        let a = a.map_err(|e| e.to_string())?;
        let v = a.normalized_value(quick_xml::XmlVersion::Implicit1_0).map_err(|e| e.to_string())?;
        out.push((a.key.as_ref().to_owned(), v.into_owned()));
    }
    Ok(out)
}
