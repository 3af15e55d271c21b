use stance_model::*;

#[test]
fn reference_model_loads_with_18_dof_and_70_kg() {
    let m = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/mclean2003.yaml")).unwrap();
    assert_eq!(m.nq(), 18);
    assert!((m.total_mass() - 70.0).abs() < 1e-9, "{}", m.total_mass());
    assert_eq!(m.contact_points.len(), 35);
    assert_eq!(m.muscles.len(), 16);
    assert_eq!(m.groups.len(), 11);
    let parents = m.dof_parents();
    for (i, p) in parents.iter().enumerate() {
        if let Some(p) = p {
            assert!(*p < i);
        }
    }
}
