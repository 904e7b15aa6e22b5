//! The fuzz corpus of the config decoder (`fuzz/corpus/config/`) through the station's
//! `FileConfig::load`: whatever the file holds, loading it returns a value or an error, never a
//! panic. (The fuzz target itself reads the library-side tables; this covers the whole file as
//! every front end reads it, `[sim]`, `[scripted]` and `[video]` included.)

use std::path::PathBuf;
use unibidex_station::FileConfig;

#[test]
fn every_config_corpus_file_loads_or_is_refused() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/config");
    let tmp = std::env::temp_dir().join(format!("unibidex-config-corpus-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).expect("fuzz/corpus/config") {
        let p = e.expect("entry").path();
        let Ok(data) = std::fs::read(&p) else {
            continue;
        };
        let f = tmp.join("config.toml");
        std::fs::write(&f, &data).expect("write");
        let _ = FileConfig::load(Some(&f));
        n += 1;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(n > 0, "empty corpus");
}
