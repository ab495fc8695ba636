//! Tests of the output writers: well-formed XML, counts, bit-exact float
//! round trips, and the atomic `save_*` wrappers.

use super::*;
use crate::dem::packing::PackedParticle;
use crate::dem::scene::ContactRecord;
use crate::dem::walls::Wall;
use crate::geometry::ShapeKind;
use nalgebra::Vector3;
use std::fs;

/// Awkward floats: each must survive the text round trip bit for bit.
const AWKWARD: [f64; 8] = [
    0.1 + 0.2,
    1.0 / 3.0,
    -0.0,
    5e-324,
    1.7976931348623157e308,
    -2.5e-7,
    123456.789,
    std::f64::consts::PI,
];

fn star(id: usize, centre: [f64; 3]) -> PackedParticle {
    let arm = 1e-3;
    let k = id as f64;
    let segments = (0..3)
        .map(|e| {
            let t = e as f64 * std::f64::consts::TAU / 3.0;
            let d = [arm * t.cos(), arm * t.sin(), 0.0];
            [
                [centre[0] - d[0], centre[1] - d[1], centre[2] - d[2]],
                [centre[0] + d[0], centre[1] + d[1], centre[2] + d[2]],
            ]
        })
        .collect();
    PackedParticle {
        shape: ShapeKind::Star,
        aspect_ratio: 4.0,
        scale: 1.0,
        position: centre,
        orientation: [1.0, 0.0, 0.0, 0.0],
        velocity: [0.1 + k, -0.2, 1.0 / 3.0],
        angular_velocity: [0.0; 3],
        mass: 1e-6,
        volume: 1e-9,
        segments,
        element_radius: 2.5e-4 * (1.0 + k),
    }
}

fn sphere(centre: [f64; 3]) -> PackedParticle {
    PackedParticle {
        shape: ShapeKind::Sphere,
        aspect_ratio: 1.0,
        scale: 1.0,
        position: centre,
        orientation: [1.0, 0.0, 0.0, 0.0],
        velocity: [0.0, 0.0, -1.5],
        angular_velocity: [0.0; 3],
        mass: 1e-6,
        volume: 1e-9,
        segments: vec![[centre, centre]],
        element_radius: 5e-4,
    }
}

/// 2 stars of 3 elements, one sphere; 2 particle contacts, 1 wall
/// contact.
fn packing() -> Packing {
    let c = AWKWARD;
    Packing {
        time: 0.5,
        step: 1000,
        planar: false,
        walls: vec![Wall::Plane {
            point: Vector3::zeros(),
            normal: Vector3::z(),
            velocity: Vector3::zeros(),
        }],
        particles: vec![
            star(0, [0.0, 0.0, 1e-3]),
            star(1, [1.5e-3, 0.0, 1e-3]),
            sphere([0.0, 1.2e-3, 5e-4]),
        ],
        contacts: vec![
            ContactRecord {
                i: 0,
                a: 1,
                j: Some(1),
                b: Some(2),
                wall: None,
                point: [c[0], c[1], c[2]],
                normal: [1.0, 0.0, -0.0],
                normal_force: c[3],
                tangential_force: [c[4], c[5], c[6]],
                overlap: c[7],
            },
            ContactRecord {
                i: 0,
                a: 0,
                j: Some(2),
                b: Some(0),
                wall: None,
                point: [1e-4, 6e-4, 7.5e-4],
                normal: [0.0, 0.6, 0.8],
                normal_force: 0.25,
                tangential_force: [1e-3, 0.0, 2e-3],
                overlap: 1e-6,
            },
            ContactRecord {
                i: 2,
                a: 0,
                j: None,
                b: None,
                wall: Some(0),
                point: [0.0, 1.2e-3, 0.0],
                normal: [0.0, 0.0, 1.0],
                normal_force: 3.0,
                tangential_force: [0.0; 3],
                overlap: 1e-20,
            },
        ],
        wall_forces: vec![[0.0, 0.0, -3.0]],
        gravity: [0.0, 0.0, -crate::dem::material::GRAVITY],
    }
}

