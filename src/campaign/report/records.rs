//! One finished run, read from its `result.json` value (written by
//! `run::execute::result_json` and `merge_analysis`). Every analysis field
//! may be null or absent; a missing field becomes `None`, never NaN.

use std::collections::BTreeMap;

use serde_json::Value;

/// A histogram as stored in `result.json` (`pf_hist`, `pi_hist`).
#[derive(Debug, Clone, PartialEq)]
pub struct StoredHistogram {
    /// Bin centres [-] (normalised force or stress invariant).
    pub bin_centres: Vec<f64>,
    /// Probability density per bin [-].
    pub densities: Vec<f64>,
    /// Values per bin.
    pub counts: Vec<u64>,
    /// Finite values histogrammed, in or out of range.
    pub total: u64,
    /// Bin width [-].
    pub bin_width: f64,
}

impl StoredHistogram {
    /// Whether no value fell into any bin.
    pub fn is_empty(&self) -> bool {
        self.counts.iter().all(|&c| c == 0)
    }
}

/// Mueth fit of one run (paper Eq. 1), dimensionless.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuethParams {
    pub a: f64,
    pub b: f64,
    pub beta: f64,
}

/// The fields of one run's `result.json` that the report uses.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Run key (`run_key`, else `spec_hash`), when the value carries one.
    pub key: Option<String>,
    /// Domain name (`2d`, `pseudo2d-T1`, `pseudo2d-T2`, `3d`).
    pub domain: String,
    /// Shape name (`cross`, `star`, `sphere`).
    pub shape: String,
    /// Sphericity Ψ [-].
    pub psi: f64,
    pub seed: Option<i64>,
    /// Arm length over diameter L/d [-].
    pub aspect_ratio: Option<f64>,
    pub n_particles: Option<f64>,
    /// Packing fraction φ [-].
    pub packing_fraction: Option<f64>,
    /// Mean coordination number Z [-].
    pub coordination_number: Option<f64>,
    /// Tail exponent k of Eq. 2 [-].
    pub k: Option<f64>,
    pub k_ci95: Option<[f64; 2]>,
    pub k_stderr: Option<f64>,
    pub k_mle: Option<f64>,
    pub mueth: Option<MuethParams>,
    /// "A" or "B".
    pub shape_type: Option<String>,
    pub pf_hist: Option<StoredHistogram>,
    pub pi_hist: Option<StoredHistogram>,
    /// `(r/L, G)` pairs; `None` when the run had no RDF reference particle.
    pub rdf: Option<(Vec<f64>, Vec<f64>)>,
    /// RDF reference particles (weights of the seed average).
    pub n_rdf_reference: Option<f64>,
    /// First peaks of G, `r/L` [-].
    pub rdf_peaks_over_l: Vec<f64>,
    /// Largest f and i [-].
    pub f_max: Option<f64>,
    pub i_max: Option<f64>,
    /// Force on the top wall at the measurement [N].
    pub top_wall_force_n: Option<f64>,
    pub height_over_width: Option<f64>,
    /// Largest overlap over d_p [-].
    pub max_overlap_over_d: Option<f64>,
    /// Wall-clock time of the run [s].
    pub wall_time_s: Option<f64>,
    /// Why analysis fields are null, keyed by field name.
    pub notes: BTreeMap<String, String>,
}

/// A finite number at `key`, if any.
fn num(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64).filter(|x| x.is_finite())
}

/// A string at `key`, or the spec's.
fn text(v: &Value, key: &str) -> Option<String> {
    let own = v.get(key).and_then(Value::as_str);
    let spec = v
        .get("spec")
        .and_then(|s| s.get(key))
        .and_then(Value::as_str);
    own.or(spec).map(str::to_string)
}

fn finite_vec(v: Option<&Value>) -> Option<Vec<f64>> {
    let items = v?.as_array()?;
    items
        .iter()
        .map(|x| x.as_f64().filter(|f| f.is_finite()))
        .collect()
}

fn histogram(v: Option<&Value>) -> Option<StoredHistogram> {
    let v = v?;
    let bin_centres = finite_vec(v.get("bin_centres"))?;
    let densities = finite_vec(v.get("densities"))?;
    let counts: Vec<u64> = v
        .get("counts")?
        .as_array()?
        .iter()
        .map(Value::as_u64)
        .collect::<Option<_>>()?;
    let total = v.get("total")?.as_u64()?;
    let bin_width = num(v, "bin_width").filter(|w| *w > 0.0)?;
    let n = bin_centres.len();
    (densities.len() == n && counts.len() == n).then_some(StoredHistogram {
        bin_centres,
        densities,
        counts,
        total,
        bin_width,
    })
}

