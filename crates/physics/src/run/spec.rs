//! `RunSpec`: everything that defines one DEM run of the study (docs/spec.md §4–5),
//! with the paper's defaults, validation before anything runs, and a
//! canonical hash that identifies the run.

use serde::{Deserialize, Serialize};

use crate::dem::material::Material;
use crate::dem::shape::ShapeTemplate;
use crate::geometry::ShapeKind;

pub use crate::geometry::Domain;

/// Number of particles: a count, or `auto` (docs/spec.md §5.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParticleCount {
    Auto,
    Count(u64),
}

impl Serialize for ParticleCount {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            ParticleCount::Auto => s.serialize_str("auto"),
            ParticleCount::Count(n) => s.serialize_u64(*n),
        }
    }
}

impl<'de> Deserialize<'de> for ParticleCount {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Number(i64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Number(n) if n > 0 => Ok(ParticleCount::Count(n as u64)),
            Raw::Number(n) => Err(serde::de::Error::custom(format!(
                "n = {n}: the number of particles must be positive (or \"auto\")"
            ))),
            Raw::Text(t) => t.parse().map_err(serde::de::Error::custom),
        }
    }
}

impl std::str::FromStr for ParticleCount {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "auto" {
            return Ok(ParticleCount::Auto);
        }
        match s.parse::<i64>() {
            Ok(n) if n > 0 => Ok(ParticleCount::Count(n as u64)),
            _ => Err(format!(
                "n = '{s}': give a positive number of particles or \"auto\""
            )),
        }
    }
}

/// How the settling phase ends (docs/spec.md §5.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SettleRule {
    /// At rest (kinetic energy per particle below `REST_KINETIC_ENERGY`
    /// times `m̄ g d` and unbalanced-force ratio below
    /// `REST_UNBALANCED_FORCE`), at the latest after the paper's time.
    Rest,
    /// `t_settle = 3 sqrt(2h/g)`.
    Paper,
    /// Stop once the mean displacement per step falls below the tolerance.
    EarlyStop,
}

impl std::str::FromStr for SettleRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "rest" => Ok(SettleRule::Rest),
            "paper" => Ok(SettleRule::Paper),
            "early-stop" => Ok(SettleRule::EarlyStop),
            _ => Err(format!(
                "unknown settle rule '{s}': choose rest, paper or early-stop"
            )),
        }
    }
}

/// How the domain is filled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fill {
    /// Batches inserted just above the bed (`run::pour`): every particle
    /// falls at most one slab height and lands at ≤ 2.5 m/s.
    Pour,
    /// The pour's batches, as dilute as the paper's lattice, each particle
    /// thrown down so that it reaches the bed at [`RunSpec::drop_speed_m_s`]:
    /// the stream of the paper's tall lattice, without its height
    /// (docs/spec.md §5.1).
    Drop,
    /// The paper's single lattice of all particles (Sec. II B).
    Lattice,
}

impl Fill {
    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Fill::Pour => "pour",
            Fill::Drop => "drop",
            Fill::Lattice => "lattice",
        }
    }
}

impl std::str::FromStr for Fill {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "pour" => Ok(Fill::Pour),
            "drop" => Ok(Fill::Drop),
            "lattice" => Ok(Fill::Lattice),
            _ => Err(format!("unknown fill '{s}': choose drop, pour or lattice")),
        }
    }
}

/// When the packing is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Measure {
    /// After the top force first reaches the target, the top wall holds the
    /// target by a servo until the packing is static (or a time cap).
    Equilibrium,
    /// At the first step at which the top force reaches the target (the
    /// paper's literal instant, the wall still moving).
    FirstReach,
}

impl std::str::FromStr for Measure {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "equilibrium" => Ok(Measure::Equilibrium),
            "first-reach" => Ok(Measure::FirstReach),
            _ => Err(format!(
                "unknown measure '{s}': choose equilibrium or first-reach"
            )),
        }
    }
}

/// How the top wall moves while it compresses the packing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Compression {
    /// At the compression speed while every contact of the top wall stays
    /// below [`WALL_OVERLAP_SLOW`] element diameters; slower above, in
    /// proportion, and stopped at [`WALL_OVERLAP_STOP`] (short of the
    /// simulator's guard of 0.5 d) until the packing under it rearranges.
    Limited,
    /// At the compression speed throughout (the paper's literal recipe).
    Constant,
}