const ELEMENTS: usize = 7;

fn vtu(p: &Packing, s: Option<&[f64]>) -> String {
    let mut buf = Vec::new();
    write_packing_vtu(p, s, &mut buf).unwrap();
    String::from_utf8(buf).unwrap()
}

fn vtp(p: &Packing) -> String {
    let mut buf = Vec::new();
    write_contacts_vtp(p, &mut buf).unwrap();
    String::from_utf8(buf).unwrap()
}

fn csv(p: &Packing) -> String {
    let mut buf = Vec::new();
    write_contacts_csv(p, &mut buf).unwrap();
    String::from_utf8(buf).unwrap()
}

/// The value of attribute `name` in the first tag `<tag ...>`.
fn attribute(xml: &str, tag: &str, name: &str) -> String {
    let start = xml.find(&format!("<{tag} ")).expect("tag present");
    let open = &xml[start..start + xml[start..].find('>').unwrap()];
    let key = format!(" {name}=\"");
    let at = open.find(&key).expect("attribute present") + key.len();
    open[at..at + open[at..].find('"').unwrap()].to_string()
}

/// The text between `<section` and `</section>`.
fn section<'a>(xml: &'a str, section: &str) -> &'a str {
    let start = xml.find(&format!("<{section}")).expect("section present");
    let end = start + xml[start..].find(&format!("</{section}>")).unwrap();
    &xml[start..end]
}

/// The whitespace-separated values of the `DataArray` called `name` in
/// `text`, or `None` if there is none.
fn array<'a>(text: &'a str, name: &str) -> Option<Vec<&'a str>> {
    let key = format!("Name=\"{name}\"");
    let mut from = 0;
    while let Some(k) = text[from..].find("<DataArray ") {
        let start = from + k;
        let body = start + text[start..].find('>').unwrap() + 1;
        let end = body + text[body..].find("</DataArray>").unwrap();
        if text[start..body].contains(&key) {
            return Some(text[body..end].split_whitespace().collect());
        }
        from = end;
    }
    None
}

/// Every start tag is closed by a matching end tag, in order, under a
/// single root; `<?...?>` declarations and `<.../>` are accepted; quotes
/// in tags balance; no stray `<`/`>`/`&` in text.
fn well_formed(xml: &str) -> Result<(), String> {
    let mut stack: Vec<&str> = Vec::new();
    let mut roots = 0;
    let mut rest = xml;
    while let Some(lt) = rest.find('<') {
        let text = &rest[..lt];
        if text.contains('>') || text.contains('&') {
            return Err(format!("stray character in text {text:?}"));
        }
        if stack.is_empty() && !text.trim().is_empty() {
            return Err(format!("text outside the root: {text:?}"));
        }
        let gt = rest[lt..]
            .find('>')
            .ok_or_else(|| "unterminated tag".to_string())?
            + lt;
        let tag = &rest[lt + 1..gt];
        rest = &rest[gt + 1..];
        if !tag.matches('"').count().is_multiple_of(2) || tag.contains('<') {
            return Err(format!("malformed tag <{tag}>"));
        }
        if let Some(decl) = tag.strip_prefix('?') {
            if !decl.ends_with('?') || roots > 0 || !stack.is_empty() {
                return Err(format!("misplaced declaration <{tag}>"));
            }
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            match stack.pop() {
                Some(open) if open == name.trim() => {}
                other => return Err(format!("</{name}> closes {other:?}")),
            }
            continue;
        }
        let self_closing = tag.ends_with('/');
        let name = tag.trim_end_matches('/').split_whitespace().next();
        let name = name.ok_or_else(|| "empty tag".to_string())?;
        if !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(format!("bad tag name {name:?}"));
        }
        if stack.is_empty() {
            roots += 1;
            if roots > 1 {
                return Err("more than one root element".to_string());
            }
        }
        if !self_closing {
            stack.push(name);
        }
    }
    if !rest.trim().is_empty() {
        return Err(format!("trailing text {rest:?}"));
    }
    match (stack.last(), roots) {
        (Some(open), _) => Err(format!("<{open}> never closed")),
        (None, 0) => Err("no root element".to_string()),
        (None, _) => Ok(()),
    }
}

