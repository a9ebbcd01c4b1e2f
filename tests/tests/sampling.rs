//! Two-level adaptive sampling: deterministic per seed, consistent object
//! space, and denser where neighbouring samples disagree (a contact shadow).

use avis_pipeline::artifact::{NO_PARENT, PosedScene, SampleSet};
use avis_stages::spatial_sampling::{SamplingParams, level_one, refine};
use avis_stages::visibility_maps::{VisibilityParams, cpu};
use glam::Vec3;

fn box_on_plane() -> PosedScene {
    avis_tests::scene_with(
        "[[objects]]\nmesh = \"PLANE\"\n[[objects]]\nmesh = \"BOX\"\ntranslate = [0.5, 0.5, -0.5]\nrotate_deg = [0.0, 30.0, 0.0]\n",
    )
}

fn params(level: u8, seed: u64) -> SamplingParams {
    SamplingParams {
        level,
        base_spacing: 0.03,
        refine_threshold: 0.05,
        sample_budget: 100_000,
        normal_tolerance_deg: 25.0,
        seed,
    }
}

fn two_levels(scene: &PosedScene, seed: u64) -> SampleSet {
    let l1 = level_one(scene, &params(1, seed));
    let maps = cpu::trace(
        scene,
        &l1.samples,
        &VisibilityParams { n_phi: 32, n_theta: 8, normal_tolerance_deg: 25.0 }.layout(),
    );
    refine(scene, &l1, &maps, &params(2, seed))
}

#[test]
fn same_seed_same_samples() {
    let s = box_on_plane();
    let (a, b, c) = (two_levels(&s, 7), two_levels(&s, 7), two_levels(&s, 8));
    assert_eq!(a, b);
    assert_ne!(a.samples, c.samples);
}

#[test]
fn samples_are_consistent() {
    let s = box_on_plane();
    let set = two_levels(&s, 1);
    let counts = set.count_per_level();
    assert!(counts[1] > 100 && counts.get(2).copied().unwrap_or(0) > 0, "{counts:?}");
    for (i, x) in set.samples.iter().enumerate() {
        let m = s.objects[x.object as usize].object_to_world;
        assert!((m.transform_point3(x.position_object) - x.position).length() < 1e-4, "sample {i}");
        assert!((x.normal.length() - 1.0).abs() < 1e-5);
        if x.level == 1 {
            assert_eq!(x.parent, NO_PARENT);
        } else {
            assert!((x.parent as usize) < i && set.samples[x.parent as usize].level == x.level - 1);
        }
        for &j in set.neighbours_of(i) {
            assert_eq!(set.samples[j as usize].object, x.object, "neighbours share the object");
        }
    }
}

#[test]
fn refinement_concentrates_in_the_contact_shadow() {
    let s = box_on_plane();
    let set = two_levels(&s, 1);
    // Floor samples only; distance from the box's footprint (a unit square about (0.5, −0.5) turned 30°).
    let centre = Vec3::new(0.5, 0.0, -0.5);
    let (c, sn) = (30f32.to_radians().cos(), 30f32.to_radians().sin());
    let outside = |p: Vec3| {
        let d = p - centre;
        let (u, v) = (c * d.x - sn * d.z, sn * d.x + c * d.z);
        (u.abs() - 0.5).max(v.abs() - 0.5).max(0.0)
    };
    let floor: Vec<_> = set.samples.iter().filter(|x| x.object == 0).collect();
    let band = |x: &&&avis_pipeline::artifact::Sample| outside(x.position) < 0.4;
    let far = |x: &&&avis_pipeline::artifact::Sample| {
        outside(x.position) > 1.2 && x.position.x.abs() < 2.8 && x.position.z.abs() < 2.8
    };
    let l2_near = floor.iter().filter(band).filter(|x| x.level == 2).count() as f64;
    let l2_far = floor.iter().filter(far).filter(|x| x.level == 2).count() as f64;
    let l1_near = floor.iter().filter(band).filter(|x| x.level == 1).count() as f64;
    let l1_far = floor.iter().filter(far).filter(|x| x.level == 1).count() as f64;
    // Level-1 samples are area-uniform, so their counts measure the regions' areas.
    let density_near = l2_near / l1_near;
    let density_far = l2_far / l1_far.max(1.0);
    println!(
        "level 2 per level-1 sample: {density_near:.3} in the contact band, {density_far:.3} far away ({l2_near} / {l2_far} samples)"
    );
    assert!(density_near > 3.0 * density_far.max(0.01), "near {density_near} vs far {density_far}");
}

/// Levels 1 to 3 of `scene` (32 × 8 maps for each level's refinement).
fn three_levels(scene: &PosedScene, seed: u64) -> SampleSet {
    let layout = VisibilityParams { n_phi: 32, n_theta: 8, normal_tolerance_deg: 25.0 }.layout();
    let l2 = two_levels(scene, seed);
    let maps = cpu::trace(scene, &l2.samples, &layout);
    refine(scene, &l2, &maps, &params(3, seed))
}

/// Each level halves its parent level's spacing and stays by the pair it
/// refines: a level-3 sample lies within twice its level-2 parent's
/// spacing of it (the pair's midpoint, at most one spacing from each, and
/// the region's radius, one spacing). Level 3 once paired level-2 samples
/// with level-1 ones, took the coarser spacing and sampled at level 2's.
#[test]
fn each_level_halves_its_parents_spacing() {
    let s = box_on_plane();
    let set = three_levels(&s, 1);
    let counts = set.count_per_level();
    assert!(counts.get(3).copied().unwrap_or(0) > 20, "{counts:?}");
    for (i, x) in set.samples.iter().enumerate().filter(|(_, x)| x.level >= 2) {
        let parent = &set.samples[x.parent as usize];
        assert_eq!(x.spacing, 0.5 * parent.spacing, "sample {i} (level {}): its spacing", x.level);
        let d = (x.position - parent.position).length();
        assert!(d <= 2.0 * parent.spacing * (1.0 + 1e-5), "sample {i} (level {}): {d} from its parent", x.level);
    }
}
