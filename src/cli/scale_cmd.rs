//! `stance scale`: the model scaled to a new subject's mass and height (law in model::scale).

use crate::io::write_atomic;
use std::path::Path;

/// The largest `--strength`: a factor beyond this is a typo, not a subject.
const MAX_STRENGTH: f64 = 1_000.0;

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
    use stance_model::limits::{SUBJECT_HEIGHT_M, SUBJECT_MASS_KG};
    for (flag, value, what, max, unit) in [
        (
            "--mass",
            mass_kg,
            "the subject's body mass",
            SUBJECT_MASS_KG,
            " kg",
        ),
        (
            "--height",
            height_m,
            "the subject's body height",
            SUBJECT_HEIGHT_M,
            " m",
        ),
        (
            "--strength",
            strength,
            "the factor on every Fmax",
            MAX_STRENGTH,
            "",
        ),
    ] {
        if !(value.is_finite() && value > 0.0 && value <= max) {
            return Err(format!(
                "{flag} {value}: {what} must be a number > 0 and <= {max}{unit}"
            ));
        }
    }
    let m = crate::load_model(model)?;
    let mut scaled = stance_model::scale::scale(&m.file, &m.source, mass_kg, height_m)
        .map_err(|e| e.to_string())?;
    let fmax_law = match strength_table {
        None => "Fmax x mass/height".to_string(),
        Some(path) => {
            let source = path.display().to_string();
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("{source}: cannot read the strength table: {e}"))?;
            let table = stance_model::scale::StrengthTable::from_yaml(&text, &source)
                .map_err(|e| e.to_string())?;
            stance_model::scale::apply_strength_table(
                &mut scaled,
                &table,
                &source,
                mass_kg,
                height_m,
            )
            .map_err(|e| e.to_string())?;
            format!(
                "Fmax from {source} ({}) x {:.4} for this subject's muscle volume and height",
                table.description,
                table.factor(mass_kg, height_m)
            )
        }
    };
    stance_model::scale::strengthen(&mut scaled, &m.source, strength).map_err(|e| e.to_string())?;
    let yaml = serde_yaml::to_string(&scaled)
        .map_err(|e| format!("cannot write the scaled model: {e}"))?;
    let header = format!(
        "# {} scaled by `stance scale` to {mass_kg} kg, {height_m} m from {}.\n# Law: lengths x height ratio; masses x mass ratio; inertias x mass x height^2;\n# muscle lengths and moment arms x height ratio; {fmax_law}, x strength {strength}; see model/src/scale.rs.\n",
        m.name,
        model.display()
    );
    let text = header + &yaml;
    stance_model::Model::from_yaml(&text, &output.display().to_string())
        .map_err(|e| {
            format!(
                "scaling to --mass {mass_kg} --height {height_m} --strength {strength} gives a model that does not validate (nothing written): {e}"
            )
        })?;
    write_atomic(output, &text)?;
    println!(
        "wrote {} ({} kg, {} m, strength x {strength})",
        output.display(),
        mass_kg,
        height_m
    );
    Ok(())
}
