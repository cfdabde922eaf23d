//! Admission by challenge and response: the server opens every connection
//! with a [`Challenge`], a fresh random nonce; the client's first message
//! must be a Hello of this protocol version whose proof is
//! HMAC-SHA256(key, nonce || version || client name), the key derived from
//! the token by HKDF-SHA256 ([`HelloKey`]). The token never travels, and a
//! nonce answers one Hello on one connection before it expires, so a
//! captured answer is worth nothing elsewhere. Anything else is refused
//! with a close code and a reason a person can act on, before any scene
//! or impostor byte is sent.

use hmac::{Hmac, Mac};
use rand::RngCore;
use sha2::Sha256;
use std::time::{Duration, Instant};
use trompe_proto::v1::{self as pb, client_message::Body, ClientMessage, CloseCode, Hello, PROTOCOL_VERSION};

type HmacSha256 = Hmac<Sha256>;

/// Bytes of a challenge's nonce.
pub const NONCE_LEN: usize = 32;
/// HKDF's salt and info for the Hello key (`proto/trompe.proto`, Hello).
const KEY_SALT: &[u8] = b"trompe";
const KEY_INFO: &[u8] = b"trompe hello key";
/// Tokens shorter than this are refused off loopback.
pub const MIN_TOKEN_LEN: usize = 16;
/// Defaults that shipped in examples, refused off loopback whatever their length.
const KNOWN_TOKENS: &[&str] = &["change-me"];

/// The shared secret a client must prove it holds.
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

    /// Why this token is too weak to guard a server other machines can
    /// reach; None when it is not.
    pub fn weakness(&self) -> Option<String> {
        if KNOWN_TOKENS.contains(&self.0.as_str()) {
            return Some(format!("{:?} is a published example token", self.0));
        }
        let chars = self.0.chars().count();
        (chars < MIN_TOKEN_LEN).then(|| format!("it has {chars} characters, fewer than {MIN_TOKEN_LEN}"))
    }

    /// The key Hello proofs are made with.
    pub fn key(&self) -> HelloKey {
        let mut key = [0u8; 32];
        hkdf::Hkdf::<Sha256>::new(Some(KEY_SALT), self.0.as_bytes()).expand(KEY_INFO, &mut key).expect("32 bytes is a valid HKDF length");
        HelloKey(key)
    }
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(..)")
    }
}

/// The HMAC key derived from a [`Token`].
#[derive(Clone)]
pub struct HelloKey([u8; 32]);

impl HelloKey {
    fn mac(&self, nonce: &[u8], version: u32, client_name: &str) -> HmacSha256 {
        let mut mac = HmacSha256::new_from_slice(&self.0).expect("HMAC takes a key of any length");
        mac.update(nonce);
        mac.update(&version.to_be_bytes());
        mac.update(client_name.as_bytes());
        mac
    }

    /// A Hello's proof for `nonce`: what a client computes.
    pub fn proof(&self, nonce: &[u8], version: u32, client_name: &str) -> Vec<u8> {
        self.mac(nonce, version, client_name).finalize().into_bytes().to_vec()
    }

    /// Whether `proof` answers `nonce` for this version and name (in
    /// constant time).
    fn verifies(&self, proof: &[u8], nonce: &[u8], version: u32, client_name: &str) -> bool {
        self.mac(nonce, version, client_name).verify_slice(proof).is_ok()
    }
}

impl std::fmt::Debug for HelloKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("HelloKey(..)")
    }
}

/// The nonce one connection's Hello must answer. [`admit`] consumes it:
/// it answers one Hello, and none after `ttl`.
pub struct Challenge {
    nonce: [u8; NONCE_LEN],
    expires: Instant,
}

impl Challenge {
    /// A fresh nonce from the operating system's generator.
    pub fn new(ttl: Duration) -> Self {
        let mut nonce = [0u8; NONCE_LEN];
        rand::rngs::OsRng.fill_bytes(&mut nonce);
        Challenge { nonce, expires: Instant::now() + ttl }
    }

    /// What the server sends.
    pub fn message(&self) -> pb::Challenge {
        pb::Challenge { nonce: self.nonce.to_vec() }
    }
}

/// The Hello a client holding `token` answers `challenge` with.
pub fn answer(token: &Token, challenge: &pb::Challenge, client_name: &str) -> Hello {
    let proof = token.key().proof(&challenge.nonce, PROTOCOL_VERSION, client_name);
    Hello { protocol_version: PROTOCOL_VERSION, client_name: client_name.into(), proof }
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

    /// Whether this refusal counts as a failed login attempt.
    pub fn is_failed_login(&self) -> bool {
        self.code == CloseCode::Unauthorized
    }
}