impl std::str::FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "limited" => Ok(Compression::Limited),
            "constant" => Ok(Compression::Constant),
            _ => Err(format!(
                "unknown compression '{s}': choose limited or constant"
            )),
        }
    }
}

/// `compression = "limited"`: the top wall slows down once one of its
/// contacts overlaps by more than this many element diameters (twice the
/// paper's bound of 0.05 d under the load, Sec. II A) …
pub const WALL_OVERLAP_SLOW: f64 = 0.1;

/// … and stops at this overlap, a fifth short of the simulator's guard.
pub const WALL_OVERLAP_STOP: f64 = 0.4;

/// The time step: a number of seconds, or `auto` (the paper's rule
/// `dt ≤ t_col/20` for the lightest possible pair, times [`DT_SAFETY`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeStep {
    Auto,
    Seconds(f64),
}

impl Serialize for TimeStep {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            TimeStep::Auto => s.serialize_str("auto"),
            TimeStep::Seconds(dt) => s.serialize_f64(*dt),
        }
    }
}

impl<'de> Deserialize<'de> for TimeStep {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Number(f64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Number(dt) => Ok(TimeStep::Seconds(dt)),
            Raw::Text(t) => t.parse().map_err(serde::de::Error::custom),
        }
    }
}

impl std::str::FromStr for TimeStep {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "auto" {
            return Ok(TimeStep::Auto);
        }
        s.parse::<f64>()
            .map(TimeStep::Seconds)
            .map_err(|_| format!("dt = '{s}': give a time step in seconds or \"auto\""))
    }
}

/// Fraction of the paper's largest time step that `dt = "auto"` takes.
/// The paper's rule `dt ≤ t_col/20` counts the translational mass of the
/// lightest pair; a contact at the tip of a long arm also turns the
/// particle, which lowers its effective mass by up to a factor of about
/// 5.5 for stars (`1/m_eff = 1/m + (r × n)²/I`, tip at `L/2`,
/// `I ≈ m L²/18`) and shortens the collision by `√5.5 ≈ 2.3`. With the
/// contact spring `k_n/2` (a real collision lasts `√2 t_col`), 0.8 still
/// resolves the shortest collision with `20 √2 / (0.8 · 2.3) ≈ 15` steps
/// (docs/physics.md, "Time step").
pub const DT_SAFETY: f64 = 0.8;

/// Speed below which the early-stop rule's default tolerance calls the bed
/// at rest, in units of `sqrt(g d)` [-]: the tolerance is this speed times
/// `dt` (mean displacement per step).
pub const EARLY_STOP_REST_SPEED: f64 = 0.01;

/// The rest rule: kinetic energy per free particle below this fraction of
/// `m̄ g d` (an rms speed of `sqrt(2 · 1e-3 g d)`, 1 cm/s for d = 5 mm).
/// It cannot be much lower: the walls are frictionless, so a particle
/// sliding or spinning on the bottom wall keeps its kinetic energy (a
/// 40-star bed plateaued at 4.4e-4 m̄gd with an unbalanced force of 2e-4).
pub const REST_KINETIC_ENERGY: f64 = 1e-3;

/// The rest rule: unbalanced-force ratio below this value (half Yade's
/// usual 0.01: in a settling bed the ratio passes 0.01 while particles
/// still move, measured 0.009 at 1e-3 m̄gd, 0.001 a few ms later).
pub const REST_UNBALANCED_FORCE: f64 = 0.005;

pub use crate::dem::material::GRAVITY;

