//! Runs the generator on every model file in model/ and writes their code to OUT_DIR.

use std::path::Path;

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../model");
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("model/ exists")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    files.sort();
    let mut out = String::new();
    let mut arms = String::new();
    let mut names = vec![];
    for file in &files {
        println!("cargo:rerun-if-changed={}", file.display());
        let mut model = stance_model::Model::load(file).unwrap_or_else(|e| panic!("\n{e}\n"));
        // The generated file names its model file relative to the workspace, not by this
        // machine's absolute path.
        model.source = format!("model/{}", file.file_name().expect("a file").to_string_lossy());
        out.push_str(&stance_codegen::generate(&model).source);
        let (module, _) = stance_codegen::names(&model);
        names.push(format!("{:?}", model.name));
        arms.push_str(&format!(
            "        {:?} => Some({module}::Param::new(model).map(|d| {{\n\
             \x20           if d.parameters() == &{module}::FOLDED_PARAMETERS {{ visitor.visit(&{module}::Folded) }} else {{ visitor.visit(&d) }}\n\
             \x20       }})),\n",
            model.name
        ));
    }
    out.push_str(&format!(
        "\n/// Names of the models generated from model/.\npub const GENERATED_MODELS: &[&str] = &[{}];\n",
        names.join(", ")
    ));
    out.push_str(&format!(
        "\n/// Runs `visitor` on the generated code of the model with `model.name`: the folded code\n\
         /// when `model`'s numbers are those it was generated from, else the runtime-parameter\n\
         /// code filled with them (1.3x slower); None when no model of that name was generated.\n\
         pub fn visit_param<V: Visitor>(model: &stance_model::Model, visitor: V) -> Option<Result<V::Output, String>> {{\n\
         \x20   match model.name.as_str() {{\n{arms}        _ => None,\n    }}\n}}\n"
    ));
    let dest = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("models.rs");
    let tmp = dest.with_extension("rs.tmp");
    std::fs::write(&tmp, out).expect("write generated code");
    std::fs::rename(&tmp, &dest).expect("move generated code into place");
}
