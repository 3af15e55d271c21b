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
    let mut names = vec![];
    let mut engine = EngineCode::default();
    for file in &files {
        println!("cargo:rerun-if-changed={}", file.display());
        let mut model = stance_model::Model::load(file).unwrap_or_else(|e| panic!("\n{e}\n"));
        // The generated file names its model file relative to the workspace, not by this
        // machine's absolute path.
        model.source = format!(
            "model/{}",
            file.file_name().expect("a file").to_string_lossy()
        );
        out.push_str(&stance_codegen::generate(&model).source);
        let (module, camel) = stance_codegen::names(&model);
        engine.add(&model.name, &module, &camel);
        names.push(format!("{:?}", model.name));
    }
    out.push_str(&format!(
        "\n/// Names of the models generated from model/.\npub const GENERATED_MODELS: &[&str] = &[{}];\n",
        names.join(", ")
    ));
    out.push_str(&engine.source());
    let dest = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("models.rs");
    let tmp = dest.with_extension("rs.tmp");
    std::fs::write(&tmp, out).expect("write generated code");
    std::fs::rename(&tmp, &dest).expect("move generated code into place");
}

/// The generated part of `Engine` (see src/lib.rs): its variants, its workspace's variants,
/// which variant a model file gets, and a `dispatch!` macro that runs an expression on the
/// variant's dynamics and workspace. Two variants per model (folded, runtime parameters)
/// share the model's workspace variant.
#[derive(Default)]
struct EngineCode {
    variants: String,
    workspaces: String,
    choose: String,
    kinds: String,
    new_workspace: String,
    with_workspace: String,
    without_workspace: String,
}

impl EngineCode {
    fn add(&mut self, name: &str, module: &str, camel: &str) {
        let (folded, param) = (format!("{camel}Folded"), format!("{camel}Param"));
        self.variants.push_str(&format!(
            "    /// The code generated from model '{name}', with the numbers of its file folded in.\n\
             \x20   {folded}({module}::Folded),\n\
             \x20   /// The code generated for the tree of model '{name}', with a file's masses, inertias and lengths.\n\
             \x20   {param}({module}::Param),\n"
        ));
        self.workspaces.push_str(&format!(
            "    /// Of [`Engine::{folded}`] and [`Engine::{param}`].\n    {camel}({module}::TrigCache),\n"
        ));
        self.choose.push_str(&format!(
            "        {name:?} => Some({module}::Param::new(model).map(|d| {{\n\
             \x20           if d.parameters() == &{module}::FOLDED_PARAMETERS {{ Engine::{folded}({module}::Folded) }} else {{ Engine::{param}(d) }}\n\
             \x20       }})),\n"
        ));
        self.kinds.push_str(&format!(
            "            Engine::{folded}(_) => EngineKind::Folded,\n            Engine::{param}(_) => EngineKind::Param,\n"
        ));
        for v in [&folded, &param] {
            self.new_workspace.push_str(&format!(
                "            Engine::{v}(d) => EngineWorkspace::{camel}(stance_runtime::Dynamics::workspace(d)),\n"
            ));
            self.with_workspace.push_str(&format!(
                "            (Engine::{v}($d), EngineWorkspace::{camel}($w)) => $body,\n"
            ));
            self.without_workspace
                .push_str(&format!("            Engine::{v}($d) => $body,\n"));
        }
    }

    fn source(&self) -> String {
        let EngineCode {
            variants,
            workspaces,
            choose,
            kinds,
            new_workspace,
            with_workspace,
            without_workspace,
        } = self;
        format!(
            r#"
/// The equations of motion of one model file: the code generated for its model, or the
/// generic dynamics. Made by [`Engine::for_model`], which documents which one it picks.
#[derive(Debug, Clone)]
pub enum Engine {{
{variants}    /// The generic (Featherstone) dynamics of the file; `note`: why [`Engine::for_model`]
    /// fell back to it (None when asked for it with [`Engine::generic`]).
    Generic {{ dynamics: Box<stance_runtime::GenericDynamics>, note: Option<String> }},
}}

/// Scratch of an [`Engine`] for one thread: the workspace of its variant.
#[derive(Debug, Clone)]
pub enum EngineWorkspace {{
{workspaces}    /// Of [`Engine::Generic`].
    Generic(<stance_runtime::GenericDynamics as stance_runtime::Dynamics>::Workspace),
}}

/// The generated engine of `model`'s name: folded when the file has the numbers the code
/// was generated from, else with the file's numbers; the error of `Param::new` when the
/// file's tree does not fit the code; None when no model of that name was generated.
fn generated_engine(model: &stance_model::Model) -> Option<Result<Engine, String>> {{
    match model.name.as_str() {{
{choose}        _ => None,
    }}
}}

impl Engine {{
    /// Which code this engine runs.
    pub fn kind(&self) -> EngineKind {{
        match self {{
{kinds}            Engine::Generic {{ .. }} => EngineKind::Generic,
        }}
    }}

    fn new_workspace(&self) -> EngineWorkspace {{
        match self {{
{new_workspace}            Engine::Generic {{ dynamics, .. }} => EngineWorkspace::Generic(stance_runtime::Dynamics::workspace(&**dynamics)),
        }}
    }}
}}

/// `dispatch!(engine, ws, |d, w| body)`: `body` with `d` the dynamics of `engine`'s variant
/// and `w` its workspace, taken from `ws` (a panic when `ws` is another engine's);
/// `dispatch!(engine, |d| body)`: the same without a workspace.
macro_rules! dispatch {{
    ($engine:expr, $ws:expr, |$d:ident, $w:ident| $body:expr) => {{
        match ($engine, $ws) {{
{with_workspace}            (Engine::Generic {{ dynamics: $d, .. }}, EngineWorkspace::Generic($w)) => $body,
            _ => panic!("an Engine was given the workspace of another engine: use Engine::workspace"),
        }}
    }};
    ($engine:expr, |$d:ident| $body:expr) => {{
        match $engine {{
{without_workspace}            Engine::Generic {{ dynamics: $d, .. }} => $body,
        }}
    }};
}}
"#
        )
    }
}
