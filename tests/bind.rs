//! Bind Character core (#15): a cylinder mesh on the synthetic leg whose
//! vertices include the markers' rest positions follows the core's marker
//! reconstruction at every frame (exact keys); compressed keys stay within
//! their residual; no vertex exceeds the far-field bound. Each on the
//! per-segment rig and on the whole-body rig (`fit_body(method="body")`:
//! the bones as segments, `rig_build::body_soft`), whose reconstruction is
//! the rigid body plus its soft tissue.

use nalgebra::Vector3;
use quadrig::bind::{bind, deformation_at, BindOptions, Bound};
use quadrig::body::{fit_body_with, Body, BodyOptions, JointTypes, SegmentSpec};
use quadrig::rig::Rig;
use quadrig::rig_build::build_rig;
use quadrig::synth::chain::ChainKind;
use quadrig::Error;

#[path = "common/body_chain.rs"]
mod body_chain;

const REST: usize = 37;

fn leg() -> (Body, Rig, f64) {
    chain(ChainKind::Leg)
}

/// The leg fitted as one skeleton: its bones as segments and the body rig
/// with its soft-tissue keys.
fn body_leg() -> (Body, Rig, f64, quadrig::kinematic::ArticulatedFit) {
    let c = body_chain::soft_chain(ChainKind::Leg);
    let sk = body_chain::fit_chain(&c, true);
    let rig = quadrig::rig_build::build_body_rig(&sk.fit, "leg", 100.0, 0.001).unwrap();
    let size = body_chain::capture_size(&c.positions);
    (
        quadrig::rig_build::body_soft::bone_body(&sk.fit),
        rig,
        size,
        sk.fit,
    )
}

/// The leg on both rigs: (name, body, rig, capture size).
fn both_legs() -> Vec<(&'static str, Body, Rig, f64)> {
    let (b, r, s) = leg();
    let (bb, br, bs, _) = body_leg();
    vec![("segments", b, r, s), ("body", bb, br, bs)]
}

fn chain(kind: ChainKind) -> (Body, Rig, f64) {
    let c = body_chain::soft_chain(kind);
    let body = fit_body_with(
        &c.positions,
        &c.labels,
        SegmentSpec::Prefix,
        None,
        JointTypes::Auto,
        &BodyOptions::default(),
    )
    .unwrap();
    let rig = build_rig(&body, "leg", 100.0, 0.001).unwrap();
    // Capture size: diagonal of the box of every visible sample.
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for f in 0..c.positions.frames() {
        for p in 0..c.positions.markers() {
            if let Some(x) = c.positions.get(f, p) {
                lo = lo.inf(&x);
                hi = hi.sup(&x);
            }
        }
    }
    (body, rig, (hi - lo).norm())
}

/// Per segment a cylinder around its markers (local frame: along the box's
/// longest side, 2× its length, radius 1.5× the markers' largest distance
/// from the axis) plus the rest-shape markers themselves, all in world
/// coordinates at `REST`, weighted 100 % to the segment. Returns vertices,
/// weights (V × S) and, per segment, the index of its first marker vertex.
fn cylinder_mesh(body: &Body) -> (Vec<Vector3<f64>>, Vec<f64>, Vec<usize>) {
    let ns = body.segments.len();
    let mut verts = Vec::new();
    let mut weights = Vec::new();
    let mut first = Vec::new();
    for (s, (_, fit)) in body.segments.iter().enumerate() {
        let lo = fit
            .rest_shape
            .iter()
            .fold(Vector3::repeat(f64::INFINITY), |a, p| a.inf(p));
        let hi = fit
            .rest_shape
            .iter()
            .fold(Vector3::repeat(f64::NEG_INFINITY), |a, p| a.sup(p));
        let ax = (hi - lo).imax();
        let (u, w) = ((ax + 1) % 3, (ax + 2) % 3);
        let centre = (lo + hi) / 2.0;
        let len = hi[ax] - lo[ax];
        let radius = 1.5
            * fit
                .rest_shape
                .iter()
                .map(|p| ((p[u] - centre[u]).powi(2) + (p[w] - centre[w]).powi(2)).sqrt())
                .fold(0.0, f64::max);
        let mut local = Vec::new();
        for ring in 0..=16 {
            for k in 0..24 {
                let t = std::f64::consts::TAU * k as f64 / 24.0;
                let mut p = centre;
                p[ax] += len * (ring as f64 / 16.0 - 0.5) * 2.0;
                p[u] += radius * t.cos();
                p[w] += radius * t.sin();
                local.push(p);
            }
        }
        first.push(verts.len() + local.len());
        local.extend(fit.rest_shape.iter().copied());
        for x in &local {
            verts.push(fit.motion.apply(REST, x));
            let mut row = vec![0.0; ns];
            row[s] = 1.0;
            weights.extend(row);
        }
    }
    (verts, weights, first)
}

