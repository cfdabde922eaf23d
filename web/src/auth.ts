// The Hello's proof of the token (proto/trompe.proto, Hello): the key is
// HKDF-SHA256 of the token, made once as a non-extractable WebCrypto key;
// each connection's proof is HMAC-SHA256(key, nonce || version || client
// name) over the server's Challenge. The token itself never leaves the page.

/** HKDF's salt and info for the Hello key, as the server has them (gateway/src/auth.rs). */
const KEY_SALT = new TextEncoder().encode("trompe");
const KEY_INFO = new TextEncoder().encode("trompe hello key");

/** WebCrypto, which browsers give only to secure contexts. */
function subtle(): SubtleCrypto {
  const s = globalThis.crypto?.subtle as SubtleCrypto | undefined;
  if (!s) {
    throw new Error(
      "this page has no WebCrypto to log in with: browsers give it only to https:// pages and to " +
        "http://localhost or http://127.0.0.1; open the page at one of those",
    );
  }
  return s;
}

/** The HMAC key Hello proofs are made with, derived from `token`; it cannot be read back. */
export async function helloKey(token: string): Promise<CryptoKey> {
  const s = subtle();
  const ikm = await s.importKey("raw", new TextEncoder().encode(token), "HKDF", false, ["deriveKey"]);
  return s.deriveKey(
    { name: "HKDF", hash: "SHA-256", salt: KEY_SALT, info: KEY_INFO },
    ikm,
    { name: "HMAC", hash: "SHA-256", length: 256 },
    false,
    ["sign"],
  );
}

/** The proof answering `nonce` for this protocol version and client name. */
export async function helloProof(key: CryptoKey, nonce: Uint8Array, version: number, clientName: string): Promise<Uint8Array> {
  const name = new TextEncoder().encode(clientName);
  const message = new Uint8Array(nonce.length + 4 + name.length);
  message.set(nonce, 0);
  new DataView(message.buffer).setUint32(nonce.length, version, false);
  message.set(name, nonce.length + 4);
  return new Uint8Array(await subtle().sign("HMAC", key, message));
}
