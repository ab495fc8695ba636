mod common;
use common::*;
use granular_campaign::dem::material::Material;
use nalgebra::Vector3;

fn energy(sim: &granular_campaign::dem::scene::Simulation) -> f64 {
    sim.kinetic_energy() + sim.potential_energy() + sim.elastic_energy()
}

#[test]
fn scan() {
    for &(dt, seed) in &[
        (2e-6, 1u64),
        (1e-6, 1),
        (5e-7, 1),
        (5e-7, 2),
        (2.5e-7, 2),
        (5e-7, 3),
    ] {
        let mut material = Material::paper();
        material.eta_n = 0.0;
        material.eta_t = 0.0;
        material.mu = 0.0;
        let st = star(4.0);
        let cr = cross(4.0);
        let l = 4.0 * D;
        let mut rng = Rng::new(seed);
        let mut parts = Vec::new();
        let pitch = 1.02 * l;
        for k in 0..8 {
            let (ix, iy, iz) = (k % 2, (k / 2) % 2, k / 4);
            let t = if k % 2 == 0 { &st } else { &cr };
            let mut p = particle(
                t,
                v3(
                    0.5 * l + 0.01 * l + ix as f64 * pitch,
                    0.5 * l + 0.01 * l + iy as f64 * pitch,
                    0.5 * l + 0.01 * l + iz as f64 * pitch,
                ),
            );
            p.orientation = rng.rotation();
            p.velocity = rng.vector(2.0);
            p.angular_velocity = rng.vector(200.0);
            parts.push(p);
        }
        let mut config = settings(material, dt);
        config.gravity = v3(0.0, -9.81, 0.0);
        let hi = v3(
            2.0 * pitch + 0.03 * l,
            2.0 * pitch + 0.03 * l,
            2.0 * pitch + 0.03 * l,
        );
        config.walls = box_walls(Vector3::zeros(), hi);
        let mut sim = build(config, parts);
        let e0 = energy(&sim);
        let k0 = sim.kinetic_energy();
        let n = (0.05 / dt) as u64;
        let mut maxdev: f64 = 0.0;
        let mut contacts = 0usize;
        let mut pc = 0usize;
        let mut par_steps = 0u64;
        let mut de_par = 0.0f64;
        let mut de_other = 0.0f64;
        let mut eprev = e0;
        for s in 0..n {
            sim.step().unwrap();
            let recs = sim.contact_records();
            let sin2 = (2.0f64).to_radians().sin();
            let mut par = false;
            for r in &recs {
                let (sa, _) = sim.particle_elements(r.i).nth(r.a).unwrap();
                let da = sa[1] - sa[0];
                if let Some(j) = r.j {
                    let (sb, _) = sim.particle_elements(j).nth(r.b.unwrap()).unwrap();
                    let db = sb[1] - sb[0];
                    if da.cross(&db).norm() < sin2 * da.norm() * db.norm() {
                        par = true;
                    }
                } else {
                    let nn = Vector3::from(r.normal);
                    if da.dot(&nn).abs() < sin2 * da.norm() {
                        par = true;
                    }
                }
            }
            let en = energy(&sim);
            if par {
                par_steps += 1;
                de_par += en - eprev;
            } else {
                de_other += en - eprev;
            }
            eprev = en;
            if s % 100 == 0 {
                let r = sim.contact_records();
                contacts += r.len();
                pc += r.iter().filter(|c| c.j.is_some()).count();
                maxdev = maxdev.max((energy(&sim) - e0).abs());
            }
        }
        let e1 = energy(&sim);
        eprintln!(
            "   par_steps={par_steps} de_par={:.3e} de_other={:.3e}",
            de_par / e0,
            de_other / e0
        );
        eprintln!(
            "dt={dt} seed={seed} E0={e0:.4e} K0={k0:.4e} drift={:.3e} maxdev={:.3e} contacts/sample={:.2} pair={:.2}",
            (e1 - e0) / e0,
            maxdev / e0,
            contacts as f64 / (n / 100) as f64,
            pc as f64 / (n / 100) as f64
        );
    }
}