fn exact() -> BindOptions {
    BindOptions {
        compress: false,
        ..Default::default()
    }
}

#[test]
fn marker_vertices_follow_the_reconstruction_at_every_frame() {
    for (method, body, rig, size) in both_legs() {
        marker_vertices_follow(method, &body, &rig, size);
    }
    // The body rig's reconstruction is the body model's (rigid body plus
    // soft tissue, from `kinematic::soft` directly), not only the adapter's.
    let (body, rig, size, fit) = body_leg();
    let (verts, weights, first) = cylinder_mesh(&body);
    let b = bind(&body, &rig, &verts, &weights, REST, &exact(), &|_| true).unwrap();
    let mut worst: f64 = 0.0;
    for i in 0..body.frames() {
        let got = b.evaluate(i);
        let want = quadrig::rig_build::body_soft::reconstruction(&fit, i);
        for (s, labels) in body.markers.iter().enumerate() {
            for (j, l) in labels.iter().enumerate() {
                let k = fit.markers.iter().position(|m| &m.label == l).unwrap();
                worst = worst.max((got[first[s] + j] - want[k]).norm() / size);
            }
        }
    }
    println!("body rig: marker vertices vs the body model: {worst:.3e} of the capture size");
    assert!(worst < 1e-4, "{worst}");
}

fn marker_vertices_follow(method: &str, body: &Body, rig: &Rig, size: f64) {
    let (body, rig) = (body.clone(), rig.clone());
    let (verts, weights, first) = cylinder_mesh(&body);
    let b = bind(&body, &rig, &verts, &weights, REST, &exact(), &|_| true).unwrap();
    assert_eq!(b.key_count(), 18 * body.segments.len());
    let mut worst: f64 = 0.0;
    for i in 0..body.frames() {
        let got = b.evaluate(i);
        for (s, (_, fit)) in body.segments.iter().enumerate() {
            for j in 0..fit.rest_shape.len() {
                let want = fit.reconstruct(i, j);
                worst = worst.max((got[first[s] + j] - want).norm() / size);
            }
        }
    }
    println!(
        "{method}: marker vertices vs reconstruction: {worst:.3e} of the capture size {size:.0} mm"
    );
    assert!(worst < 1e-4, "{worst}");
    // The model really deforms: the markers move off their rigid positions.
    let rigid_gap = body.segments.iter().enumerate().map(|(s, (_, fit))| {
        (0..body.frames())
            .map(|i| (b.evaluate(i)[first[s]] - fit.motion.apply(i, &fit.rest_shape[0])).norm())
            .fold(0.0, f64::max)
    });
    assert!(rigid_gap.fold(0.0, f64::max) > 1.0);
}

#[test]
fn basis_skins_back_to_the_vertices_at_the_rest_frame() {
    let (body, rig, size) = leg();
    let (verts, mut weights, _) = cylinder_mesh(&body);
    // Blend a few vertices across two segments.
    let ns = body.segments.len();
    for v in (0..verts.len()).step_by(7) {
        let row = &mut weights[v * ns..(v + 1) * ns];
        let s = row.iter().position(|&w| w == 1.0).unwrap();
        row[s] = 0.6;
        row[(s + 1) % ns] = 0.4;
    }
    let b = bind(&body, &rig, &verts, &weights, REST, &exact(), &|_| true).unwrap();
    let d = b.displacement(REST);
    let bones: Vec<usize> = b.segments.iter().map(|s| s.bone).collect();
    for (v, p) in verts.iter().enumerate() {
        // LBS of the basis alone (no keys) at the rest frame.
        let mut q = Vector3::zeros();
        for &(s, w) in &b.influences[v] {
            let bone = &rig.bones[bones[s]];
            let a = bone.pose[REST] * bone.rest.inverse();
            q += (a * nalgebra::Point3::from(b.basis[v])).coords * w;
        }
        assert!((q - p).norm() < 1e-9 * size, "vertex {v}");
    }
    // evaluate = LBS of basis + displacement.
    let e = b.evaluate(REST);
    let wd = b.world_displacement(REST);
    for v in 0..verts.len() {
        assert!((e[v] - verts[v] - wd[v]).norm() < 1e-9 * size);
        let _ = d[v];
    }
}

