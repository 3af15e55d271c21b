//! `stance scale`: the model scaled to a new subject's mass and height (law in model::scale).

use crate::io::write_atomic;
use crate::scaling::{scaled_model_text, Subject};
use std::path::Path;

/// Writes `model` scaled to `mass_kg` and `height_m`, every Fmax from `strength_table`'s
/// law when given (else the proportional law), then times `strength`.
pub fn run(
    model: &Path,
    mass_kg: f64,
    height_m: f64,
    strength: f64,
    strength_table: Option<&Path>,
    output: &Path,
) -> Result<(), String> {
    let subject = Subject {
        mass_kg,
        height_m,
        strength,
        strength_table,
    };
    let text = scaled_model_text(model, &subject)?;
    write_atomic(output, &text)?;
    println!(
        "wrote {} ({mass_kg} kg, {height_m} m, strength x {strength})",
        output.display()
    );
    Ok(())
}
