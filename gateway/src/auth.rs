//! Admission: the first message on a connection must be a Hello carrying
//! the server's token and this protocol version. Anything else is refused
//! with a close code and a reason a person can act on, before any scene or
//! impostor byte is sent.

use trompe_proto::v1::{client_message::Body, ClientMessage, CloseCode, Hello, PROTOCOL_VERSION};

/// The shared secret a client must present.
#[derive(Clone)]
pub struct Token(String);

impl Token {
    /// 128 random bits, as hex.
    pub fn random() -> Self {
        Token(hex::encode(rand::random::<[u8; 16]>()))
    }

    pub fn new(s: impl Into<String>) -> Self {
        Token(s.into())
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Constant-time comparison, so response timing does not leak a prefix.
    pub fn matches(&self, presented: &str) -> bool {
        let (a, b) = (self.0.as_bytes(), presented.as_bytes());
        a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(..)")
    }
}

/// Why a connection is closed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refusal {
    pub code: CloseCode,
    pub reason: String,
}

impl Refusal {
    pub fn new(code: CloseCode, reason: impl Into<String>) -> Self {
        Refusal { code, reason: reason.into() }
    }

    pub fn unauthorized(why: &str) -> Self {
        Refusal::new(CloseCode::Unauthorized, format!("unauthorized: {why}; open the URL the server printed, which carries ?token="))
    }
}

/// Checks the first message of a connection.
pub fn admit(first: Result<ClientMessage, String>, token: &Token) -> Result<Hello, Refusal> {
    let msg = first.map_err(|e| Refusal::unauthorized(&format!("the first message must be a Hello with the token ({e})")))?;
    let hello = match msg.body {
        Some(Body::Hello(h)) => h,
        _ => return Err(Refusal::unauthorized("the first message must be a Hello with the token")),
    };
    if hello.token.is_empty() {
        return Err(Refusal::unauthorized("no token given"));
    }
    if !token.matches(&hello.token) {
        return Err(Refusal::unauthorized("invalid token"));
    }
    if hello.protocol_version != PROTOCOL_VERSION {
        return Err(Refusal::new(
            CloseCode::UnsupportedVersion,
            format!("unsupported protocol version {}; this server speaks version {PROTOCOL_VERSION}", hello.protocol_version),
        ));
    }
    Ok(hello)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_proto::v1::Viewpoint;

    fn hello(token: &str, version: u32) -> Result<ClientMessage, String> {
        Ok(ClientMessage { body: Some(Body::Hello(Hello { protocol_version: version, token: token.into(), client_name: "t".into() })) })
    }

    #[test]
    fn the_right_token_and_version_are_admitted() {
        let t = Token::new("abc123");
        assert_eq!(admit(hello("abc123", PROTOCOL_VERSION), &t).unwrap().client_name, "t");
    }

    #[test]
    fn a_wrong_or_missing_token_is_unauthorized() {
        let t = Token::new("abc123");
        for bad in ["abc124", "abc12", "", "abc1234"] {
            let r = admit(hello(bad, PROTOCOL_VERSION), &t).unwrap_err();
            assert_eq!(r.code, CloseCode::Unauthorized, "{bad}");
            assert!(r.reason.contains("token"), "{}", r.reason);
        }
        // The token is checked before the version, so a guess learns nothing.
        assert_eq!(admit(hello("nope", 999), &t).unwrap_err().code, CloseCode::Unauthorized);
    }

    #[test]
    fn anything_but_a_hello_first_is_unauthorized() {
        let t = Token::new("abc123");
        let vp = Ok(ClientMessage { body: Some(Body::Viewpoint(Viewpoint::default())) });
        assert_eq!(admit(vp, &t).unwrap_err().code, CloseCode::Unauthorized);
        assert_eq!(admit(Err("garbage".into()), &t).unwrap_err().code, CloseCode::Unauthorized);
        assert_eq!(admit(Ok(ClientMessage { body: None }), &t).unwrap_err().code, CloseCode::Unauthorized);
    }

    #[test]
    fn an_unknown_version_names_both_versions() {
        let r = admit(hello("abc123", 999), &Token::new("abc123")).unwrap_err();
        assert_eq!(r.code, CloseCode::UnsupportedVersion);
        assert!(r.reason.contains("999") && r.reason.contains(&PROTOCOL_VERSION.to_string()), "{}", r.reason);
    }

    #[test]
    fn random_tokens_differ_and_do_not_print() {
        let (a, b) = (Token::random(), Token::random());
        assert_ne!(a.as_str(), b.as_str());
        assert_eq!(a.as_str().len(), 32);
        assert_eq!(format!("{a:?}"), "Token(..)");
    }
}