/// ‖X − X_n‖² / ‖X‖² of one segment's region over the take.
fn left_out(exact: &Bound, comp: &Bound) -> Vec<f64> {
    (0..exact.segments.len())
        .map(|s| {
            let (mut num, mut den) = (0.0, 0.0);
            for i in 0..exact.frames {
                let dx = exact.segments[s].values.row(i) * &exact.segments[s].offsets;
                let dc = comp.segments[s].values.row(i) * &comp.segments[s].offsets;
                num += (&dx - &dc).norm_squared();
                den += dx.norm_squared();
            }
            num / den
        })
        .collect()
}

#[test]
fn compressed_keys_stay_within_their_residual() {
    for (method, body, rig, _) in both_legs() {
        println!("{method}:");
        compressed_within_residual(&body, &rig);
    }
}

fn compressed_within_residual(body: &Body, rig: &Rig) {
    let (body, rig) = (body.clone(), rig.clone());
    let (verts, weights, _) = cylinder_mesh(&body);
    let ex = bind(&body, &rig, &verts, &weights, REST, &exact(), &|_| true).unwrap();
    for energy in [0.9, 0.99, 0.999] {
        let opts = BindOptions {
            energy,
            ..Default::default()
        };
        let c = bind(&body, &rig, &verts, &weights, REST, &opts, &|_| true).unwrap();
        let left = left_out(&ex, &c);
        for (s, seg) in c.segments.iter().enumerate() {
            println!(
                "energy {energy}: {} keeps {} keys, residual {:.2e} (measured {:.2e})",
                seg.name,
                seg.key_names.len(),
                seg.residual,
                left[s]
            );
            assert!(seg.residual <= 1.0 - energy + 1e-12);
            assert!(
                (left[s] - seg.residual).abs() < 1e-9,
                "{} {}",
                left[s],
                seg.residual
            );
            assert!(seg.key_names.len() < 18);
            assert!(seg
                .key_names
                .iter()
                .all(|n| n.starts_with(&format!("{}:pc", seg.name))));
        }
    }
}

#[test]
fn no_vertex_exceeds_the_far_field_bound() {
    for (method, body, rig, _) in both_legs() {
        print!("{method}: ");
        far_field_bound(&body, &rig);
    }
}

fn far_field_bound(body: &Body, rig: &Rig) {
    let (body, rig) = (body.clone(), rig.clone());
    let (verts, weights, _) = cylinder_mesh(&body);
    let ns = body.segments.len();
    let bound_of = |b: &Bound, v: usize| {
        b.influences[v]
            .iter()
            .map(|&(s, _)| b.segments[s].limit)
            .fold(0.0, f64::max)
    };
    let on = bind(&body, &rig, &verts, &weights, REST, &exact(), &|_| true).unwrap();
    let off = bind(
        &body,
        &rig,
        &verts,
        &weights,
        REST,
        &BindOptions {
            attenuate: false,
            ..exact()
        },
        &|_| true,
    )
    .unwrap();
    let (m_on, m_off) = (on.max_displacement(), off.max_displacement());
    let mut worst_on: f64 = 0.0;
    let mut worst_off: f64 = 0.0;
    for v in 0..verts.len() {
        let l = bound_of(&on, v);
        worst_on = worst_on.max(m_on[v] / l);
        worst_off = worst_off.max(m_off[v] / l);
        assert!(m_on[v] <= l * (1.0 + 1e-9), "vertex {v}: {} > {l}", m_on[v]);
    }
    // max_displacement is the largest norm of `displacement` over frames.
    for i in (0..on.frames).step_by(17) {
        for (v, d) in on.displacement(i).iter().enumerate() {
            assert!(d.norm() <= m_on[v] * (1.0 + 1e-9) + 1e-12);
        }
    }
    let limits: Vec<f64> = on.segments.iter().map(|s| s.limit).collect();
    println!(
        "far field: largest displacement / bound {worst_on:.3} attenuated, {worst_off:.3} not; limits {limits:?} ({ns} segments)"
    );
    assert!(
        worst_off > 1.5,
        "the cylinder should reach the far field: {worst_off}"
    );
    assert!(limits.iter().all(|&l| l > 0.0));
    assert!(limits.iter().fold(0.0f64, |a, &l| a.max(l)) > 1.0);
}

