//! Every figure of a report is drawn: valid PNG and SVG files that hold more
//! than their frame, for a small campaign and for one shaped like the paper.

use std::path::Path;

use super::*;

fn well_formed_svg(svg: &str) -> Result<(), String> {
    let mut rest = svg.trim_start();
    if let Some(decl) = rest.strip_prefix("<?xml") {
        let end = decl.find("?>").ok_or("unterminated XML declaration")?;
        rest = decl[end + 2..].trim_start();
    }
    if !rest.starts_with("<svg") {
        return Err(format!("root is not <svg: {}", &rest[..rest.len().min(40)]));
    }
    let mut stack: Vec<String> = Vec::new();
    let mut roots = 0;
    let mut s = rest;
    while let Some(i) = s.find('<') {
        s = &s[i..];
        if let Some(c) = s.strip_prefix("<!--") {
            let end = c.find("-->").ok_or("unterminated comment")?;
            s = &c[end + 3..];
            continue;
        }
        let end = s.find('>').ok_or("unterminated tag")?;
        let tag = &s[1..end];
        s = &s[end + 1..];
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack.pop().ok_or(format!("stray </{name}>"))?;
            if open != name.trim() {
                return Err(format!("<{open}> closed by </{name}>"));
            }
        } else {
            let name: String = tag
                .chars()
                .take_while(|c| !c.is_whitespace() && *c != '/')
                .collect();
            if stack.is_empty() {
                roots += 1;
            }
            if !tag.ends_with('/') {
                stack.push(name);
            }
        }
    }
    if !stack.is_empty() {
        return Err(format!("unclosed elements {stack:?}"));
    }
    if roots != 1 {
        return Err(format!("{roots} root elements"));
    }
    Ok(())
}

/// PNG magic bytes, and a decode to the figure's size.
fn check_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    assert!(
        bytes.len() > 10_000,
        "{} is only {} bytes",
        path.display(),
        bytes.len()
    );
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    // The size the SVG twin declares (each figure has its own size), at
    // least the default figure's area.
    let svg = std::fs::read_to_string(path.with_extension("svg")).unwrap();
    let attr = |name: &str| -> u32 {
        let at = svg.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        svg[at..].split('"').next().unwrap().parse().unwrap()
    };
    assert_eq!((info.width, info.height), (attr("width"), attr("height")));
    let (w, h) = figures::FIGURE_SIZE;
    assert!(info.width * info.height >= w * h / 2, "{}", path.display());
    // Not blank: some pixels are far from white.
    let dark = buf.chunks(3).filter(|p| p.iter().all(|&c| c < 128)).count();
    assert!(dark > 1000, "{} looks blank", path.display());
}

#[test]
fn every_figure_is_a_valid_png_and_svg() {
    let (mut results, runs) = small_campaign();
    results.extend(star_campaign("3d", 2, 0.03, 11, |psi| {
        hinge(psi, 0.7, 1.38, 1.8)
    }));
    let report = build_report("figures", &results, &runs);
    let dir = temp_dir("figures");
    let files = write_report(&report, &results, &dir).unwrap();
    let mut names: Vec<String> = files
        .figures
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let expected = [
        "k_psi",
        "pf_2d",
        "pf_3d",
        "pf_fits_2d",
        "pf_fits_3d",
        "pi_2d",
        "pi_3d",
        "rdf_2d",
        "rdf_3d",
    ];
    let mut want: Vec<String> = expected
        .iter()
        .flat_map(|n| [format!("{n}.png"), format!("{n}.svg")])
        .collect();
    want.sort();
    assert_eq!(names, want);
    for path in &files.figures {
        assert!(path.exists(), "{}", path.display());
        if path.extension().is_some_and(|e| e == "png") {
            check_png(path);
        } else {
            let text = std::fs::read_to_string(path).unwrap();
            assert!(
                text.len() > 5_000,
                "{} is only {} bytes",
                path.display(),
                text.len()
            );
            well_formed_svg(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }
    let html = std::fs::read_to_string(&files.html).unwrap();
    assert_eq!(html.matches("<svg").count(), expected.len());
    assert!(!html.contains("<?xml") && !html.contains("src=\"http"));
    // The summary first, the figures next, the details after.
    let at = |s: &str| html.find(s).unwrap_or_else(|| panic!("{s} missing"));
    assert!(at("Summary: k(Ψ) against the paper") < at("<svg"));
    assert!(at("Summary: Ψ_crit and the fit drawn") < at("<svg"));
    assert!(at("<svg") < at("<h2>Method</h2>"));
    let md = std::fs::read_to_string(&files.markdown).unwrap();
    assert!(md.contains("![Tail exponent k(Ψ)](k_psi.png)"));
    assert!(md.find("## Summary: k(Ψ)").unwrap() < md.find("## Figures").unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A campaign shaped like campaigns/paper.toml: 3 seeds, the paper's Ψ
/// grids, 2D crosses on the paper's line and the stars of the three other
/// domains on a hinge; every figure renders, is not blank, and the summary
/// table has a row per entry and Ψ.
#[test]
fn paper_shaped_campaign_renders_every_figure() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut results: Vec<StoredResult> = [0.995, 0.96, 0.754, 0.585, 0.518, 0.473]
        .iter()
        .flat_map(|&psi| (1..=3).map(move |s| (psi, s)))
        .map(|(psi, s)| {
            let k = -0.19 * (1.0 - psi) + 1.42 + gauss(&mut rng, 0.04);
            result("2d", "cross", psi, s, Some(k), 2.0)
        })
        .collect();
    for (i, domain) in ["pseudo2d-T1", "pseudo2d-T2", "3d"].iter().enumerate() {
        results.extend(star_campaign(domain, 3, 0.04, 20 + i as u64, |psi| {
            hinge(psi, 0.7, 1.38, 1.8)
        }));
    }
    let report = build_report("paper-shaped", &results, &[]);
    assert_eq!(report.domains.len(), 4);
    let dir = temp_dir("paper-shaped");
    let files = write_report(&report, &results, &dir).unwrap();
    // k_psi, and pf, pf_fits, rdf, pi for each of the four domains.
    assert_eq!(files.figures.len(), 2 * (1 + 4 * 4));
    for path in files
        .figures
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
    {
        check_png(path);
    }
    let rows: usize = report.domains.iter().map(|d| d.points.len()).sum();
    let table = crate::tables::overview_table(&report);
    assert_eq!(table.rows.len(), rows);
    assert!(table.rows.iter().any(|r| r[5].contains("T = 2L curve")));
    assert!(table.rows.iter().any(|r| r[5].contains("2D line")));
    std::fs::remove_dir_all(&dir).unwrap();
}
