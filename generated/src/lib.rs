//! Generated equations of motion for the model files in model/, one module per model.
//!
//! Each module holds the sizes, the info table (`COORDINATES`), the flattened functions
//! in two variants (`folded`: numbers as literals; `param`: masses, inertias and lengths
//! at run time) and the types `Folded` and `Param` that implement
//! `stance_runtime::Dynamics`. Editing a model file and rebuilding regenerates them.

include!(concat!(env!("OUT_DIR"), "/models.rs"));

/// Something to do with any generated model, whatever its concrete type.
pub trait Visitor {
    type Output;
    fn visit<D: stance_runtime::Dynamics>(self, dynamics: &D) -> Self::Output;
}

/// True when code was generated for a model of this name.
pub fn is_generated(name: &str) -> bool {
    GENERATED_MODELS.contains(&name)
}

/// Runs `visitor` on the generated code of a model of `model.name`, filled with `model`'s
/// numbers (an error if that code does not fit the file), or on the generic dynamics when
/// no model of that name was generated.
pub fn visit_or_generic<V: Visitor>(
    model: &stance_model::Model,
    visitor: V,
) -> Result<V::Output, String> {
    if is_generated(&model.name) {
        visit_param(model, visitor).expect("a model of this name was generated")
    } else {
        Ok(visitor.visit(&stance_runtime::GenericDynamics::new(model.clone())))
    }
}