#[test]
fn deformation_at_markers_is_the_model_displacement() {
    for (_, body, rig, size) in both_legs() {
        deformation_at_markers(&body, &rig, size);
    }
}

fn deformation_at_markers(body: &Body, rig: &Rig, size: f64) {
    let (body, rig) = (body.clone(), rig.clone());
    let ns = body.segments.len();
    let (_, fit) = &body.segments[1];
    let pts: Vec<Vector3<f64>> = fit
        .rest_shape
        .iter()
        .map(|x| fit.motion.apply(REST, x))
        .collect();
    let mut w = vec![0.0; pts.len() * ns];
    for p in 0..pts.len() {
        w[p * ns + 1] = 1.0;
    }
    let frames = [0, 50, 199];
    let d = deformation_at(&body, &rig, &pts, &w, REST, &frames, true).unwrap();
    for (n, &i) in frames.iter().enumerate() {
        for j in 0..pts.len() {
            let want = fit.reconstruct(i, j) - fit.motion.apply(i, &fit.rest_shape[j]);
            assert!((d[n * pts.len() + j] - want).norm() < 1e-9 * size);
        }
    }
}

#[test]
fn bad_input_names_the_argument() {
    let (body, rig, _) = leg();
    let (verts, weights, _) = cylinder_mesh(&body);
    let ns = body.segments.len();
    let o = exact();
    let msg = |r: quadrig::Result<Bound>| match r {
        Err(Error::InvalidInput(m)) => m,
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("accepted"),
    };
    let mut nan = verts.clone();
    nan[3].y = f64::NAN;
    assert!(msg(bind(&body, &rig, &nan, &weights, REST, &o, &|_| true))
        .starts_with("vertices: vertex 3"));
    let mut w = weights.clone();
    w[5 * ns] = 0.5;
    w[5 * ns + 1] = 0.0;
    w[5 * ns + 2] = 0.0;
    assert!(msg(bind(&body, &rig, &verts, &w, REST, &o, &|_| true))
        .starts_with("weights: row 5 sums to 0.5"));
    assert!(
        msg(bind(&body, &rig, &verts, &weights[1..], REST, &o, &|_| {
            true
        }))
        .starts_with("weights:")
    );
    assert!(
        msg(bind(&body, &rig, &verts, &weights, 200, &o, &|_| true)).starts_with("rest_frame: 200")
    );
    let far: Vec<Vector3<f64>> = verts
        .iter()
        .map(|p| p + Vector3::new(1e5, 0.0, 0.0))
        .collect();
    let m = msg(bind(&body, &rig, &far, &weights, REST, &o, &|_| true));
    assert!(
        m.starts_with("vertices: no vertex lies within reach"),
        "{m}"
    );
    let zero = vec![0.0; weights.len()];
    assert!(msg(bind(&body, &rig, &verts, &zero, REST, &o, &|_| true))
        .starts_with("weights: every row is 0"));
    let bad_energy = BindOptions {
        energy: 0.0,
        ..Default::default()
    };
    assert!(msg(bind(
        &body,
        &rig,
        &verts,
        &weights,
        REST,
        &bad_energy,
        &|_| true
    ))
    .starts_with("energy:"));
    assert!(matches!(
        bind(&body, &rig, &verts, &weights, REST, &o, &|_| false),
        Err(Error::Cancelled)
    ));
}

#[path = "common/gltf_eval.rs"]
mod gltf_eval;

#[test]
fn gltf_is_valid_and_reproduces_evaluate() {
    let (body, rig, _, _) = body_leg();
    gltf_valid_and_reproduces("body", &body, &rig);
    let (body, rig, _) = leg();
    gltf_valid_and_reproduces("segments", &body, &rig);
}