/// One run of the study. Every field has the paper's default except the
/// domain, Ψ and seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub domain: Domain,
    /// Particle shape; `None` means the domain's default (cross in 2D,
    /// star elsewhere).
    #[serde(default)]
    pub shape: Option<ShapeKind>,
    /// Sphericity Ψ (1 for spheres).
    pub psi: f64,
    /// Seed of every random draw of the run.
    pub seed: u64,
    #[serde(default = "auto")]
    pub n: ParticleCount,
    #[serde(default)]
    pub material: Material,
    /// How the domain is filled (default: the drop).
    #[serde(default = "drop_fill")]
    pub fill: Fill,
    /// Drop fill: the speed at which each particle reaches the bed [m/s];
    /// `None` means [`DROP_SPEED`] (only with `fill = "drop"`, and absent
    /// from the canonical form otherwise, so that the keys of pour and
    /// lattice runs are those they had before the drop fill existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drop_speed_m_s: Option<f64>,
    /// Pour and drop fills: particles deeper than this many largest
    /// particle lengths `(1 + p) L` below the bed top, and nearly at rest,
    /// are held fixed while the next batches land, and all are released
    /// when the fill ends; 0 keeps every particle free (`run::fill`).
    /// `None` means 0 for the drop, whose impacts must reach the deep bed
    /// as the lattice's do (docs/physics.md, "Drop fill"), and 3 otherwise.
    #[serde(default)]
    pub freeze_depth: Option<f64>,
    /// Time step [s], or `auto`.
    #[serde(default = "auto_dt")]
    pub dt: TimeStep,
    /// Half-width p of the uniform size-factor distribution `[1 − p, 1 + p]`;
    /// `None` means docs/spec.md §2's table.
    #[serde(default)]
    pub polydispersity: Option<f64>,
    #[serde(default = "rest_settle")]
    pub settle: SettleRule,
    /// Early-stop tolerance: mean displacement per step [m]; `None` means
    /// [`EARLY_STOP_REST_SPEED`] `· sqrt(g d) · dt`.
    #[serde(default)]
    pub settle_tolerance: Option<f64>,
    /// Speed of the top wall [m/s].
    #[serde(default = "compression_speed")]
    pub compression_speed: f64,
    /// How the top wall's speed is set while it compresses.
    #[serde(default = "limited")]
    pub compression: Compression,
    /// Force on the top wall that ends the compression [N].
    #[serde(default = "target_force")]
    pub target_force: f64,
    /// Time to hold the wall after reaching the target [s] (first-reach
    /// measurement only).
    #[serde(default)]
    pub hold_time: f64,
    /// When the packing is measured.
    #[serde(default = "equilibrium")]
    pub measure: Measure,
    /// Longest servo-controlled relaxation of the equilibrium measurement
    /// [s]; a run that reaches it is measured there and says so.
    #[serde(default = "equilibrium_cap")]
    pub equilibrium_cap: f64,
    /// Box width or cylinder diameter over the nominal length L; `None`
    /// means 30 (boxes) or 10 (cylinder).
    #[serde(default)]
    pub width_over_length: Option<f64>,
}

fn auto() -> ParticleCount {
    ParticleCount::Auto
}
fn drop_fill() -> Fill {
    Fill::Drop
}

/// The drop fill's default impact speed [m/s] (docs/physics.md, "Drop
/// fill"): about the mean speed at which the paper's lattice reaches the
/// bed where that lattice runs (two thirds of its largest, 6–7 m/s), and
/// with the lattice's stream density the speed that gave its packing
/// fraction within 0.006 at 3D Ψ = 0.86 and 0.702.
pub const DROP_SPEED: f64 = 4.0;

/// A drop speed whose head-on impact overlap (of the heaviest pair) reaches
/// this many element diameters is refused: the simulator's guard stops a run
/// at 0.5 d.
pub const DROP_OVERLAP_LIMIT: f64 = 0.4;
/// The pour's default freeze depth [largest particle lengths]
/// (docs/physics.md, "Freezing the deep bed").
pub const POUR_FREEZE_DEPTH: f64 = 3.0;
fn auto_dt() -> TimeStep {
    TimeStep::Auto
}
fn limited() -> Compression {
    Compression::Limited
}
fn rest_settle() -> SettleRule {
    SettleRule::Rest
}
fn equilibrium() -> Measure {
    Measure::Equilibrium
}
fn equilibrium_cap() -> f64 {
    0.5
}
/// The paper's time step [s] (Table I).
pub const PAPER_DT: f64 = 2e-6;
fn compression_speed() -> f64 {
    0.25
}
/// The paper's load on the top wall [N] (Sec. II B), on its domains'
/// widths ([`Domain::default_width_over_length`]).
pub const PAPER_TARGET_FORCE: f64 = 500.0;

fn target_force() -> f64 {
    PAPER_TARGET_FORCE
}