fn rdf(v: Option<&Value>) -> Option<(Vec<f64>, Vec<f64>)> {
    let v = v?;
    let r = finite_vec(v.get("r_over_l"))?;
    let g = finite_vec(v.get("g"))?;
    (!r.is_empty() && r.len() == g.len()).then_some((r, g))
}

fn mueth(v: Option<&Value>) -> Option<MuethParams> {
    let v = v?;
    Some(MuethParams {
        a: num(v, "a")?,
        b: num(v, "b")?,
        beta: num(v, "beta")?,
    })
}

fn seed(v: &Value) -> Option<i64> {
    let raw = v
        .get("seed")
        .filter(|s| !s.is_null())
        .or_else(|| v.get("spec").and_then(|s| s.get("seed")))?;
    raw.as_i64().or_else(|| raw.as_u64().map(|u| u as i64))
}

fn notes(v: &Value) -> BTreeMap<String, String> {
    v.get("notes")
        .and_then(Value::as_object)
        .map(|m| {
            m.iter()
                .filter_map(|(k, x)| x.as_str().map(|s| (k.clone(), s.to_string())))
                .collect()
        })
        .unwrap_or_default()
}

impl RunRecord {
    /// Read a `result.json` value. Fails (with the reason) only when the
    /// run cannot be placed: no domain, no shape or no finite Ψ.
    pub fn from_value(v: &Value) -> Result<RunRecord, String> {
        let domain = text(v, "domain").ok_or("no domain")?;
        let shape = text(v, "shape").ok_or("no shape")?;
        // Ψ as the campaign file gives it (the spec's), not the particle
        // template's recomputed Ψ, which carries float noise
        // (0.9600000000000116 for 0.96) and would defeat `psi == 0.96`.
        let psi = v
            .get("spec")
            .and_then(|s| num(s, "psi"))
            .or_else(|| num(v, "psi"))
            .ok_or("no finite psi")?;
        let key = v
            .get("run_key")
            .or_else(|| v.get("spec_hash"))
            .and_then(Value::as_str)
            .map(str::to_string);
        let k_ci95 = finite_vec(v.get("k_ci95")).and_then(|c| match c[..] {
            [lo, hi] => Some([lo, hi]),
            _ => None,
        });
        Ok(RunRecord {
            key,
            domain,
            shape,
            psi,
            seed: seed(v),
            aspect_ratio: num(v, "aspect_ratio"),
            n_particles: num(v, "n_particles"),
            packing_fraction: num(v, "packing_fraction"),
            coordination_number: num(v, "coordination_number"),
            k: num(v, "k"),
            k_ci95,
            k_stderr: num(v, "k_stderr").filter(|s| *s > 0.0),
            k_mle: num(v, "k_mle"),
            mueth: mueth(v.get("mueth")),
            shape_type: v
                .get("shape_type")
                .and_then(Value::as_str)
                .map(str::to_string),
            pf_hist: histogram(v.get("pf_hist")),
            pi_hist: histogram(v.get("pi_hist")),
            rdf: rdf(v.get("rdf")),
            n_rdf_reference: num(v, "n_rdf_reference"),
            rdf_peaks_over_l: finite_vec(v.get("rdf_peaks_over_l")).unwrap_or_default(),
            f_max: num(v, "f_max"),
            i_max: num(v, "i_max"),
            top_wall_force_n: num(v, "top_wall_force_n"),
            height_over_width: num(v, "height_over_width"),
            max_overlap_over_d: num(v, "max_overlap_over_d"),
            wall_time_s: num(v, "wall_time_s"),
            notes: notes(v),
        })
    }
}

/// Records of all readable results, and one line per result that could
/// not be read (its position in `results` and why).
pub fn read_records(results: &[Value]) -> (Vec<RunRecord>, Vec<String>) {
    let mut records = Vec::new();
    let mut skipped = Vec::new();
    for (i, v) in results.iter().enumerate() {
        match RunRecord::from_value(v) {
            Ok(r) => records.push(r),
            Err(why) => skipped.push(format!("result #{}: {why}", i + 1)),
        }
    }
    (records, skipped)
}

/// Paper order of the domains, then any other name alphabetically.
pub fn domain_rank(domain: &str) -> (usize, String) {
    let rank = ["2d", "pseudo2d-T1", "pseudo2d-T2", "3d"]
        .iter()
        .position(|d| *d == domain)
        .unwrap_or(usize::MAX);
    (rank, domain.to_string())
}

/// Crosses, stars, spheres, then others alphabetically.
pub fn shape_rank(shape: &str) -> (usize, String) {
    let rank = ["cross", "star", "sphere"]
        .iter()
        .position(|d| *d == shape)
        .unwrap_or(usize::MAX);
    (rank, shape.to_string())
}
