//! What is rendered from the parameter declaration (src/live/params.rs):
//!
//! * `yaml`: prints config/adaptive_sph.yaml;
//! * `readme`: prints the README's parameter table (the lines between
//!   `<!-- params:begin -->` and `<!-- params:end -->`);
//! * `write`: rewrites config/adaptive_sph.yaml and that block of README.md
//!   in place (nothing else of the README changes).
//!
//! `cargo run --example print_params -- write`

use adaptive_sph::live::params::render;
use anyhow::{anyhow, bail, Context as _};

fn main() -> anyhow::Result<()> {
    let arg = std::env::args().nth(1).unwrap_or_default();
    match arg.as_str() {
        "yaml" => print!("{}", render::yaml()),
        "readme" => print!("{}", render::readme_table()),
        "write" => {
            let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
            let yaml = root.join("config/adaptive_sph.yaml");
            std::fs::write(&yaml, render::yaml()).with_context(|| yaml.display().to_string())?;
            let readme = root.join("README.md");
            let text =
                std::fs::read_to_string(&readme).with_context(|| readme.display().to_string())?;
            let new =
                render::splice_readme(&text).map_err(|e| anyhow!("{}: {e}", readme.display()))?;
            std::fs::write(&readme, new).with_context(|| readme.display().to_string())?;
            println!("wrote {} and {}", yaml.display(), readme.display());
        }
        _ => bail!("usage: print_params yaml|readme|write"),
    }
    Ok(())
}