impl RunSpec {
    /// A spec with this tool's defaults: the paper's parameters and
    /// domains, filled by the drop (dilute batches as dense as the paper's
    /// lattice, reaching the bed at [`DROP_SPEED`], every particle free),
    /// with the automatic time step, settled to rest and measured at
    /// equilibrium.
    pub fn paper(domain: Domain, psi: f64, seed: u64) -> Self {
        RunSpec {
            domain,
            shape: None,
            psi,
            seed,
            n: ParticleCount::Auto,
            material: Material::paper(),
            fill: Fill::Drop,
            drop_speed_m_s: None,
            freeze_depth: None,
            dt: TimeStep::Auto,
            polydispersity: None,
            settle: SettleRule::Rest,
            settle_tolerance: None,
            compression_speed: compression_speed(),
            compression: Compression::Limited,
            target_force: target_force(),
            hold_time: 0.0,
            measure: Measure::Equilibrium,
            equilibrium_cap: equilibrium_cap(),
            width_over_length: None,
        }
    }

    /// The paper's literal protocol: one lattice, dt = 2e-6 s, settling for
    /// `3 sqrt(2h/g)`, compressed at a constant speed, measured at the first
    /// step with the target force.
    pub fn paper_literal(domain: Domain, psi: f64, seed: u64) -> Self {
        RunSpec {
            fill: Fill::Lattice,
            compression: Compression::Constant,
            dt: TimeStep::Seconds(PAPER_DT),
            settle: SettleRule::Paper,
            measure: Measure::FirstReach,
            ..RunSpec::paper(domain, psi, seed)
        }
    }

    /// The time step [s], `auto` resolved (NaN when Ψ is out of reach).
    pub fn time_step(&self) -> f64 {
        match self.dt {
            TimeStep::Seconds(dt) => dt,
            TimeStep::Auto => self
                .template()
                .map(|t| DT_SAFETY * self.largest_time_step(&t))
                .unwrap_or(f64::NAN),
        }
    }

    /// The paper's limit `t_col/20` for the lightest possible pair (two
    /// particles of size factor `1 − p`, `m_ij = m/2`) [s].
    pub fn largest_time_step(&self, t: &ShapeTemplate) -> f64 {
        let lightest = t.mass(self.material.density, 1.0 - self.polydispersity());
        self.material.collision_time(0.5 * lightest) / 20.0
    }

    /// The freeze depth [largest particle lengths], default applied: 0 for
    /// the drop, 3 otherwise (the lattice has no batches and ignores it; its
    /// 3 keeps the run keys lattice runs always had).
    pub fn freeze_depth(&self) -> f64 {
        self.freeze_depth.unwrap_or(match self.fill {
            Fill::Drop => 0.0,
            Fill::Pour | Fill::Lattice => POUR_FREEZE_DEPTH,
        })
    }

    /// The drop fill's impact speed [m/s], default applied (`None` for the
    /// other fills).
    pub fn drop_speed(&self) -> Option<f64> {
        (self.fill == Fill::Drop).then(|| self.drop_speed_m_s.unwrap_or(DROP_SPEED))
    }

    /// Largest overlap of a head-on impact at `speed` [m]: the pair's
    /// spring `k_n/2` takes the kinetic energy `½ m_ij v²`, so
    /// `δ = v sqrt(m_ij / (k_n/2))` (damping only lowers it), for the
    /// heaviest pair (two particles of size factor `1 + p`, `m_ij = m/2`).
    pub fn impact_overlap(&self, t: &ShapeTemplate, speed: f64) -> f64 {
        let m = t.mass(self.material.density, 1.0 + self.polydispersity());
        speed * (0.5 * m / (0.5 * self.material.kn)).sqrt()
    }

    /// The early-stop tolerance [m per step], default applied.
    pub fn settle_tolerance(&self) -> f64 {
        self.settle_tolerance.unwrap_or_else(|| {
            EARLY_STOP_REST_SPEED * (GRAVITY * self.material.diameter).sqrt() * self.time_step()
        })
    }

    /// The shape, defaults applied.
    pub fn shape(&self) -> ShapeKind {
        self.shape.unwrap_or(self.domain.default_shape())
    }

    /// The size-factor half-width p, defaults applied (docs/spec.md §2 table).
    pub fn polydispersity(&self) -> f64 {
        self.polydispersity
            .unwrap_or_else(|| default_polydispersity(self.domain, self.shape(), self.psi))
    }