#[test]
fn checker_accepts_good_and_rejects_bad_xml() {
    assert!(well_formed("<?xml version=\"1.0\"?>\n<A x=\"1\"><B/><C>1 2</C></A>\n").is_ok());
    for bad in [
        "<A><B></A></B>",
        "<A>",
        "</A>",
        "<A></A><B></B>",
        "<A x=\"1></A>",
        "<A>1 > 2</A>",
        "<A></A> tail",
        "",
    ] {
        assert!(well_formed(bad).is_err(), "accepted {bad:?}");
    }
}

#[test]
fn vtu_counts_points_cells_and_values() {
    let p = packing();
    let xml = vtu(&p, None);
    assert!(xml.contains(
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" \
         byte_order=\"LittleEndian\" header_type=\"UInt64\">"
    ));
    assert_eq!(
        attribute(&xml, "Piece", "NumberOfPoints"),
        (2 * ELEMENTS).to_string()
    );
    assert_eq!(
        attribute(&xml, "Piece", "NumberOfCells"),
        ELEMENTS.to_string()
    );

    let points = section(&xml, "PointData");
    assert_eq!(array(points, "radius").unwrap().len(), 2 * ELEMENTS);
    assert_eq!(array(points, "particle_id").unwrap().len(), 2 * ELEMENTS);
    assert_eq!(array(points, "velocity").unwrap().len(), 3 * 2 * ELEMENTS);
    let cells = section(&xml, "CellData");
    let ids = array(cells, "particle_id").unwrap();
    assert_eq!(ids, ["0", "0", "0", "1", "1", "1", "2"]);
    assert_eq!(
        array(section(&xml, "Points"), "Points").unwrap().len(),
        3 * 2 * ELEMENTS
    );
    let topo = section(&xml, "Cells");
    assert_eq!(array(topo, "connectivity").unwrap().len(), 2 * ELEMENTS);
    let offsets = array(topo, "offsets").unwrap();
    assert_eq!(offsets.len(), ELEMENTS);
    assert_eq!(offsets.last(), Some(&"14"));
    let types = array(topo, "types").unwrap();
    assert_eq!(types.len(), ELEMENTS);
    assert!(types.iter().all(|t| *t == "3"));
}

#[test]
fn vtu_values_round_trip() {
    let p = packing();
    let xml = vtu(&p, None);
    let parse = |v: &[&str]| -> Vec<u64> {
        v.iter()
            .map(|s| s.parse::<f64>().unwrap().to_bits())
            .collect()
    };
    let expected: Vec<u64> = p
        .particles
        .iter()
        .flat_map(|q| q.segments.iter())
        .flat_map(|[a, b]| a.iter().chain(b).copied())
        .map(f64::to_bits)
        .collect();
    assert_eq!(
        parse(&array(section(&xml, "Points"), "Points").unwrap()),
        expected
    );
    let radii: Vec<u64> = p
        .particles
        .iter()
        .flat_map(|q| std::iter::repeat_n(q.element_radius.to_bits(), 2 * q.segments.len()))
        .collect();
    assert_eq!(
        parse(&array(section(&xml, "PointData"), "radius").unwrap()),
        radii
    );
    // The sphere's line has two coincident points (the last two).
    let pts = array(section(&xml, "Points"), "Points").unwrap();
    assert_eq!(pts[pts.len() - 6..pts.len() - 3], pts[pts.len() - 3..]);
}

