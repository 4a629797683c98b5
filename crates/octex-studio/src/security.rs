//! Host and Origin checks: a page on another site (or a DNS-rebinding name that resolves to
//! 127.0.0.1) must not be able to drive the studio.

use axum::http::HeaderMap;

/// Why a request was refused.
pub(crate) fn check(headers: &HeaderMap, port: u16, need_origin: bool) -> Result<(), String> {
    let host = headers.get("host").and_then(|h| h.to_str().ok()).unwrap_or("");
    let own = [format!("127.0.0.1:{port}"), format!("localhost:{port}")];
    if !own.iter().any(|o| o.eq_ignore_ascii_case(host)) {
        return Err(format!("refused: Host {host:?} is not this studio's address"));
    }
    match headers.get("origin").map(|o| o.to_str().unwrap_or("?")) {
        Some(origin) => {
            let ok = own.iter().any(|o| origin.eq_ignore_ascii_case(&format!("http://{o}")));
            if !ok {
                return Err(format!("refused: Origin {origin:?} is not this studio"));
            }
        }
        None if need_origin => return Err("refused: no Origin header".into()),
        None => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(pairs: &[(&'static str, &'static str)]) -> HeaderMap {
        let mut m = HeaderMap::new();
        for (k, v) in pairs {
            m.insert(*k, v.parse().unwrap());
        }
        m
    }

    #[test]
    fn own_host_and_origin_pass() {
        assert!(check(&h(&[("host", "127.0.0.1:8080")]), 8080, false).is_ok());
        let both = h(&[("host", "localhost:8080"), ("origin", "http://localhost:8080")]);
        assert!(check(&both, 8080, true).is_ok());
    }

    #[test]
    fn rebinding_host_and_foreign_origin_fail() {
        assert!(check(&h(&[("host", "evil.example:8080")]), 8080, false).is_err());
        assert!(check(&h(&[("host", "127.0.0.1:9999")]), 8080, false).is_err());
        let foreign = h(&[("host", "127.0.0.1:8080"), ("origin", "http://evil.example")]);
        assert!(check(&foreign, 8080, false).is_err());
        assert!(check(&h(&[("host", "127.0.0.1:8080")]), 8080, true).is_err());
    }
}