    /// Box width or cylinder diameter over L, defaults applied.
    pub fn width_over_length(&self) -> f64 {
        self.width_over_length
            .unwrap_or(self.domain.default_width_over_length())
    }

    /// The spec with every default written out: the form that is hashed and
    /// echoed in `result.json`.
    pub fn resolved(&self) -> RunSpec {
        let dt = self.time_step();
        RunSpec {
            shape: Some(self.shape()),
            polydispersity: Some(self.polydispersity()),
            width_over_length: Some(self.width_over_length()),
            dt: if dt.is_finite() {
                TimeStep::Seconds(dt)
            } else {
                self.dt
            },
            settle_tolerance: Some(self.settle_tolerance()).filter(|t| t.is_finite()),
            drop_speed_m_s: self.drop_speed(),
            freeze_depth: Some(self.freeze_depth()),
            ..self.clone()
        }
    }

    /// Canonical bytes: JSON of the resolved spec (fields in declaration
    /// order, floats in shortest round-trip form).
    pub fn canonical_json(&self) -> Vec<u8> {
        // Serialising plain data to JSON cannot fail.
        serde_json::to_vec(&self.resolved()).expect("RunSpec serialises")
    }

    /// The particle template at size factor 1.
    pub fn template(&self) -> Result<ShapeTemplate, String> {
        let kind = self.shape();
        let d = self.material.diameter;
        if kind == ShapeKind::Sphere {
            if (self.psi - 1.0).abs() > 1e-12 {
                return Err(format!(
                    "psi = {} is impossible for spheres: use psi = 1",
                    self.psi
                ));
            }
            return ShapeTemplate::from_aspect_ratio(kind, 1.0, d).map_err(|e| e.to_string());
        }
        ShapeTemplate::from_sphericity(kind, self.psi, d).map_err(|e| format!("psi: {e}"))
    }

    /// Every reason this spec cannot run, with the numbers (empty if it
    /// can). Nothing is simulated before this passes.
    pub fn problems(&self) -> Vec<String> {
        let mut out: Vec<String> = self.material.problems();
        if self.domain == Domain::TwoD && self.shape() == ShapeKind::Star {
            out.push(
                "shape = star cannot move in the planar 2d domain: use cross or sphere".into(),
            );
        }
        let template = match self.template() {
            Ok(t) => Some(t),
            Err(e) => {
                out.push(e);
                None
            }
        };
        let p = self.polydispersity();
        if !(p.is_finite() && (0.0..1.0).contains(&p)) {
            out.push(format!("polydispersity = {p} must lie in [0, 1)"));
        }
        if let TimeStep::Seconds(dt) = self.dt {
            positive(&mut out, "dt", dt, "s");
        }
        positive(&mut out, "compression_speed", self.compression_speed, "m/s");
        positive(&mut out, "target_force", self.target_force, "N");
        if let Some(tolerance) = self.settle_tolerance {
            positive(&mut out, "settle_tolerance", tolerance, "m");
        }
        if !(self.hold_time.is_finite() && self.hold_time >= 0.0) {
            out.push(format!("hold_time = {} s must be ≥ 0", self.hold_time));
        }
        if self.hold_time > 0.0 && self.measure == Measure::Equilibrium {
            out.push(format!(
                "hold_time = {} s applies to measure = \"first-reach\" only: the equilibrium measurement holds the load by a servo until the packing is static; set measure = \"first-reach\" or drop hold_time",
                self.hold_time
            ));
        }
        positive(&mut out, "equilibrium_cap", self.equilibrium_cap, "s");
        if let Some(v) = self.drop_speed_m_s {
            if self.fill != Fill::Drop {
                out.push(format!(
                    "drop_speed_m_s = {v} applies to fill = \"drop\" only (this run's fill is \"{}\"): set fill = \"drop\" or drop drop_speed_m_s",
                    self.fill.name()
                ));
            } else {
                positive(&mut out, "drop_speed_m_s", v, "m/s");
            }
        }
        let freeze_depth = self.freeze_depth();
        if !(freeze_depth.is_finite() && freeze_depth >= 0.0) {
            out.push(format!(
                "freeze_depth = {freeze_depth} must be ≥ 0 (largest particle lengths below the bed top; 0 keeps every particle free)"
            ));
        }
        let w = self.width_over_length();
        positive(&mut out, "width_over_length", w, "");
        if let (Some(t), true) = (template, out.is_empty()) {
            out.extend(self.size_problems(&t, p, w));
        }
        out
    }