#[test]
fn vtu_stress_invariant_only_when_given() {
    let p = packing();
    assert!(array(&vtu(&p, None), "stress_invariant").is_none());
    let s = [0.5, -1.25, 2.0];
    let xml = vtu(&p, Some(&s));
    let values = array(section(&xml, "PointData"), "stress_invariant").unwrap();
    assert_eq!(values.len(), 2 * ELEMENTS);
    let parsed: Vec<f64> = values.iter().map(|v| v.parse().unwrap()).collect();
    assert_eq!(parsed[..6], [0.5; 6]);
    assert_eq!(parsed[6..12], [-1.25; 6]);
    assert_eq!(parsed[12..], [2.0; 2]);
    well_formed(&xml).unwrap();
}

#[test]
fn vtu_stress_invariant_length_mismatch_is_an_error() {
    let p = packing();
    for s in [&[1.0, 2.0][..], &[1.0, 2.0, 3.0, 4.0][..], &[][..]] {
        let mut buf = Vec::new();
        let err = write_packing_vtu(&p, Some(s), &mut buf).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        assert!(err.to_string().contains("3 particles"), "{err}");
        assert!(buf.is_empty(), "nothing written on error");
    }
}

#[test]
fn vtp_has_one_line_per_contact() {
    let p = packing();
    let xml = vtp(&p);
    assert!(xml.contains("<VTKFile type=\"PolyData\""));
    assert_eq!(attribute(&xml, "Piece", "NumberOfLines"), "3");
    assert_eq!(attribute(&xml, "Piece", "NumberOfPoints"), "6");
    let cells = section(&xml, "CellData");
    assert_eq!(array(cells, "normal_force").unwrap().len(), 3);
    assert_eq!(array(cells, "overlap").unwrap().len(), 3);
    assert_eq!(array(cells, "tangential_force").unwrap().len(), 9);
    assert_eq!(array(cells, "wall").unwrap(), ["-1", "-1", "0"]);
    let lines = section(&xml, "Lines");
    assert_eq!(array(lines, "connectivity").unwrap().len(), 6);
    assert_eq!(array(lines, "offsets").unwrap(), ["2", "4", "6"]);
    // Centre to centre, and centre to the wall contact point.
    let pts: Vec<f64> = array(section(&xml, "Points"), "Points")
        .unwrap()
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(pts[..6], [0.0, 0.0, 1e-3, 1.5e-3, 0.0, 1e-3]);
    assert_eq!(pts[12..], [0.0, 1.2e-3, 5e-4, 0.0, 1.2e-3, 0.0]);
    let nf: Vec<u64> = array(cells, "normal_force")
        .unwrap()
        .iter()
        .map(|v| v.parse::<f64>().unwrap().to_bits())
        .collect();
    assert_eq!(nf[0], AWKWARD[3].to_bits());
}

/// VTK reads `connectivity`, `offsets` and `types` only as
/// one-component arrays; with any `NumberOfComponents` it reads no cells.
#[test]
fn topology_arrays_have_one_component() {
    let p = packing();
    for (xml, section_name) in [(vtu(&p, None), "Cells"), (vtp(&p), "Lines")] {
        let topo = section(&xml, section_name);
        assert!(topo.contains("Name=\"connectivity\""), "{topo}");
        assert!(!topo.contains("NumberOfComponents"), "{topo}");
    }
}

#[test]
fn vtp_without_contacts_is_valid() {
    let mut p = packing();
    p.contacts.clear();
    let xml = vtp(&p);
    assert_eq!(attribute(&xml, "Piece", "NumberOfLines"), "0");
    assert_eq!(attribute(&xml, "Piece", "NumberOfPoints"), "0");
    assert!(array(section(&xml, "Lines"), "offsets").unwrap().is_empty());
    well_formed(&xml).unwrap();
}

#[test]
fn vtp_rejects_contacts_outside_the_packing() {
    let mut p = packing();
    p.contacts[1].j = Some(3);
    let mut buf = Vec::new();
    let err = write_contacts_vtp(&p, &mut buf).unwrap_err();
    assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
    assert!(buf.is_empty());
}

