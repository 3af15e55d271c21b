//! URDF export of the skeleton (wobbling masses as prismatic chains) and URDF import.

use crate::{Model, ModelError};

/// Writes the model's kinematic tree as URDF text.
pub fn to_urdf(_model: &Model) -> String {
    unimplemented!("URDF export is being written")
}

/// Reads a URDF skeleton into a model.
pub fn from_urdf(_text: &str, file: &str) -> Result<Model, ModelError> {
    Err(ModelError {
        kind: crate::ErrorKind::Unsupported,
        file: file.into(),
        line: None,
        item: String::new(),
        message: "URDF import is being written".into(),
        hint: String::new(),
    })
}