/// Checks the first message of a connection against its challenge.
pub fn admit(first: ClientMessage, challenge: Challenge, key: &HelloKey) -> Result<Hello, Refusal> {
    let hello = match first.body {
        Some(Body::Hello(h)) => h,
        _ => return Err(Refusal::unauthorized("the first message must be a Hello proving the token")),
    };
    // The version is public: an outdated page learns to reload.
    if hello.protocol_version != PROTOCOL_VERSION {
        return Err(Refusal::new(
            CloseCode::UnsupportedVersion,
            format!(
                "unsupported protocol version {}; this server speaks version {PROTOCOL_VERSION}: reload the page",
                hello.protocol_version
            ),
        ));
    }
    if Instant::now() > challenge.expires {
        return Err(Refusal::unauthorized("the challenge expired before the Hello answered it"));
    }
    if hello.proof.is_empty() {
        return Err(Refusal::unauthorized("the Hello carries no proof of the token"));
    }
    if !key.verifies(&hello.proof, &challenge.nonce, hello.protocol_version, &hello.client_name) {
        return Err(Refusal::unauthorized("wrong token (the Hello's proof does not match)"));
    }
    Ok(hello)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_proto::v1::Viewpoint;

    const TTL: Duration = Duration::from_secs(10);

    fn hello(proof: Vec<u8>, version: u32, name: &str) -> ClientMessage {
        ClientMessage { body: Some(Body::Hello(Hello { protocol_version: version, client_name: name.into(), proof })) }
    }

    fn answer(token: &str, c: &Challenge, name: &str) -> ClientMessage {
        hello(Token::new(token).key().proof(&c.nonce, PROTOCOL_VERSION, name), PROTOCOL_VERSION, name)
    }

    #[test]
    fn a_proof_of_the_right_token_is_admitted() {
        let key = Token::new("abc123").key();
        let c = Challenge::new(TTL);
        let first = answer("abc123", &c, "t");
        assert_eq!(admit(first, c, &key).unwrap().client_name, "t");
    }

    #[test]
    fn a_proof_of_another_token_or_none_is_unauthorized() {
        let key = Token::new("abc123").key();
        for bad in ["abc124", "abc12", "", "abc1234"] {
            let c = Challenge::new(TTL);
            let r = admit(answer(bad, &c, "t"), c, &key).unwrap_err();
            assert_eq!(r.code, CloseCode::Unauthorized, "{bad}");
            assert!(r.reason.contains("token"), "{}", r.reason);
        }
        let r = admit(hello(vec![], PROTOCOL_VERSION, "t"), Challenge::new(TTL), &key).unwrap_err();
        assert!(r.reason.contains("no proof"), "{}", r.reason);
    }

    #[test]
    fn a_proof_answers_only_its_own_nonce_name_and_version() {
        let key = Token::new("abc123").key();
        let (a, b) = (Challenge::new(TTL), Challenge::new(TTL));
        assert_ne!(a.nonce, b.nonce);
        // An answer to a, replayed against b.
        assert_eq!(admit(answer("abc123", &a, "t"), b, &key).unwrap_err().code, CloseCode::Unauthorized);
        // The name is bound: a proof for "t" does not admit "u".
        let c = Challenge::new(TTL);
        let proof = key.proof(&c.nonce, PROTOCOL_VERSION, "t");
        assert_eq!(admit(hello(proof, PROTOCOL_VERSION, "u"), c, &key).unwrap_err().code, CloseCode::Unauthorized);
    }

    #[test]
    fn an_expired_challenge_admits_nothing() {
        let key = Token::new("abc123").key();
        let c = Challenge::new(Duration::ZERO);
        let first = answer("abc123", &c, "t");
        std::thread::sleep(Duration::from_millis(2));
        let r = admit(first, c, &key).unwrap_err();
        assert!(r.reason.contains("expired"), "{}", r.reason);
    }

    #[test]
    fn anything_but_a_hello_first_is_unauthorized() {
        let key = Token::new("abc123").key();
        let vp = ClientMessage { body: Some(Body::Viewpoint(Viewpoint::default())) };
        assert_eq!(admit(vp, Challenge::new(TTL), &key).unwrap_err().code, CloseCode::Unauthorized);
        assert_eq!(admit(ClientMessage { body: None }, Challenge::new(TTL), &key).unwrap_err().code, CloseCode::Unauthorized);
    }

    #[test]
    fn an_unknown_version_names_both_versions() {
        let r = admit(hello(vec![1; 32], 1, "t"), Challenge::new(TTL), &Token::new("abc123").key()).unwrap_err();
        assert_eq!(r.code, CloseCode::UnsupportedVersion);
        assert!(r.reason.contains('1') && r.reason.contains(&PROTOCOL_VERSION.to_string()), "{}", r.reason);
    }

    /// The vector `web/src/auth.test.ts` checks the web client's proof against.
    #[test]
    fn the_proof_matches_the_clients_vector() {
        let proof = Token::new("9f2c41d07e3b4a5f8c6d1e2f3a4b5c6d").key().proof(&[7u8; NONCE_LEN], 2, "trompe-web");
        assert_eq!(hex::encode(proof), "0e2e72696dc012671af1e16f3e98009458ee46b55ec712d99cf5ce8df676a889");
    }

    #[test]
    fn weak_tokens_are_named() {
        assert!(Token::new("change-me").weakness().unwrap().contains("example"));
        assert!(Token::new("sesame").weakness().unwrap().contains("6 characters"));
        assert_eq!(Token::new("0123456789abcdef").weakness(), None);
        assert_eq!(Token::random().weakness(), None);
    }

    #[test]
    fn random_tokens_differ_and_do_not_print() {
        let (a, b) = (Token::random(), Token::random());
        assert_ne!(a.as_str(), b.as_str());
        assert_eq!(a.as_str().len(), 32);
        assert_eq!(format!("{a:?}"), "Token(..)");
        assert_eq!(format!("{:?}", a.key()), "HelloKey(..)");
    }
}