fn gltf_valid_and_reproduces(method: &str, body: &Body, rig: &Rig) {
    use quadrig::export::gltf::{GltfOptions, UpAxis};
    use quadrig::export::gltf_bound::{write_bound, BoundGltfOptions};
    let (body, rig) = (body.clone(), rig.clone());
    let (verts, mut weights, _) = cylinder_mesh(&body);
    let ns = body.segments.len();
    // Blended vertices, and a few vertices no segment deforms.
    for v in (0..verts.len()).step_by(5) {
        let row = &mut weights[v * ns..(v + 1) * ns];
        let s = row.iter().position(|&w| w == 1.0).unwrap();
        row.fill(0.0);
        if v % 3 != 0 {
            row[s] = 0.55;
            row[(s + 1) % ns] = 0.3;
            row[(s + 2) % ns] = 0.15;
        }
    }
    // Triangles between consecutive rings of the first cylinder.
    let faces: Vec<[u32; 3]> = (0..16u32)
        .flat_map(|r| {
            (0..24u32).flat_map(move |k| {
                let a = r * 24 + k;
                let b = r * 24 + (k + 1) % 24;
                [[a, b, a + 24], [b, b + 24, a + 24]]
            })
        })
        .collect();
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
    for compress in [false, true] {
        let b = bind(
            &body,
            &rig,
            &verts,
            &weights,
            REST,
            &BindOptions {
                compress,
                ..Default::default()
            },
            &|_| true,
        )
        .unwrap();
        for (up, ext) in [(UpAxis::Z, "glb"), (UpAxis::Y, "gltf")] {
            let path = dir.join(format!("bound_{method}_{compress}_{up:?}.{ext}"));
            let opts = BoundGltfOptions {
                gltf: GltfOptions { up_axis: up },
                faces: faces.clone(),
                ..Default::default()
            };
            write_bound(&b, &path, &opts).unwrap();
            let report = gltf_eval::validate(&path);
            let issues = &report["issues"];
            assert_eq!(issues["numErrors"], 0, "{:#}", issues["messages"]);
            assert_eq!(issues["numWarnings"], 0, "{:#}", issues["messages"]);
            let f = gltf_eval::load(&path);
            let c = up.to_y_up();
            let mut worst: f64 = 0.0;
            let mut scale: f64 = 0.0;
            for i in [0, REST, 120, 199] {
                let got = gltf_eval::positions(&f, i as f64 / rig.rate);
                assert_eq!(got.len(), 1);
                let want: Vec<Vector3<f64>> = b
                    .evaluate(i)
                    .iter()
                    .map(|p| c * (p * rig.unit_to_metres))
                    .collect();
                for (g, w) in got[0].iter().zip(&want) {
                    worst = worst.max((g - w).norm());
                    scale = scale.max(w.norm());
                }
            }
            println!(
                "{method} glTF {compress} {up:?}: {} keys, worst {:.2e} m of {scale:.2} m, infos {}",
                b.key_count(),
                worst,
                issues["numInfos"]
            );
            assert!(worst < 1e-4 * scale, "{worst}");
        }
    }
    let b = bind(&body, &rig, &verts, &weights, REST, &exact(), &|_| true).unwrap();
    let bad = BoundGltfOptions {
        faces: vec![[0, 1, verts.len() as u32]],
        ..Default::default()
    };
    let e = write_bound(&b, &dir.join("bad.glb"), &bad)
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("faces: face 0"), "{e}");
    let e = write_bound(&b, &dir.join("bad.obj"), &BoundGltfOptions::default()).unwrap_err();
    assert!(e.to_string().contains(".glb or .gltf"), "{e}");
}

#[test]
fn more_than_four_influences_use_a_second_joint_set() {
    use quadrig::export::gltf::GltfOptions;
    use quadrig::export::gltf_bound::{write_bound, BoundGltfOptions};
    let (body, rig, _) = chain(ChainKind::TwoLegs);
    let ns = body.segments.len();
    assert_eq!(ns, 5);
    let (verts, mut weights, _) = cylinder_mesh(&body);
    for v in (0..verts.len()).step_by(11) {
        let row = &mut weights[v * ns..(v + 1) * ns];
        row.copy_from_slice(&[0.3, 0.25, 0.2, 0.15, 0.1]);
    }
    let b = bind(
        &body,
        &rig,
        &verts,
        &weights,
        REST,
        &BindOptions::default(),
        &|_| true,
    )
    .unwrap();
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bound_legs.glb");
    write_bound(
        &b,
        &path,
        &BoundGltfOptions {
            gltf: GltfOptions::default(),
            ..Default::default()
        },
    )
    .unwrap();
    let issues = &gltf_eval::validate(&path)["issues"];
    assert_eq!(issues["numErrors"], 0, "{:#}", issues["messages"]);
    assert_eq!(issues["numWarnings"], 0, "{:#}", issues["messages"]);
    let f = gltf_eval::load(&path);
    let prim = f.doc.meshes().next().unwrap().primitives().next().unwrap();
    assert!(prim.get(&gltf::Semantic::Joints(1)).is_some());
    let c = GltfOptions::default().up_axis.to_y_up();
    for i in [0, 150] {
        let got = gltf_eval::positions(&f, i as f64 / rig.rate);
        let want = b.evaluate(i);
        let worst = got[0]
            .iter()
            .zip(&want)
            .map(|(g, w)| (g - c * (w * rig.unit_to_metres)).norm())
            .fold(0.0, f64::max);
        assert!(worst < 1e-6, "frame {i}: {worst} m");
    }
}

