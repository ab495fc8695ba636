mod common;
use common::*;
use granular_campaign::dem::material::Material;
use granular_campaign::dem::walls::Wall;
use nalgebra::{UnitQuaternion, Vector3};

fn run(
    name: &str,
    walls: Vec<Wall>,
    g: Vector3<f64>,
    pos: Vector3<f64>,
    q: UnitQuaternion<f64>,
    dt: f64,
    steps: u64,
) {
    let material = Material::paper();
    let s = star(6.0);
    let low = s
        .elements
        .iter()
        .flat_map(|e| [e.start_body, e.end_body])
        .map(|v| (q * v).y)
        .fold(f64::INFINITY, f64::min)
        - 0.5 * D;
    let mut p = particle(&s, v3(pos.x, 1e-5 - low, pos.z));
    p.orientation = q;
    let mut config = settings(material, dt);
    config.gravity = g;
    config.walls = walls;
    let mut sim = build(config, vec![p]);
    let m = sim.properties[0].mass;
    for k in 0..steps {
        sim.step().unwrap();
        if k % 2500 == 0 || k == steps - 1 {
            let f: Vector3<f64> = sim.wall_forces().iter().sum();
            let err = (f - g * m).norm() / (m * g.norm());
            let recs = sim.contact_records();
            eprintln!(
                "{name} {k} err={err:.3e} contacts={} walls={:?} ke={:.3e} pos={:?}",
                recs.len(),
                recs.iter().map(|r| r.wall.unwrap()).collect::<Vec<_>>(),
                sim.kinetic_energy(),
                sim.bodies[0].position.as_slice()
            );
        }
    }
}

#[test]
fn rest() {
    let tripod = UnitQuaternion::rotation_between(
        &Vector3::new(-1.0, -1.0, -1.0),
        &Vector3::new(0.0, -1.0, 0.0),
    )
    .unwrap();
    // x arm's lower (−x body) end: find its azimuth and rotate it to 180°.
    let t = tripod * v3(-1.0, 0.0, 0.0);
    let az = t.z.atan2(t.x);
    let spin = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), az - std::f64::consts::PI);
    let q0 = spin * tripod;
    let tt = q0 * v3(-1.0, 0.0, 0.0);
    eprintln!("lower x tip dir {tt:?}");
    let floor = plane(Vector3::zeros(), v3(0.0, 1.0, 0.0));
    for (alpha, rc, x0) in [
        (20f64, 0.02, -0.006),
        (30.0, 0.02, -0.006),
        (20.0, 0.015, -0.002),
    ] {
        let cyl = Wall::Cylinder {
            point: Vector3::zeros(),
            axis: Vector3::y(),
            radius: rc,
        };
        let a = alpha.to_radians();
        run(
            &format!("cyl{alpha}/{rc}"),
            vec![floor, cyl],
            v3(-9.81 * a.sin(), -9.81 * a.cos(), 0.0),
            v3(x0, 0.0, 0.0),
            q0,
            2e-6,
            60000,
        );
    }
}
