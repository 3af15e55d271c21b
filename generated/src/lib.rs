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