    /// Domain too narrow for the largest particle; time step too large.
    fn size_problems(&self, t: &ShapeTemplate, p: f64, w: f64) -> Vec<String> {
        let mut out = Vec::new();
        let largest = (1.0 + p) * t.length();
        let width = w * t.length();
        if width <= largest {
            out.push(format!(
                "the domain ({} = {w} L = {width:.4e} m) is not wider than the largest particle ((1 + p) L = {largest:.4e} m): raise width_over_length above {:.3}",
                if self.domain == Domain::ThreeD { "diameter" } else { "width" },
                1.0 + p
            ));
        }
        if let Some(v) = self.drop_speed().filter(|v| v.is_finite() && *v > 0.0) {
            let overlap = self.impact_overlap(t, v) / self.material.diameter;
            if overlap >= DROP_OVERLAP_LIMIT {
                let fastest = v * DROP_OVERLAP_LIMIT / overlap;
                out.push(format!(
                    "drop_speed_m_s = {v} m/s: a head-on impact of the heaviest pair overlaps by {overlap:.2} d, at or beyond {DROP_OVERLAP_LIMIT} d (the simulator stops a run at 0.5 d): use drop_speed_m_s below {fastest:.1}"
                ));
            }
        }
        let lightest = t.mass(self.material.density, 1.0 - p);
        let m_ij = 0.5 * lightest;
        let limit = self.largest_time_step(t);
        if let TimeStep::Seconds(dt) = self.dt
            && dt > limit
        {
            out.push(format!(
                "dt = {dt:.3e} s exceeds t_col/20 = {limit:.3e} s for the lightest pair (m_ij = {m_ij:.3e} kg, size factor {:.2}): use dt ≤ {limit:.3e} s or dt = \"auto\"",
                1.0 - p
            ));
        }
        out
    }
}

fn positive(out: &mut Vec<String>, name: &str, value: f64, unit: &str) {
    if !(value.is_finite() && value > 0.0) {
        out.push(format!("{name} = {value} {unit} must be positive").replace("  ", " "));
    }
}

