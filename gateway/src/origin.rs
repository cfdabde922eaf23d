//! Which web pages may open the WebSocket: a browser names the page's
//! origin in the upgrade's `Origin` header, and a page from another site
//! must not drive a visitor's browser into this server. Allowed are the
//! server's own origin (the host and port the request was sent to, its
//! `Host` header), loopback pages, and the origins given with
//! `--allow-origin`. A request without `Origin` is not from a browser page
//! and is let through: the Hello's proof guards the server from those.

use axum::http::uri::{Authority, Uri};
use axum::http::HeaderMap;
use std::net::IpAddr;

/// An origin as compared: scheme, lower-case host, port.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Origin {
    scheme: String,
    host: String,
    port: u16,
}

impl Origin {
    fn parse(s: &str) -> Option<Origin> {
        let uri: Uri = s.parse().ok()?;
        let scheme = uri.scheme_str()?.to_ascii_lowercase();
        let default_port = match scheme.as_str() {
            "http" => 80,
            "https" => 443,
            _ => return None,
        };
        let authority = uri.authority()?;
        let (path_empty, no_user) = (matches!(uri.path(), "" | "/") && uri.query().is_none(), !authority.as_str().contains('@'));
        (path_empty && no_user).then(|| Origin {
            host: authority.host().to_ascii_lowercase(),
            port: authority.port_u16().unwrap_or(default_port),
            scheme,
        })
    }

    fn is_loopback(&self) -> bool {
        let bare = self.host.trim_start_matches('[').trim_end_matches(']');
        bare == "localhost" || bare.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
    }

    /// Whether this is the origin of a page served by the host the request
    /// names (`Host: host[:port]`).
    fn is_host(&self, host: &str) -> bool {
        let Ok(authority) = host.parse::<Authority>() else { return false };
        let default_port = if self.scheme == "https" { 443 } else { 80 };
        authority.host().eq_ignore_ascii_case(&self.host) && authority.port_u16().unwrap_or(default_port) == self.port
    }
}

/// The origins allowed besides the server's own and loopback.
#[derive(Clone, Debug, Default)]
pub struct AllowedOrigins(Vec<Origin>);

impl AllowedOrigins {
    /// From `--allow-origin` values such as `https://viewer.example.org`.
    pub fn new<S: AsRef<str>>(origins: impl IntoIterator<Item = S>) -> Result<Self, String> {
        let parse = |s: S| {
            Origin::parse(s.as_ref())
                .ok_or_else(|| format!("--allow-origin {:?}: expected an origin such as https://example.org:8443", s.as_ref()))
        };
        origins.into_iter().map(parse).collect::<Result<_, _>>().map(AllowedOrigins)
    }

    /// Ok when the request's `Origin` may open a WebSocket; else why not.
    pub fn check(&self, headers: &HeaderMap) -> Result<(), String> {
        let Some(value) = headers.get(axum::http::header::ORIGIN) else { return Ok(()) };
        let text = value.to_str().unwrap_or("");
        let refused = || format!("origin {text:?} may not open this WebSocket; serve the page from this server or pass --allow-origin");
        let origin = Origin::parse(text).ok_or_else(refused)?;
        let host = headers.get(axum::http::header::HOST).and_then(|h| h.to_str().ok());
        let allowed = origin.is_loopback() || host.is_some_and(|h| origin.is_host(h)) || self.0.contains(&origin);
        allowed.then_some(()).ok_or_else(refused)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(origin: Option<&str>, host: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert("host", host.parse().unwrap());
        if let Some(o) = origin {
            h.insert("origin", o.parse().unwrap());
        }
        h
    }

    #[test]
    fn the_servers_own_origin_and_loopback_are_allowed() {
        let none = AllowedOrigins::default();
        for (origin, host) in [
            ("http://campus.example:8080", "campus.example:8080"),
            ("http://CAMPUS.example", "campus.example:80"),
            ("https://campus.example", "campus.example"),
            // Behind a TLS proxy on the same port.
            ("https://campus.example:8080", "campus.example:8080"),
            ("http://127.0.0.1:9999", "campus.example:8080"),
            ("http://localhost:3000", "campus.example:8080"),
            ("http://[::1]:3000", "campus.example:8080"),
        ] {
            assert_eq!(none.check(&headers(Some(origin), host)), Ok(()), "{origin} on {host}");
        }
        assert_eq!(none.check(&headers(None, "campus.example:8080")), Ok(()), "not a browser page");
    }

    #[test]
    fn other_origins_are_refused_unless_allowed() {
        let none = AllowedOrigins::default();
        for (origin, host) in [
            ("http://evil.example", "campus.example:8080"),
            ("http://campus.example:8081", "campus.example:8080"),
            ("http://campus.example.evil.example:8080", "campus.example:8080"),
            ("null", "campus.example:8080"),
            ("file://", "campus.example:8080"),
        ] {
            let e = none.check(&headers(Some(origin), host)).unwrap_err();
            assert!(e.contains("--allow-origin"), "{e}");
        }
        let some = AllowedOrigins::new(["https://viewer.example"]).unwrap();
        assert_eq!(some.check(&headers(Some("https://viewer.example:443"), "campus.example:8080")), Ok(()));
        assert!(some.check(&headers(Some("http://viewer.example"), "campus.example:8080")).is_err());
    }

    #[test]
    fn allowed_origins_must_be_origins() {
        for bad in ["viewer.example", "ftp://viewer.example", "https://viewer.example/path", "https://u@viewer.example"] {
            assert!(AllowedOrigins::new([bad]).unwrap_err().contains("--allow-origin"), "{bad}");
        }
    }
}
