//! Fuzz target bodies (see fuzz_targets/ and scripts/fuzz.sh).

pub mod targets;

/// The studio's WebSocket message parser.
pub fn studio_request(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = octex_studio::server::parse_request(text);
}