/// docs/spec.md §2's polydispersity table.
pub fn default_polydispersity(domain: Domain, shape: ShapeKind, psi: f64) -> f64 {
    match (shape, domain) {
        (ShapeKind::Sphere, _) => 0.20,
        (_, Domain::TwoD) if psi > 0.88 => 0.30,
        (_, Domain::TwoD) if psi > 0.75 => 0.15,
        (_, Domain::TwoD) => 0.0,
        (_, _) if psi > 0.86 => 0.20,
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_with_only_the_essentials_gets_paper_defaults() {
        let spec: RunSpec = toml::from_str("domain = \"3d\"\npsi = 0.53\nseed = 1\n").unwrap();
        assert_eq!(spec, RunSpec::paper(Domain::ThreeD, 0.53, 1));
        assert_eq!(spec.fill, Fill::Drop);
        assert_eq!(spec.measure, Measure::Equilibrium);
        assert_eq!(spec.shape(), ShapeKind::Star);
        assert_eq!(spec.width_over_length(), 10.0);
        assert!(spec.problems().is_empty(), "{:?}", spec.problems());
    }

    #[test]
    fn polydispersity_follows_the_spec_table() {
        assert_eq!(
            default_polydispersity(Domain::TwoD, ShapeKind::Cross, 0.995),
            0.30
        );
        assert_eq!(
            default_polydispersity(Domain::TwoD, ShapeKind::Cross, 0.754),
            0.15
        );
        assert_eq!(
            default_polydispersity(Domain::TwoD, ShapeKind::Cross, 0.585),
            0.0
        );
        assert_eq!(
            default_polydispersity(Domain::ThreeD, ShapeKind::Star, 0.995),
            0.20
        );
        assert_eq!(
            default_polydispersity(Domain::Pseudo2dT1, ShapeKind::Star, 0.86),
            0.0
        );
        assert_eq!(
            default_polydispersity(Domain::ThreeD, ShapeKind::Sphere, 1.0),
            0.20
        );
    }

    #[test]
    fn canonical_json_resolves_defaults() {
        let a = RunSpec::paper(Domain::TwoD, 0.585, 3);
        let mut b = a.clone();
        b.shape = Some(ShapeKind::Cross);
        b.width_over_length = Some(30.0);
        assert_eq!(a.canonical_json(), b.canonical_json());
        b.seed = 4;
        assert_ne!(a.canonical_json(), b.canonical_json());
    }

    #[test]
    fn the_drop_speed_is_part_of_drop_runs_only() {
        // Pour and lattice specs keep the canonical form (and so the run
        // keys) they had before the drop fill existed.
        let mut pour = RunSpec::paper(Domain::ThreeD, 0.702, 1);
        pour.fill = Fill::Pour;
        let text = String::from_utf8(pour.canonical_json()).unwrap();
        assert!(!text.contains("drop_speed"), "{text}");
        let mut drop = pour.clone();
        drop.fill = Fill::Drop;
        assert_eq!(drop.resolved().drop_speed_m_s, Some(DROP_SPEED));
        let mut faster = drop.clone();
        faster.drop_speed_m_s = Some(6.0);
        assert_ne!(drop.canonical_json(), faster.canonical_json());
        assert!(drop.problems().is_empty(), "{:?}", drop.problems());
        // A drop speed without the drop fill is a mistake, not a no-op.
        let mut stray = pour.clone();
        stray.drop_speed_m_s = Some(4.0);
        let problems = stray.problems().join("; ");
        assert!(problems.contains("fill = \"drop\" only"), "{problems}");
    }

    #[test]
    fn the_drop_fill_keeps_every_particle_free_by_default_and_other_keys_stay() {
        let mut pour = RunSpec::paper(Domain::TwoD, 0.754, 1);
        pour.fill = Fill::Pour;
        let literal = RunSpec::paper_literal(Domain::TwoD, 0.754, 1);
        // The canonical forms of pour and lattice runs still carry the
        // freeze depth of 3 they had as a plain number.
        for spec in [&pour, &literal] {
            let text = String::from_utf8(spec.canonical_json()).unwrap();
            assert!(text.contains("\"freeze_depth\":3.0"), "{text}");
        }
        let mut drop = pour.clone();
        drop.fill = Fill::Drop;
        assert_eq!(drop.freeze_depth(), 0.0);
        let mut explicit = drop.clone();
        explicit.freeze_depth = Some(0.0);
        assert_eq!(drop.canonical_json(), explicit.canonical_json());
        explicit.freeze_depth = Some(3.0);
        assert_ne!(drop.canonical_json(), explicit.canonical_json());
    }

    #[test]
    fn a_drop_speed_that_reaches_the_overlap_guard_is_refused() {
        // δ = v sqrt(m_ij / (k_n/2)) for the heaviest pair: the speed of
        // 0.4 d is v = 0.4 d / sqrt(m_ij / (k_n/2)); just above it is refused.
        let mut spec = RunSpec::paper(Domain::ThreeD, 0.419, 1);
        spec.fill = Fill::Drop;
        let t = spec.template().unwrap();
        let d = spec.material.diameter;
        let limit = DROP_OVERLAP_LIMIT * d / spec.impact_overlap(&t, 1.0);
        spec.drop_speed_m_s = Some(0.99 * limit);
        assert!(spec.problems().is_empty(), "{:?}", spec.problems());
        spec.drop_speed_m_s = Some(1.01 * limit);
        let problems = spec.problems().join("; ");
        assert!(problems.contains("use drop_speed_m_s below"), "{problems}");
        spec.drop_speed_m_s = Some(-1.0);
        assert!(spec.problems().join("; ").contains("must be positive"));
    }

    #[test]
    fn n_parses_auto_and_refuses_non_positive() {
        assert!(
            toml::from_str::<RunSpec>("domain = \"2d\"\npsi = 0.6\nseed = 1\nn = 0\n").is_err()
        );
        let s: RunSpec =
            toml::from_str("domain = \"2d\"\npsi = 0.6\nseed = 1\nn = \"auto\"\n").unwrap();
        assert_eq!(s.n, ParticleCount::Auto);
        let s: RunSpec = toml::from_str("domain = \"2d\"\npsi = 0.6\nseed = 1\nn = 40\n").unwrap();
        assert_eq!(s.n, ParticleCount::Count(40));
    }
}