/// max_displacement, computed once inside `bind` (the segment's own peak
/// for one-segment vertices with exact keys, a frame scan of the keys for
/// the others), is the largest norm of `displacement` over every frame:
/// exact and compressed keys, one-segment and blended vertices.
#[test]
fn max_displacement_is_the_largest_displacement_over_every_frame() {
    let (body, rig, _) = chain(ChainKind::TwoLegs);
    let ns = body.segments.len();
    let (verts, mut weights, _) = cylinder_mesh(&body);
    let mut blended = 0;
    for v in (0..verts.len()).step_by(3) {
        let row = &mut weights[v * ns..(v + 1) * ns];
        let s = row.iter().position(|&w| w == 1.0).unwrap();
        row[s] = 0.6;
        row[(s + 1 + v % (ns - 1)) % ns] = 0.4;
        blended += 1;
    }
    for options in [exact(), BindOptions::default()] {
        let b = bind(&body, &rig, &verts, &weights, REST, &options, &|_| true).unwrap();
        let mut brute = vec![0.0f64; verts.len()];
        for i in 0..b.frames {
            for (m, d) in brute.iter_mut().zip(b.displacement(i)) {
                *m = m.max(d.norm());
            }
        }
        let got = b.max_displacement();
        assert_eq!(got.len(), verts.len());
        let top = brute.iter().cloned().fold(0.0, f64::max);
        assert!(top > 1.0, "the mesh moves: {top}");
        for (v, (g, w)) in got.iter().zip(&brute).enumerate() {
            assert!(
                (g - w).abs() <= 1e-9 * top,
                "compress {}: vertex {v}: {g} vs {w}",
                options.compress
            );
        }
        println!(
            "compress {}: {} vertices ({blended} blended), largest displacement {top:.3}",
            options.compress,
            verts.len()
        );
    }
}

/// A body rig's bone with no markers has no mesh: it binds rigidly to its
/// rig bone (`bind::segment_frames`). Here the leg's pelvis made so (its
/// rest shape emptied, rigid, its mesh removed): vertices weighted to it
/// follow the bone's skinning transform exactly; the others keep their keys.
#[test]
fn a_bone_without_markers_binds_rigidly() {
    let (mut body, mut rig, size, _) = body_leg();
    let (verts, weights, first) = cylinder_mesh(&body);
    assert_eq!(body.segments[0].0, "pelvis");
    let pelvis = &mut body.segments[0].1;
    pelvis.rest_shape.clear();
    pelvis.model = quadrig::fit::Model::Rigid;
    pelvis.coefficients = vec![quadrig::fit::RIGID_COEFFICIENTS; pelvis.coefficients.len()];
    rig.meshes.retain(|m| m.name != "pelvis");
    let b = bind(&body, &rig, &verts, &weights, REST, &exact(), &|_| true).unwrap();
    assert!(b.segments[0].key_names.is_empty());
    assert_eq!(b.segments[1].key_names.len(), 18);
    let bone = &rig.bones[b.segments[0].bone];
    assert_eq!(bone.name, "pelvis");
    let ns = body.segments.len();
    let on_pelvis: Vec<usize> = (0..verts.len())
        .filter(|&v| weights[v * ns] == 1.0)
        .collect();
    assert!(on_pelvis.len() > 100 && on_pelvis.iter().all(|&v| v < first[1]));
    for i in [0, REST, 150] {
        let got = b.evaluate(i);
        let move_by = bone.pose[i] * bone.pose[REST].inverse();
        for &v in &on_pelvis {
            let want = (move_by * nalgebra::Point3::from(verts[v])).coords;
            assert!((got[v] - want).norm() < 1e-9 * size, "frame {i} vertex {v}");
        }
    }
    // Without the rig bone of its name the segment is an error naming it.
    rig.bones[0].name = "hip".into();
    let e = bind(&body, &rig, &verts, &weights, REST, &exact(), &|_| true).unwrap_err();
    assert!(e.to_string().contains("\"pelvis\""), "{e}");
}
