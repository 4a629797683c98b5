//! The front end embedded in the binary is complete: `index.html` is there and every script
//! and stylesheet it names is embedded too. (That `web/dist` matches `web/src` is checked by
//! `web/e2e/run.sh`, which rebuilds it with Vite and fails on a difference.)

use octex_studio::assets::ASSETS;

#[test]
fn embedded_index_names_only_embedded_assets() {
    let index = ASSETS.iter().find(|(p, _, _)| *p == "/index.html").expect("web/dist/index.html is embedded");
    let html = std::str::from_utf8(index.2).unwrap();
    let mut named = 0;
    for attr in ["src=\"", "href=\""] {
        for part in html.split(attr).skip(1) {
            let url = part.split('"').next().unwrap();
            if url.starts_with('/') {
                named += 1;
                assert!(ASSETS.iter().any(|(p, _, _)| *p == url), "{url} is named by index.html but not embedded");
            }
        }
    }
    assert!(named >= 2, "index.html names its script and stylesheet");
    assert!(!html.contains("/src/main.ts"), "web/dist holds the source index.html, not the built one");
}
