// The Hello's proof of the token (proto/trompe.proto, Hello): the key is
// HKDF-SHA256 of the token, made once; each connection's proof is
// HMAC-SHA256(key, nonce || version || client name) over the server's
// Challenge. The token itself never leaves the page.
//
// In JavaScript (@noble/hashes), not WebCrypto: browsers give crypto.subtle
// only to secure contexts (https://, localhost, 127.0.0.1), and a campus
// opened at http://<LAN address>:8080 must log in too.
import { hkdf } from "@noble/hashes/hkdf.js";
import { hmac } from "@noble/hashes/hmac.js";
import { sha256 } from "@noble/hashes/sha2.js";

/** HKDF's salt and info for the Hello key, as the server has them (gateway/src/auth.rs). */
const KEY_SALT = new TextEncoder().encode("trompe");
const KEY_INFO = new TextEncoder().encode("trompe hello key");
const KEY_LEN = 32;

/** The HMAC key Hello proofs are made with; its bytes are not exposed (no property, no JSON, no structured clone). */
export class HelloKey {
  readonly #bytes: Uint8Array;

  private constructor(bytes: Uint8Array) {
    this.#bytes = bytes;
  }

  /** The key derived from `token`; the token's bytes are wiped once it is made. */
  static derive(token: string): HelloKey {
    const ikm = new TextEncoder().encode(token);
    try {
      return new HelloKey(hkdf(sha256, ikm, KEY_SALT, KEY_INFO, KEY_LEN));
    } finally {
      ikm.fill(0);
    }
  }

  /** HMAC-SHA256 of `message` under this key. */
  mac(message: Uint8Array): Uint8Array {
    return hmac(sha256, this.#bytes, message);
  }
}

/** The HMAC key Hello proofs are made with, derived from `token`. */
export function helloKey(token: string): HelloKey {
  return HelloKey.derive(token);
}

/** The message a Hello's proof is the MAC of: nonce || version (4 bytes, big-endian) || client name. */
function helloMessage(nonce: Uint8Array, version: number, clientName: string): Uint8Array {
  const name = new TextEncoder().encode(clientName);
  const message = new Uint8Array(nonce.length + 4 + name.length);
  message.set(nonce, 0);
  new DataView(message.buffer).setUint32(nonce.length, version, false);
  message.set(name, nonce.length + 4);
  return message;
}

/** The proof answering `nonce` for this protocol version and client name. */
export function helloProof(key: HelloKey, nonce: Uint8Array, version: number, clientName: string): Uint8Array {
  return key.mac(helloMessage(nonce, version, clientName));
}
