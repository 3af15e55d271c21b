//! A model scaled to a subject's body mass and height (the law in stance_model::scale),
//! with its strength from a strength table and/or a factor: `stance scale` and `stance
//! study` write it.

use std::path::Path;

/// The largest strength factor: a factor beyond this is a typo, not a subject.
const MAX_STRENGTH: f64 = 1_000.0;

/// How a model is scaled to a subject.
#[derive(Debug, Clone)]
pub struct Subject<'a> {
    pub mass_kg: f64,
    pub height_m: f64,
    /// Factor on every Fmax after the law (1: none).
    pub strength: f64,
    /// Strength law: Fmax per muscle at a reference subject (see
    /// `model/strength/rajagopal2016.yaml`); None: the reference model's Fmax x mass/height.
    pub strength_table: Option<&'a Path>,
}

/// The text of `model` scaled to `subject`, headed by comments that state the law; it is
/// checked to load as a model before it is returned.
pub fn scaled_model_text(model: &Path, subject: &Subject<'_>) -> crate::Result<String> {
    let Subject {
        mass_kg,
        height_m,
        strength,
        strength_table,
    } = *subject;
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
            return Err(crate::Error::Config(format!(
                "{flag} {value}: {what} must be a number > 0 and <= {max}{unit}"
            )));
        }
    }
    let m = crate::load_model(model)?;
    let mut scaled = stance_model::scale::scale(&m.file, &m.source, mass_kg, height_m)
        .map_err(crate::Error::Model)?;
    let fmax_law = match strength_table {
        None => "Fmax x mass/height".to_string(),
        Some(path) => {
            let source = path.display().to_string();
            let text = std::fs::read_to_string(path)
                .map_err(|e| crate::Error::io(path, "cannot read the strength table", e))?;
            let table = stance_model::scale::StrengthTable::from_yaml(&text, &source)
                .map_err(crate::Error::Model)?;
            stance_model::scale::apply_strength_table(
                &mut scaled,
                &table,
                &source,
                mass_kg,
                height_m,
            )
            .map_err(crate::Error::Model)?;
            format!(
                "Fmax from {source} ({}) x {:.4} for this subject's muscle volume and height",
                table.description,
                table.factor(mass_kg, height_m)
            )
        }
    };
    stance_model::scale::strengthen(&mut scaled, &m.source, strength)
        .map_err(crate::Error::Model)?;
    let yaml = serde_yaml::to_string(&scaled)
        .map_err(|e| crate::Error::Config(format!("cannot write the scaled model: {e}")))?;
    let header = format!(
        "# {} scaled by `stance scale` to {mass_kg} kg, {height_m} m from {}.\n# Law: lengths x height ratio; masses x mass ratio; inertias x mass x height^2;\n# muscle lengths and moment arms x height ratio; {fmax_law}, x strength {strength}; see model/src/scale.rs.\n",
        m.name,
        model.display()
    );
    let text = header + &yaml;
    stance_model::Model::from_yaml(&text, "the scaled model")
        .map_err(|e| {
            crate::Error::Config(format!(
                "scaling to --mass {mass_kg} --height {height_m} --strength {strength} gives a model that does not validate: {e}"
            ))
        })?;
    Ok(text)
}