#[test]
fn vtk_files_are_well_formed() {
    let p = packing();
    well_formed(&vtu(&p, None)).unwrap();
    well_formed(&vtu(&p, Some(&[1.0, 2.0, 3.0]))).unwrap();
    well_formed(&vtp(&p)).unwrap();
    let empty = Packing {
        particles: Vec::new(),
        contacts: Vec::new(),
        ..packing()
    };
    well_formed(&vtu(&empty, None)).unwrap();
    well_formed(&vtp(&empty)).unwrap();
}

#[test]
fn csv_header_rows_and_empty_fields() {
    let p = packing();
    let text = csv(&p);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        "i,a,j,b,wall,x,y,z,nx,ny,nz,normal_force,ft_x,ft_y,ft_z,overlap"
    );
    assert_eq!(lines.len(), 1 + p.contacts.len());
    assert!(text.ends_with('\n'));
    for (line, c) in lines[1..].iter().zip(&p.contacts) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 16, "{line}");
        assert_eq!(f[0], c.i.to_string());
        assert_eq!(f[1], c.a.to_string());
        match c.wall {
            Some(w) => {
                assert_eq!((f[2], f[3]), ("", ""));
                assert_eq!(f[4], w.to_string());
            }
            None => {
                assert_eq!(f[2], c.j.unwrap().to_string());
                assert_eq!(f[3], c.b.unwrap().to_string());
                assert_eq!(f[4], "");
            }
        }
    }
    assert_eq!(&lines[3][..10], "2,0,,,0,0,");
}

#[test]
fn csv_floats_round_trip_bit_for_bit() {
    let p = packing();
    let text = csv(&p);
    for (line, c) in text.lines().skip(1).zip(&p.contacts) {
        let f: Vec<&str> = line.split(',').collect();
        let expected = c
            .point
            .iter()
            .chain(&c.normal)
            .chain([&c.normal_force])
            .chain(&c.tangential_force)
            .chain([&c.overlap]);
        for (field, want) in f[5..].iter().zip(expected) {
            let got: f64 = field.parse().unwrap();
            assert_eq!(got.to_bits(), want.to_bits(), "{field} vs {want:e}");
        }
    }
    let empty = Packing {
        contacts: Vec::new(),
        ..p
    };
    assert_eq!(csv(&empty), format!("{CONTACTS_CSV_HEADER}\n"));
}

#[test]
fn save_wrappers_write_whole_files_and_leave_no_temp() {
    let dir = std::env::temp_dir().join(format!(
        "granular_output_test_{}_{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    fs::create_dir_all(&dir).unwrap();
    let p = packing();
    let s = [1.0, 2.0, 3.0];
    let vtu_path = dir.join("packing.vtu");
    let vtp_path = dir.join("contacts.vtp");
    let csv_path = dir.join("contacts.csv");
    save_packing_vtu(&p, Some(&s), &vtu_path).unwrap();
    save_contacts_vtp(&p, &vtp_path).unwrap();
    save_contacts_csv(&p, &csv_path).unwrap();
    assert_eq!(fs::read_to_string(&vtu_path).unwrap(), vtu(&p, Some(&s)));
    assert_eq!(fs::read_to_string(&vtp_path).unwrap(), vtp(&p));
    assert_eq!(fs::read_to_string(&csv_path).unwrap(), csv(&p));

    // A failed write leaves the previous file intact and no temp file.
    let err = save_packing_vtu(&p, Some(&s[..1]), &vtu_path).unwrap_err();
    assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
    assert_eq!(fs::read_to_string(&vtu_path).unwrap(), vtu(&p, Some(&s)));
    let mut names: Vec<String> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["contacts.csv", "contacts.vtp", "packing.vtu"]);
    fs::remove_dir_all(&dir).unwrap();
}
