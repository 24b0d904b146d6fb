//! The shipped params file and the README's parameter table are rendered
//! from the parameter declaration (src/live/params.rs, `PARAMS`); these
//! tests fail when a file and the declaration disagree. No DDS.

use adaptive_sph::live::params::render;

fn read(rel: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Panics naming the first line where `file` differs from `want`.
fn assert_same(file_name: &str, file: &str, want: &str) {
    if file == want {
        return;
    }
    let (f, w): (Vec<&str>, Vec<&str>) = (file.lines().collect(), want.lines().collect());
    let i = (0..f.len().max(w.len()))
        .find(|&i| f.get(i) != w.get(i))
        .unwrap_or(f.len().min(w.len()));
    panic!(
        "{file_name} differs from the parameter declaration in src/live/params.rs at its \
         line {} of the generated text:\n  file:        {:?}\n  declaration: {:?}\n\
         regenerate with `{}`",
        i + 1,
        f.get(i).copied().unwrap_or("<end>"),
        w.get(i).copied().unwrap_or("<end>"),
        render::REGENERATE,
    );
}

#[test]
fn shipped_yaml_matches_the_declaration() {
    let file = read("config/adaptive_sph.yaml");
    assert_same("config/adaptive_sph.yaml", &file, &render::yaml());
}

#[test]
fn readme_parameter_table_matches_the_declaration() {
    let readme = read("README.md");
    let block = render::readme_block(&readme).unwrap_or_else(|e| {
        panic!(
            "README.md: {e}; the parameter table must sit between `{}` and `{}`",
            render::README_BEGIN,
            render::README_END
        )
    });
    assert_same(
        "README.md's parameter table",
        block,
        &render::readme_table(),
    );
}
