//! The generated kernels (src/ops/*/generated/*.wgsl) are what their generators write: the
//! generators are regenerated into a temporary folder and compared with the committed
//! files byte for byte. `RPNET_REGENERATE=1` rewrites the committed files instead.

use rpnet_gpu::ops::generated_kernels;
use std::path::Path;

#[test]
fn generated_kernels_match_their_generators() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let regenerate = std::env::var_os("RPNET_REGENERATE").is_some_and(|v| v == "1");
    let scratch = std::env::temp_dir().join(format!("rpnet-generated-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let mut stale = Vec::new();
    for (path, text) in generated_kernels() {
        let committed_path = root.join(path);
        if regenerate {
            std::fs::write(&committed_path, &text).unwrap();
            continue;
        }
        let fresh = scratch.join(path.replace('/', "_"));
        std::fs::write(&fresh, &text).unwrap();
        let committed = std::fs::read(&committed_path).unwrap_or_else(|e| panic!("{}: {e}", committed_path.display()));
        let fresh = std::fs::read(&fresh).unwrap();
        if committed != fresh {
            let line = committed.split(|&b| b == b'\n').zip(fresh.split(|&b| b == b'\n')).position(|(a, b)| a != b);
            stale.push(format!("{path} (first difference at line {})", line.map_or("past the shorter file's end".into(), |l| (l + 1).to_string())));
        }
    }
    std::fs::remove_dir_all(&scratch).unwrap();
    assert!(
        stale.is_empty(),
        "generated kernels differ from their generators: {}. Edit the generator, then rewrite them with \
         `RPNET_REGENERATE=1 cargo test --release --test engine generated`",
        stale.join(", ")
    );
}
